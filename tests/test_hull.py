"""Tests of the MERL hull and the normalisation of the attributes (brdfedit.hull)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from numpy.typing import NDArray
from scipy.optimize import linprog, minimize
from scipy.spatial import ConvexHull

from brdfedit import config
from brdfedit import hull as hull_module
from brdfedit.errors import InputError
from brdfedit.hull import Hull, Normalisation, load_hull, normalisation_ranges

try:
    config.serrano_dir()
    HAVE_DATA = True
except Exception:  # pragma: no cover - depends on the machine
    HAVE_DATA = False

needs_data = pytest.mark.skipif(not HAVE_DATA, reason="serrano2016 dataset not available")


def _projection_folder() -> Path:
    return config.serrano_dir() / "projections_Lab"


@pytest.fixture(scope="module")
def hull() -> Hull:
    return load_hull()


@pytest.fixture(scope="module")
def scipy_hull() -> ConvexHull:
    # Independent of brdfedit: read the files directly and hull them with scipy.
    files = sorted(_projection_folder().glob("* _5PCs.mat"))
    points = np.stack([scipy.io.loadmat(f)["L"][0] for f in files]) / 100.0
    return ConvexHull(points)


# -- published coordinates ------------------------------------------------------------------


@needs_data
def test_published_coordinates_read_every_file() -> None:
    names, L = hull_module.published_merl_coordinates()
    files = sorted(_projection_folder().glob("* _5PCs.mat"))
    assert len(files) == 94
    assert names == [f.name[: -len(" _5PCs.mat")] for f in files]
    assert L.shape == (94, 5)
    one = names.index("blue-metallic-paint2")
    expected = scipy.io.loadmat(files[one])["L"][0]
    np.testing.assert_array_equal(L[one], expected)
    assert np.all(np.isfinite(L))


# -- the hull -------------------------------------------------------------------------------


@needs_data
def test_published_hull_counts_match_scipy_and_design(scipy_hull: ConvexHull) -> None:
    # DESIGN §5: 68 vertices and 1,044 facets with the published coordinates.
    published = hull_module.load_published_hull()
    assert len(scipy_hull.vertices) == 68
    assert scipy_hull.nsimplex == 1044
    assert len(published.vertices) == len(scipy_hull.vertices)
    assert published.n_facets == scipy_hull.nsimplex
    assert set(published.vertex_indices.tolist()) == set(scipy_hull.vertices.tolist())


@needs_data
def test_merl_hull_is_of_our_projections_of_the_presets(hull: Hull) -> None:
    # Issue 8: the MERL hull is built from the 100 presets as our space projects them,
    # the coordinates a preset opens with (checked independently: open a few presets).
    from brdfedit import nbrdf
    from brdfedit.space import load_space

    names = nbrdf.list_materials()
    assert len(names) == 100 and list(hull.names) == names
    assert hull.points.shape == (100, 5)
    space = load_space()
    for name in ("blue-fabric", "white-paint", "chrome"):
        x = space.project(nbrdf.preset(name)).x
        np.testing.assert_array_equal(hull.points[names.index(name)], x)
    # Its own counts, against scipy run on the same points.
    ours = ConvexHull(hull.points)
    assert len(hull.vertices) == len(ours.vertices)
    assert hull.n_facets == ours.nsimplex
    # Every preset starts inside: no point violates a facet by more than rounding.
    assert float(hull.violation(hull.points).max()) <= 1e-12


@needs_data
def test_half_spaces_hold_every_point_and_touch_every_vertex(hull: Hull) -> None:
    np.testing.assert_allclose(np.linalg.norm(hull.A, axis=1), 1.0, atol=1e-12)
    slack = hull.b[None, :] - hull.points @ hull.A.T
    assert slack.min() >= -1e-9  # every input point satisfies A·x ≤ b + 1e-9
    # Each vertex lies on at least 5 facets (a vertex of a 5-polytope).
    on_vertex = (slack[hull.vertex_indices] <= 1e-9).sum(axis=1)
    assert on_vertex.min() >= 5
    # Each facet's 5 corners lie on its plane.
    corners = hull.points[hull.simplices]  # (m, 5, 5)
    gap = np.einsum("mkd,md->mk", corners, hull.A) - hull.b[:, None]
    assert np.abs(gap).max() <= 1e-9
    assert bool(hull.contains(hull.centre))
    assert hull.violation(hull.centre) < -0.1


def _in_hull_lp(points: NDArray[np.float64], x: NDArray[np.float64]) -> bool:
    """Is x a convex combination of the points? (an LP feasibility problem)"""
    n = len(points)
    a_eq = np.vstack([points.T, np.ones((1, n))])
    b_eq = np.concatenate([x, [1.0]])
    res = linprog(np.zeros(n), A_eq=a_eq, b_eq=b_eq, bounds=(0, None), method="highs")
    return bool(res.status == 0)


@needs_data
def test_contains_agrees_with_linear_programme(hull: Hull) -> None:
    rng = np.random.default_rng(3)
    inner = hull.random_points(150, rng)
    # Scale around the centre so that about half the points land outside.
    scale = rng.uniform(0.8, 2.5, size=(150, 1))
    far = hull.centre + scale * (
        hull.vertices[rng.integers(0, len(hull.vertices), 150)] - hull.centre
    )
    pts = np.concatenate([inner, far])
    inside = hull.contains(pts)
    assert inside.shape == (300,)
    margin = np.abs(hull.violation(pts))
    checked = 0
    for x, flag, m in zip(pts, inside, margin, strict=True):
        if m < 1e-7:
            continue  # on the boundary, the LP's tolerance decides
        assert flag == _in_hull_lp(hull.points, x)
        checked += 1
    assert checked > 250
    assert 0 < np.count_nonzero(~inside) < 300
    # Vectorised over leading axes.
    assert hull.contains(pts.reshape(3, 100, 5)).shape == (3, 100)


@needs_data
def test_project_satisfies_the_variational_inequality(hull: Hull) -> None:
    # p is the projection of x onto a convex set C iff <x - p, v - p> ≤ 0 for all v in C;
    # for a polytope it suffices to check the vertices.
    rng = np.random.default_rng(7)
    direction = rng.normal(size=(25, 5))
    x = hull.centre + 2.0 * direction / np.linalg.norm(direction, axis=1, keepdims=True)
    p = hull.project(x)
    assert np.all(hull.contains(p, 0.0))
    for xi, pi in zip(x, p, strict=True):
        assert np.max((hull.vertices - pi) @ (xi - pi)) <= 1e-6
    # Inside points do not move.
    inner = hull.random_points(5, rng)
    np.testing.assert_array_equal(hull.project(inner), inner)
    point, moved = hull.clamp(x[0])
    assert moved and bool(hull.contains(point, 0.0))


@needs_data
def test_pull_inside(hull: Hull) -> None:
    rng = np.random.default_rng(8)
    inner = hull.random_points(20, rng)
    np.testing.assert_array_equal(hull.pull_inside(inner), inner)
    outer = hull.centre + 1.5 * (hull.vertices - hull.centre)
    pulled = hull.pull_inside(outer)
    violation = hull.violation(pulled)
    assert violation.max() <= 0.0
    assert violation.min() >= -1e-9  # on the boundary
    # Radial: the pulled point lies on the segment centre → point.
    t = np.linalg.norm(pulled - hull.centre, axis=1) / np.linalg.norm(outer - hull.centre, axis=1)
    np.testing.assert_allclose(pulled, hull.centre + t[:, None] * (outer - hull.centre), atol=1e-12)


@needs_data
def test_working_set_minimize_matches_full_slsqp(hull: Hull) -> None:
    # A strictly convex objective has one minimiser: both must find it.
    rng = np.random.default_rng(9)
    full = {"type": "ineq", "fun": lambda y: hull.b - hull.A @ y, "jac": lambda y: -hull.A}
    for _ in range(5):
        p = hull.centre + 1.5 * rng.normal(size=5)
        weights = rng.uniform(0.5, 2.0, size=5)

        def fun(
            x: NDArray[np.float64], p: NDArray[np.float64] = p, w: NDArray[np.float64] = weights
        ) -> tuple[float, NDArray[np.float64]]:
            d = x - p
            return float(np.sum(w * d * d)), 2.0 * w * d

        ours = hull.minimize(fun, hull.centre, ftol=1e-14, maxiter=300)
        ref = minimize(
            fun,
            hull.centre,
            jac=True,
            method="SLSQP",
            constraints=[full],
            options={"ftol": 1e-14, "maxiter": 300},
        )
        assert bool(hull.contains(ours.x, 0.0))
        np.testing.assert_allclose(ours.x, ref.x, atol=1e-5)


def test_hull_input_errors() -> None:
    with pytest.raises(InputError):
        Hull(np.zeros((10, 3)))
    cube = np.array(np.meshgrid(*[[0.0, 1.0]] * 5)).reshape(5, -1).T
    small = Hull(np.concatenate([cube, np.full((1, 5), 0.5)]))
    assert len(small.vertices) == 32  # the centre is no vertex
    # The 5-cube is {0 ≤ x_i ≤ 1}: its facets' normals are ±e_i.
    assert set(np.round(np.abs(small.A).sum(axis=1), 9)) == {1.0}
    assert bool(small.contains(np.full(5, 0.5)))
    assert not bool(small.contains(np.array([0.5, 0.5, 1.01, 0.5, 0.5])))
    with pytest.raises(InputError):
        small.contains(np.zeros(4))


# -- normalisation --------------------------------------------------------------------------


class _Linear:
    """Two linear functionals and a concave quadratic: extremes known in closed form."""

    def __init__(self, c: NDArray[np.float64], peak: NDArray[np.float64]) -> None:
        self.c = c
        self.peak = peak

    def evaluate(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        x = np.asarray(x, dtype=np.float64)
        quad = -np.sum((x - self.peak) ** 2, axis=-1)
        return np.concatenate([x @ self.c.T, quad[..., None]], axis=-1)

    def gradient(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        x = np.asarray(x, dtype=np.float64)
        lin = np.broadcast_to(self.c, (*x.shape[:-1], *self.c.shape))
        quad = -2.0 * (x - self.peak)
        return np.concatenate([lin, quad[..., None, :]], axis=-2)


@pytest.fixture()
def tmp_cache(tmp_path: Path) -> Iterator[Path]:
    config.set_cache_dir(tmp_path)
    try:
        yield tmp_path
    finally:
        config.set_cache_dir(None)


@needs_data
def test_ranges_of_known_functions_and_cache(
    hull: Hull, tmp_cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    rng = np.random.default_rng(4)
    c = rng.normal(size=(2, 5))
    peak = hull.random_points(1, rng)[0]  # an interior maximum of the quadratic
    funcs = _Linear(c, peak)
    keys = ("lin0", "lin1", "quad")
    ranges = normalisation_ranges(hull, funcs, keys, n_random=128, n_best_starts=4)
    # Linear: extremes at vertices. Concave quadratic: max 0 at the peak (interior),
    # min at the farthest vertex.
    vertex_values = hull.vertices @ c.T
    np.testing.assert_allclose(ranges.lo[:2], vertex_values.min(axis=0), atol=1e-9)
    np.testing.assert_allclose(ranges.hi[:2], vertex_values.max(axis=0), atol=1e-9)
    far = np.max(np.sum((hull.vertices - peak) ** 2, axis=1))
    np.testing.assert_allclose(ranges.lo[2], -far, atol=1e-9)
    np.testing.assert_allclose(ranges.hi[2], 0.0, atol=1e-8)
    assert np.all(hull.contains(ranges.argmin, 1e-9))
    assert np.all(hull.contains(ranges.argmax, 1e-9))
    np.testing.assert_allclose(np.diag(funcs.evaluate(ranges.argmin)), ranges.lo, atol=1e-12)
    np.testing.assert_allclose(np.diag(funcs.evaluate(ranges.argmax)), ranges.hi, atol=1e-12)

    # Cached: a second call reads the file instead of optimising.
    files = list(tmp_cache.glob("hull-ranges-*.json"))
    assert len(files) == 1

    def boom(*args: object, **kwargs: object) -> None:
        raise AssertionError("recomputed despite the cache")

    monkeypatch.setattr(hull_module, "_compute_ranges", boom)
    again = normalisation_ranges(hull, funcs, keys, n_random=128, n_best_starts=4)
    np.testing.assert_array_equal(again.lo, ranges.lo)
    np.testing.assert_array_equal(again.hi, ranges.hi)
    # Different functionals: a different key.
    other = _Linear(2.0 * c, peak)
    with pytest.raises(AssertionError, match="recomputed"):
        normalisation_ranges(hull, other, keys, n_random=128, n_best_starts=4)


@pytest.fixture(scope="module")
def released() -> tuple[Normalisation, object]:
    from brdfedit import functionals

    return hull_module.load_normalisation(), functionals.load_released()


@needs_data
def test_every_merl_material_normalises_into_unit_interval(
    hull: Hull, released: tuple[Normalisation, object]
) -> None:
    norm, funcs = released
    values = norm.normalise(funcs.evaluate(hull.points))  # type: ignore[attr-defined]
    assert values.shape == (100, 14)
    assert values.min() >= -1e-12
    assert values.max() <= 1.0 + 1e-12
    # The extremes are attained inside the hull.
    assert np.all(hull.contains(norm.argmin, 1e-9))
    assert np.all(hull.contains(norm.argmax, 1e-9))
    at_min = norm.normalise(funcs.evaluate(norm.argmin))  # type: ignore[attr-defined]
    at_max = norm.normalise(funcs.evaluate(norm.argmax))  # type: ignore[attr-defined]
    np.testing.assert_allclose(np.diag(at_min), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.diag(at_max), 1.0, atol=1e-9)


@needs_data
def test_no_hull_point_beats_the_ranges(hull: Hull, released: tuple[Normalisation, object]) -> None:
    norm, funcs = released
    rng = np.random.default_rng(5)
    # Dense samples on the boundary (random points on every facet) and inside.
    weights = rng.dirichlet(np.ones(5), size=(8, hull.n_facets))
    boundary = np.einsum("rfk,fkd->rfd", weights, hull.points[hull.simplices]).reshape(-1, 5)
    samples = np.concatenate([boundary, hull.random_points(5000, rng)])
    values = norm.normalise(funcs.evaluate(samples))  # type: ignore[attr-defined]
    assert values.min() >= -1e-9
    assert values.max() <= 1.0 + 1e-9
    # Independent local optimisation with all facets (no working set) from
    # random boundary points, for a few attributes.
    full = {"type": "ineq", "fun": lambda y: hull.b - hull.A @ y, "jac": lambda y: -hull.A}
    for j in (2, 8, 13):
        for sign in (1.0, -1.0):
            for start in boundary[rng.integers(0, len(boundary), 3)]:
                res = minimize(
                    lambda x, j=j, s=sign: (
                        s * funcs.evaluate(x)[j],  # type: ignore[attr-defined]
                        s * funcs.gradient(x)[j],  # type: ignore[attr-defined]
                    ),
                    start,
                    jac=True,
                    method="SLSQP",
                    constraints=[full],
                    options={"maxiter": 200},
                )
                x = hull.pull_inside(res.x)
                value = norm.normalise(funcs.evaluate(x))[j]  # type: ignore[attr-defined]
                assert -1e-7 <= value <= 1.0 + 1e-7


@needs_data
def test_normalise_round_trip_and_gradient(released: tuple[Normalisation, object]) -> None:
    norm, funcs = released
    assert norm.attributes[2] == "metallic"
    rng = np.random.default_rng(6)
    raw = rng.uniform(0, 1, size=(4, 3, 14))
    np.testing.assert_allclose(norm.denormalise(norm.normalise(raw)), raw, atol=1e-12)
    np.testing.assert_allclose(hull_module.normalise(raw), norm.normalise(raw))
    np.testing.assert_allclose(hull_module.denormalise(raw), norm.denormalise(raw))
    x = load_hull().random_points(3, rng)
    grad = norm.normalise_gradient(funcs.gradient(x))  # type: ignore[attr-defined]
    step = 1e-5
    for d in range(5):
        e = np.zeros(5)
        e[d] = step
        plus = norm.normalise(funcs.evaluate(x + e))  # type: ignore[attr-defined]
        minus = norm.normalise(funcs.evaluate(x - e))  # type: ignore[attr-defined]
        np.testing.assert_allclose(grad[..., d], (plus - minus) / (2 * step), atol=1e-5)
    assert norm.index("glossy") == 8
    assert norm.index(3) == 3
    with pytest.raises(InputError, match="unknown attribute"):
        norm.index("shiny")
    with pytest.raises(InputError, match="out of range"):
        norm.index(14)
