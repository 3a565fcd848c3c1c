"""Tests of the attribute solver (brdfedit.solver)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from scipy.optimize import minimize
from scipy.spatial import ConvexHull

from brdfedit import config
from brdfedit.errors import InputError
from brdfedit.hull import Hull
from brdfedit.solver import Solver, SolveResult, default_solver, solve

try:
    config.serrano_dir()
    HAVE_DATA = True
except Exception:  # pragma: no cover - depends on the machine
    HAVE_DATA = False

pytestmark = pytest.mark.skipif(not HAVE_DATA, reason="serrano2016 dataset not available")

TOL = 0.01
N_HYPOTHESIS = 400  # property test: random edits from random hull points
N_RANDOM_EDITS = 400  # the seeded loop's random edits, beside one edit per hull facet
#: Step of the central difference that finds the attribute pushing out of a facet.
GRADIENT_STEP = 1e-4
#: Vertices of the MERL hull of our own projections of the 100 presets (issue 8); the
#: hypothesis strategy needs the number before the fixtures run.
N_VERTICES = 72


@pytest.fixture(scope="module")
def solver() -> Solver:
    return default_solver()


@pytest.fixture(scope="module")
def facets(solver: Solver) -> NDArray[np.float64]:
    # The hull's half-spaces straight from scipy (independent of brdfedit.hull).
    return np.asarray(ConvexHull(solver.hull.points).equations)


def _violation(facets: NDArray[np.float64], x: NDArray[np.float64]) -> float:
    return float(np.max(facets[:, :5] @ x + facets[:, 5]))


def _random_start(solver: Solver, rng: np.random.Generator) -> NDArray[np.float64]:
    """A hull point: a MERL material, or a convex combination of the vertices."""
    hull = solver.hull
    u = rng.random()
    if u < 0.15:
        return hull.points[rng.integers(len(hull.points))].copy()
    alpha = 1.0 if u < 0.6 else 0.1  # small alpha: near the boundary
    return rng.dirichlet(np.full(len(hull.vertices), alpha)) @ hull.vertices


def _check_edit(
    solver: Solver,
    facets: NDArray[np.float64],
    x0: NDArray[np.float64],
    k: int,
    y: float,
    hold: tuple[int, ...],
) -> SolveResult:
    result = solver.solve(x0, {k: y}, hold)
    name = solver.attributes[k]
    assert _violation(facets, result.x) <= 1e-9, "left the hull"
    assert result.inside_hull
    values = solver.values(result.x)
    assert result.achieved[name] == pytest.approx(values[k], abs=1e-12)
    assert result.reached[name] == (abs(values[k] - y) <= TOL)
    start_values = solver.values(x0)
    for h in hold:
        assert abs(values[h] - start_values[h]) <= TOL, "hold not respected"
    if not hold:
        # One attribute without holds: every target in [0, 1] is attained somewhere in
        # the (connected) hull, since 0 and 1 are its minimum and maximum there.
        assert result.reached[name], result.message
    return result


# -- bad input --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("targets", "hold", "match"),
    [
        ({"metallic": 1.5}, (), r"in \[0, 1\]"),
        ({"metallic": -0.1}, (), r"in \[0, 1\]"),
        ({"metallic": math.nan}, (), r"in \[0, 1\]"),
        ({"metallic": "0.3"}, (), "must be a number"),
        ({"metallic": True}, (), "must be a number"),
        ({"shiny": 0.5}, (), "unknown attribute 'shiny'"),
        ({14: 0.5}, (), "out of range"),
        ({"glossy": 0.2}, ("glossy",), "both set and held"),
        ({"glossy": 0.2}, (8,), "both set and held"),
        ({"glossy": 0.2}, ("nope",), "unknown attribute 'nope'"),
        ({"metallic": 0.2, 2: 0.3}, (), "set twice"),
    ],
)
def test_bad_input_is_a_one_line_input_error(
    solver: Solver, targets: dict[str | int, object], hold: tuple[str | int, ...], match: str
) -> None:
    with pytest.raises(InputError, match=match) as info:
        solver.solve(solver.hull.centre, targets, hold)  # type: ignore[arg-type]
    assert "\n" not in str(info.value)


def test_lazy_target_bounds_are_asked_only_beyond_zero_one(solver: Solver) -> None:
    asked: list[int] = []
    n = len(solver.attributes)

    def bounds() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        asked.append(1)
        return np.full(n, -0.2), np.full(n, 1.3)

    lazy = Solver(
        solver.hull, solver.functionals, solver.normalisation, target_bounds=bounds,
        target_note="what this test allows",
    )  # fmt: skip
    assert lazy.check_target("metallic", 0.0) == 0.0 and lazy.check_target(2, 1.0) == 1.0
    assert asked == []  # [0, 1] is inside every range: the bounds were not needed
    assert lazy.check_target("metallic", 1.25) == 1.25 and asked == [1]
    with pytest.raises(InputError, match=r"in \[-0.2, 1.3\] \(what this test allows\)"):
        lazy.check_target("metallic", -0.3)
    assert lazy.target_range("metallic") == (-0.2, 1.3) and asked == [1]  # asked once
    with pytest.raises(InputError, match="what the MERL hull spans"):
        solver.check_target("metallic", 1.01)


@pytest.mark.parametrize("x0", [np.zeros(4), np.array([0.0, np.nan, 0.0, 0.0, 0.0])])
def test_bad_start_is_an_input_error(solver: Solver, x0: NDArray[np.float64]) -> None:
    with pytest.raises(InputError, match="x0"):
        solver.solve(x0, {"metallic": 0.5})


# -- behaviour --------------------------------------------------------------------------


def test_issue_examples_on_blue_metallic_paint2(
    solver: Solver, facets: NDArray[np.float64]
) -> None:
    x0 = solver.hull.points[solver.hull.names.index("blue-metallic-paint2")]
    before = solver.values(x0)
    result = solve(x0, {"metallic": 0.3})
    assert result.reached["metallic"]
    assert abs(result.achieved["metallic"] - 0.3) <= TOL
    assert _violation(facets, result.x) <= 1e-9
    assert result.solve_ms > 0 and result.iterations > 0
    assert "metallic" in result.message

    glossy = solver.attributes.index("glossy")
    bright = solver.attributes.index("bright")
    result = solve(x0, {"glossy": 0.2}, hold=["bright"])
    after = solver.values(result.x)
    assert after[glossy] < before[glossy] - 0.1
    assert abs(after[bright] - before[bright]) <= TOL
    assert result.held_drift["bright"] <= TOL
    assert _violation(facets, result.x) <= 1e-9


def test_extreme_targets_are_reached(solver: Solver, facets: NDArray[np.float64]) -> None:
    rng = np.random.default_rng(1)
    for k in range(len(solver.attributes)):
        for y in (0.0, 1.0):
            _check_edit(solver, facets, solver.hull.random_points(1, rng)[0], k, y, ())


def test_small_edits_move_along_the_gradient(solver: Solver) -> None:
    # To first order the nearest point with ŷ = ŷ(x0) + δ is x0 + δ ∇ŷ / ‖∇ŷ‖².
    rng = np.random.default_rng(2)
    hull = solver.hull
    norm = solver.normalisation
    for _ in range(20):
        x0 = hull.centre + 0.3 * (hull.random_points(1, rng)[0] - hull.centre)
        k = int(rng.integers(len(solver.attributes)))
        grad = norm.normalise_gradient(solver.functionals.gradient(x0))[k]
        delta = 0.01 * (1 if rng.random() < 0.5 else -1)
        y = float(solver.values(x0)[k] + delta)
        result = solver.solve(x0, {k: y})
        step = result.x - x0
        expected = delta * grad / (grad @ grad)
        assert result.reached[solver.attributes[k]]
        assert np.linalg.norm(step) == pytest.approx(np.linalg.norm(expected), rel=0.1)
        cosine = step @ expected / (np.linalg.norm(step) * np.linalg.norm(expected))
        assert cosine > 0.98


def test_several_reachable_targets(solver: Solver, facets: NDArray[np.float64]) -> None:
    # Targets taken from another hull point are attained there, so they are reachable.
    rng = np.random.default_rng(3)
    hull = solver.hull
    for i in range(30):
        x0 = hull.random_points(1, rng)[0]
        n = len(hull.points)
        other = hull.points[rng.integers(n)] if i % 2 else hull.random_points(1, rng)[0]
        keys = rng.choice(14, size=2 + i % 3, replace=False)
        wanted = solver.values(other)
        result = solver.solve(x0, {int(k): float(wanted[k]) for k in keys})
        assert _violation(facets, result.x) <= 1e-9
        assert all(result.reached.values()), result.message
        got = solver.values(result.x)
        assert np.max(np.abs(got[keys] - wanted[keys])) <= TOL


def test_linear_functional_gives_the_closed_form_nearest_point(tmp_path: Path) -> None:
    # ŷ(x) = (c·x − lo) / (hi − lo) on a cube: the nearest point with ŷ = y is the
    # orthogonal step from x0 onto the plane, while that stays inside.
    cube = np.array(np.meshgrid(*[[0.0, 1.0]] * 5)).reshape(5, -1).T
    small = Hull(cube)
    c = np.array([[1.0, -2.0, 0.5, 0.0, 1.5]])

    class Linear:
        def evaluate(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.asarray(x) @ c.T

        def gradient(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.broadcast_to(c, (*np.shape(x)[:-1], 1, 5)).copy()

    config.set_cache_dir(tmp_path)
    try:
        lin = Solver(small, Linear(), None)
    finally:
        config.set_cache_dir(None)
    lo, hi = float(np.sum(np.minimum(c, 0))), float(np.sum(np.maximum(c, 0)))
    np.testing.assert_allclose([lin.normalisation.lo[0], lin.normalisation.hi[0]], [lo, hi])
    x0 = np.full(5, 0.5)
    y0 = (c[0] @ x0 - lo) / (hi - lo)
    for y in (y0 - 0.1, y0 + 0.05):
        result = lin.solve(x0, {0: y})
        expected = x0 + (y - y0) * (hi - lo) * c[0] / (c[0] @ c[0])
        np.testing.assert_allclose(result.x, expected, atol=1e-5)
    # Target 1.0 is only attained at the cube's corner maximising c·x.
    result = lin.solve(x0, {0: 1.0})
    assert result.reached[lin.attributes[0]]
    np.testing.assert_allclose(c[0] @ result.x, hi, atol=(hi - lo) * TOL)


def test_start_outside_the_hull_is_clamped(solver: Solver, facets: NDArray[np.float64]) -> None:
    hull = solver.hull
    x0 = hull.centre + 1.3 * (hull.vertices[0] - hull.centre)
    assert _violation(facets, x0) > 1e-3
    result = solver.solve(x0, {"glossy": 0.5})
    assert result.start_clamped
    assert "outside the hull" in result.message
    assert _violation(facets, result.start) <= 1e-9
    assert _violation(facets, result.x) <= 1e-9
    assert result.reached["glossy"]


def test_no_targets_leaves_the_point(solver: Solver) -> None:
    x0 = solver.hull.random_points(1, 3)[0]
    result = solver.solve(x0, {}, hold=["bright"])
    np.testing.assert_array_equal(result.x, x0)
    assert result.reached == {} and result.iterations == 0
    assert "nothing to change" in result.message


def _best_other_method(
    solver: Solver,
    start: NDArray[np.float64],
    k: int,
    y: float,
    h: int,
    rng: np.random.Generator,
) -> float:
    """Best |ŷ_k − y| keeping ŷ_h: plain SLSQP with all the facets, several starts."""
    hull = solver.hull
    norm = solver.normalisation
    funcs = solver.functionals
    held = float(solver.values(start)[h])

    def values(z: NDArray[np.float64]) -> NDArray[np.float64]:
        return norm.normalise(funcs.evaluate(z))

    def jac(z: NDArray[np.float64]) -> NDArray[np.float64]:
        return norm.normalise_gradient(funcs.gradient(z))

    cons = [
        {"type": "ineq", "fun": lambda z: hull.b - hull.A @ z, "jac": lambda z: -hull.A},
        {"type": "eq", "fun": lambda z: values(z)[[h]] - held, "jac": lambda z: jac(z)[[h]]},
    ]
    best = math.inf
    for s0 in [start, *hull.random_points(3, rng)]:
        res = minimize(
            lambda z: ((values(z)[k] - y) ** 2, 2 * (values(z)[k] - y) * jac(z)[k]),
            s0,
            jac=True,
            method="SLSQP",
            constraints=cons,
            options={"maxiter": 200, "ftol": 1e-10},
        )
        if abs(values(res.x)[h] - held) <= 1e-4 and bool(hull.contains(res.x, 1e-9)):
            best = min(best, abs(values(res.x)[k] - y))
    return best


def test_unreachable_targets_give_the_nearest_reachable_value(
    solver: Solver, facets: NDArray[np.float64]
) -> None:
    rng = np.random.default_rng(11)
    hull = solver.hull
    gaps: list[float] = []
    while len(gaps) < 15:
        x0 = hull.random_points(1, rng)[0]
        k = int(rng.integers(14))
        h = int((k + 1 + rng.integers(13)) % 14)
        y = float(rng.random())
        result = _check_edit(solver, facets, x0, k, y, (h,))
        name = solver.attributes[k]
        if result.reached[name]:
            continue
        assert "unreachable" in result.message and name in result.message
        ours = abs(result.achieved[name] - y)
        gaps.append(ours - _best_other_method(solver, result.start, k, y, h, rng))
    # At least as close as a plain multi-start SLSQP (to within a small slack: both are
    # local methods).
    assert max(gaps) <= 5e-3
    assert float(np.mean(gaps)) <= 1e-3


def test_conflicting_targets(solver: Solver, facets: NDArray[np.float64]) -> None:
    hull = solver.hull
    x0 = hull.points[hull.names.index("blue-metallic-paint2")]
    result = solver.solve(x0, {"metallic": 1.0, "matte": 1.0})
    assert _violation(facets, result.x) <= 1e-9
    assert not all(result.reached.values())
    assert "unreachable" in result.message
    # The compromise is no worse than the best of many hull points.
    rng = np.random.default_rng(12)
    samples = np.concatenate([hull.points, hull.random_points(20000, rng)])
    idx = [solver.attributes.index("metallic"), solver.attributes.index("matte")]
    sampled = np.min(np.sum((solver.values(samples)[:, idx] - 1.0) ** 2, axis=1))
    ours = sum((v - 1.0) ** 2 for v in result.achieved.values())
    assert ours <= sampled + 1e-9


# -- property: edits never leave the hull -------------------------------------------------


@settings(
    max_examples=N_HYPOTHESIS,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    weights=st.lists(st.floats(0.0, 1.0), min_size=N_VERTICES, max_size=N_VERTICES).filter(
        lambda w: sum(w) > 0
    ),
    k=st.integers(0, 13),
    y=st.floats(0.0, 1.0),
    hold_offset=st.one_of(st.none(), st.integers(1, 13)),
)
def test_property_random_edits_stay_inside_hypothesis(
    solver: Solver,
    facets: NDArray[np.float64],
    weights: list[float],
    k: int,
    y: float,
    hold_offset: int | None,
) -> None:
    w = np.asarray(weights)
    assert len(solver.hull.vertices) == N_VERTICES
    x0 = (w / w.sum()) @ solver.hull.vertices
    hold = () if hold_offset is None else ((k + hold_offset) % 14,)
    _check_edit(solver, facets, x0, k, y, hold)


def _outward_edit(
    solver: Solver, normal: NDArray[np.float64], x0: NDArray[np.float64]
) -> tuple[int, float]:
    """The attribute whose change at ``x0`` points most out through the facet of unit
    normal ``normal``, and the target (1 or 0) that pushes it that way."""
    plus = solver.values(x0 + GRADIENT_STEP * normal)
    minus = solver.values(x0 - GRADIENT_STEP * normal)
    slope = (plus - minus) / (2.0 * GRADIENT_STEP)
    k = int(np.argmax(np.abs(slope)))
    return k, 1.0 if slope[k] > 0 else 0.0


def test_property_edits_against_every_facet_stay_inside(
    solver: Solver, facets: NDArray[np.float64]
) -> None:
    """One edit against each face of the hull: it starts just inside the face's
    centroid and pushes the attribute that leads out through it as far as it goes
    (every tenth holds another attribute). The hull's every face is met by an edit
    that tries to cross it; the random loop after it covers the inside."""
    qhull = ConvexHull(solver.hull.points)
    inner = solver.hull.points.mean(axis=0)
    for index, simplex in enumerate(qhull.simplices):
        centroid = solver.hull.points[simplex].mean(axis=0)
        x0 = 0.99 * centroid + 0.01 * inner
        k, y = _outward_edit(solver, qhull.equations[index, :5], x0)
        hold = ((k + 1 + index % 13) % 14,) if index % 10 == 0 else ()
        _check_edit(solver, facets, x0, k, y, hold)
    rng = np.random.default_rng(20160701)
    for _ in range(N_RANDOM_EDITS):
        x0 = _random_start(solver, rng)
        k = int(rng.integers(14))
        if rng.random() < 0.5:
            y = float(rng.random())
        else:  # the attribute's value at another hull point: reachable
            y = float(solver.values(_random_start(solver, rng))[k])
        hold = ((k + 1 + int(rng.integers(13))) % 14,) if rng.random() < 0.1 else ()
        _check_edit(solver, facets, x0, k, y, hold)
