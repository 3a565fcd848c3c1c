"""Materials outside the MERL gamut: own edit hull, local edits, gamut mapping (issue 8).

Independent expectations: hulls and distances are recomputed here with scipy (Qhull and
SLSQP over all facets), the in-hull locality bound is measured here on MERL presets with
the same edits, and the test materials come from :mod:`brdfedit.synthetic` (analytic
Lambert + microfacet tables, presets pushed past a facet, extrapolated blends).
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.optimize import minimize
from scipy.spatial import ConvexHull

from brdfedit import cli, config, hull, merl, nbrdf, synthetic
from brdfedit.errors import InputError
from brdfedit.gamut import KEEP_TOL, OUTSIDE_TOL, parse_keep
from brdfedit.material import Material
from brdfedit.solver import LARGE_MOVE, TRUST_PER_UNIT, TRUST_RADIUS_MIN, Solver, default_solver
from cli_helpers import run_cli

try:
    config.serrano_dir()
    HAVE_DATA = True
except Exception:  # pragma: no cover - depends on the machine
    HAVE_DATA = False

pytestmark = pytest.mark.skipif(not HAVE_DATA, reason="datasets not available")

#: Out-of-gamut test materials used here: near the hull (pushed / blended by 0.03-0.1)
#: and far from it (an analytic table 0.67 out).
NEAR = ("pushed-gray-plastic", "blend-pink-fabric-past-black-phenolic")
FAR = ("lambert-white",)
STEPS = (0.05, -0.05, 0.1, -0.1)
#: Attributes the locality checks edit (a spread of the 14).
EDITED = ("glossy", "metallic", "bright", "rough", "matte", "plastic")
#: Attributes the done-when checks edit on every out-of-gamut test material: among them
#: edits that need large moves from some materials (bright, rough, plastic).
DONE_WHEN = ("glossy", "metallic", "bright", "rough", "plastic")


def _distance_scipy(points: NDArray[np.float64], x: NDArray[np.float64]) -> float:
    """Distance from x to conv(points): SLSQP over all of Qhull's facets."""
    eq = ConvexHull(points).equations
    if np.max(eq[:, :5] @ x + eq[:, 5]) <= 0:
        return 0.0
    res = minimize(
        lambda y: (float((y - x) @ (y - x)), 2 * (y - x)),
        points.mean(axis=0),
        jac=True,
        method="SLSQP",
        constraints=[{"type": "ineq", "fun": lambda y: -(eq[:, :5] @ y + eq[:, 5])}],
        options={"ftol": 1e-14, "maxiter": 500},
    )
    return float(np.linalg.norm(res.x - x))


def _say_why(result: Any, key: str) -> None:
    """An unreached target is explained: too far to stay local, or unreachable."""
    assert ("to stay local" in result.message and "needs a move of" in result.message) or (
        "unreachable" in result.message
    ), result.message
    assert key in result.message


@pytest.fixture(scope="module")
def all_outside() -> dict[str, Material]:
    """Every out-of-gamut test material of :mod:`brdfedit.synthetic`."""
    return {
        name: Material(source=synthetic.outside_material(name), name=name)
        for name in synthetic.OUTSIDE_NAMES
    }


@pytest.fixture(scope="module")
def outside(all_outside: dict[str, Material]) -> dict[str, Material]:
    return {name: all_outside[name] for name in NEAR + FAR}


@pytest.fixture(scope="module")
def in_hull_edits() -> tuple[dict[tuple[str, float], float], NDArray[np.float64]]:
    """On in-hull presets, for the edits of :data:`EDITED` × :data:`STEPS`: the largest
    change of another attribute per (attribute, step), and every edit's move in x per
    unit of requested change."""
    solver = default_solver()
    names, points = hull.merl_coordinates()
    out: dict[tuple[str, float], float] = {}
    per_unit: list[float] = []
    for i in range(len(names)):  # all 100 presets, as the issue defines the bound
        a0 = solver.values(points[i])
        for key in EDITED:
            k = solver.attributes.index(key)
            for step in STEPS:
                if not 0.0 <= a0[k] + step <= 1.0:
                    continue
                result = solver.solve(points[i], {key: a0[k] + step})
                assert not result.start_clamped
                change = np.abs(solver.values(result.x) - a0)
                change[k] = 0.0
                out[(key, step)] = max(out.get((key, step), 0.0), float(change.max()))
                per_unit.append(float(np.linalg.norm(result.x - points[i])) / abs(step))
    return out, np.asarray(per_unit)


@pytest.fixture(scope="module")
def bound(
    in_hull_edits: tuple[dict[tuple[str, float], float], NDArray[np.float64]],
) -> dict[tuple[str, float], float]:
    """Largest change of another attribute that each edit causes on in-hull presets."""
    return in_hull_edits[0]


# -- every preset starts inside -------------------------------------------------------------


def test_every_preset_starts_inside_the_hull() -> None:
    merl_hull = hull.load_hull()
    names, points = hull.merl_coordinates()
    assert len(names) == 100
    # Independently: Qhull's own facets hold every point (no clamp needed).
    eq = ConvexHull(points).equations
    assert float(np.max(points @ eq[:, :5].T + eq[:, 5])) <= 1e-12
    solver = default_solver()
    for x in points:
        assert float(merl_hull.violation(x)) <= 1e-12
        result = solver.solve(x, {"glossy": float(solver.values(x)[8])})
        assert not result.start_clamped and "outside the hull" not in result.message


@pytest.mark.slow
def test_every_preset_opens_inside_the_gamut() -> None:
    for name in nbrdf.list_materials():
        material = Material.open(name)
        assert not material.outside_merl_gamut, name
        assert material.gamut_distance == 0.0
        assert material.edit_hull is hull.load_hull()


def test_preset_edit_behaves_as_before() -> None:
    material = Material.open("blue-fabric")
    assert not material.outside_merl_gamut
    assert material.reachable_ranges() == {k: (0.0, 1.0) for k in material.attributes()}
    before = material.attributes()["glossy"]
    own = material.edit({"glossy": before + 0.05})
    x_own = material.x
    material.undo()
    old = material.edit({"glossy": before + 0.05}, gamut="merl")
    np.testing.assert_array_equal(material.x, x_own)  # same hull, same solver
    assert not own.start_clamped and not old.start_clamped
    assert "outside the hull" not in own.message
    info = material.info()
    assert info["outside_merl_gamut"] is False and info["gamut_distance"] == 0.0


# -- where an outside material stands -------------------------------------------------------


def test_outside_material_distance_and_edit_hull(outside: dict[str, Material]) -> None:
    merl_hull = hull.load_hull()
    for name, material in outside.items():
        assert material.outside_merl_gamut, name
        expected = _distance_scipy(merl_hull.points, material.x_source)
        assert material.gamut_distance == pytest.approx(expected, abs=1e-6), name
        # conv(MERL ∪ {source}): the source is a vertex and Qhull agrees on the facets.
        edit_hull = material.edit_hull
        points = np.vstack([merl_hull.points, material.x_source])
        ref = ConvexHull(points)
        assert len(points) - 1 in set(ref.vertices.tolist())
        assert edit_hull.n_facets == ref.nsimplex
        assert float(edit_hull.violation(material.x_source)) <= 1e-12
        assert float(edit_hull.violation(merl_hull.points).max()) <= 1e-12
        assert material.edit_hull is edit_hull  # cached
        info = material.info()
        assert info["outside_merl_gamut"] is True
        assert info["gamut_distance"] == pytest.approx(material.gamut_distance, abs=1e-12)


def test_reachable_ranges_cover_the_merl_scale_and_the_source(
    outside: dict[str, Material],
) -> None:
    solver = default_solver()
    for name, material in outside.items():
        ranges = material.reachable_ranges()
        values = material.attributes()
        rng = np.random.default_rng(8)
        # Random points of the edit hull (convex combinations of its vertices).
        samples = material.edit_hull.random_points(2000, rng)
        sampled = solver.values(samples)
        for j, key in enumerate(solver.attributes):
            lo, hi = ranges[key]
            assert lo <= 0.0 and hi >= 1.0, (name, key)
            assert lo - 1e-9 <= values[key] <= hi + 1e-9, (name, key)  # truthful, unclamped
            assert lo - 1e-7 <= sampled[:, j].min() and sampled[:, j].max() <= hi + 1e-7


def test_far_material_reports_values_outside_the_merl_scale(outside: dict[str, Material]) -> None:
    material = outside[FAR[0]]
    raw = material.attributes_raw()
    norm = hull.load_normalisation()
    values = material.attributes()
    # Normalised on the MERL scale, not clamped: the formula on the raw values.
    for j, key in enumerate(norm.attributes):
        expected = (raw[key] - norm.lo[j]) / (norm.hi[j] - norm.lo[j])
        assert values[key] == pytest.approx(expected, abs=1e-12)
    assert any(not 0.0 <= v <= 1.0 for v in values.values())


# -- edits from outside stay local ----------------------------------------------------------


def test_outside_material_stays_when_nothing_is_asked(outside: dict[str, Material]) -> None:
    for material in outside.values():
        material.goto(0)
        result = material.edit({})
        np.testing.assert_array_equal(material.x, material.x_source)
        assert result.reached == {}
        # Holding alone asks for nothing either.
        material.edit({}, hold=["glossy"])
        np.testing.assert_array_equal(material.x, material.x_source)


def _other_change(
    material: Material, key: str, step: float, gamut: str, reach: bool = True
) -> tuple[float, float, NDArray[np.float64]]:
    """Largest change of another attribute, share of the residual kept, new point
    (with ``reach``, the target must be reached; otherwise it may stop short, saying
    why)."""
    material.goto(0)
    a0 = material.attributes()
    result = material.edit({key: step}, relative=True, gamut=gamut)
    if reach or result.reached[key]:
        assert result.reached[key], result.message
    else:
        _say_why(result, key)
    a1 = material.attributes()
    other = max(abs(a1[k] - a0[k]) for k in a0 if k != key)
    return other, material.residual_weight, material.x


def test_edits_from_outside_start_where_the_material_is(outside: dict[str, Material]) -> None:
    for material in outside.values():
        ranges = material.reachable_ranges()
        for key in EDITED:
            lo, hi = ranges[key]
            for step in STEPS:
                material.goto(0)
                target = material.attributes()[key] + step
                if not lo <= target <= hi:
                    # Says why not: the target is beyond what its edit hull reaches.
                    with pytest.raises(InputError, match="must be in"):
                        material.edit({key: target})
                    continue
                result = material.edit({key: target})
                assert not result.start_clamped and "outside the hull" not in result.message
                assert result.inside_hull
                if not result.reached[key]:
                    _say_why(result, key)
                # Old behaviour, for contrast: the start is first clamped.
                material.goto(0)
                if 0.0 <= target <= 1.0:
                    old = material.edit({key: target}, gamut="merl")
                    assert old.start_clamped and "outside the hull" in old.message


def test_near_materials_edit_as_locally_as_presets(
    outside: dict[str, Material], bound: dict[tuple[str, float], float]
) -> None:
    """Done-when of issue 8 on materials 0.03-0.1 outside: no other attribute changes
    more than the same edit changes it on in-hull presets, and the first 0.05 step
    changes the attributes no more than 1.5 times the second."""
    for name in NEAR:
        material = outside[name]
        ranges = material.reachable_ranges()
        material.goto(0)
        start = material.attributes()
        for key in EDITED:
            lo, hi = ranges[key]
            for step in STEPS:
                if (key, step) not in bound or not lo <= start[key] + step <= hi:
                    continue
                other, _, _ = _other_change(material, key, step, "own")
                assert other <= bound[(key, step)] + 1e-9, (name, key, step, other)
                if abs(step) != 0.05 or not lo <= start[key] + 2 * step <= hi:
                    continue
                first = material.attributes()
                material.edit({key: start[key] + 2 * step})
                second = material.attributes()
                d1 = np.linalg.norm([first[k] - start[k] for k in start])
                d2 = np.linalg.norm([second[k] - first[k] for k in start])
                assert d1 <= 1.5 * d2, (name, key, step, d1, d2)


def test_small_edits_from_near_materials_keep_half_the_residual(
    outside: dict[str, Material],
) -> None:
    for name in NEAR:
        material = outside[name]
        for key in EDITED:
            for step in (0.05, -0.05):
                material.goto(0)
                if not 0.0 <= material.attributes()[key] + step <= 1.0:
                    continue
                _, kept, _ = _other_change(material, key, step, "own")
                assert kept >= 0.5, (name, key, step, kept)


def test_a_large_move_is_said(outside: dict[str, Material]) -> None:
    solver = default_solver()
    rng = np.random.default_rng(13)
    said = 0
    for x0 in solver.hull.random_points(30, rng):
        k = int(rng.integers(14))
        result = solver.solve(x0, {k: float(rng.random())})
        moved = float(np.linalg.norm(result.x - x0))
        assert ("a large move" in result.message) == (moved > LARGE_MOVE), result.message
        said += moved > LARGE_MOVE
    assert said > 0  # the sample does contain large moves


def test_own_gamut_edits_beat_the_clamp(outside: dict[str, Material]) -> None:
    """Every test material, near or far: the worst other-attribute change of ±0.05 edits
    in the own gamut is below that of the old clamp-first behaviour."""
    for name, material in outside.items():
        worst_own, worst_merl = 0.0, 0.0
        for key in EDITED:
            material.goto(0)
            a0 = material.attributes()[key]
            for step in (0.05, -0.05):
                if not 0.0 <= a0 + step <= 1.0:
                    continue
                worst_own = max(
                    worst_own, _other_change(material, key, step, "own", reach=False)[0]
                )
                worst_merl = max(worst_merl, _other_change(material, key, step, "merl")[0])
        assert worst_own < worst_merl, (name, worst_own, worst_merl)


# -- done-when of issue 8 on every out-of-gamut test material ------------------------------


def _radius(step: float) -> float:
    """The trust radius of a single-attribute edit asking for a change of ``step``."""
    return max(TRUST_RADIUS_MIN, TRUST_PER_UNIT * abs(step))


def test_trust_radius_is_what_in_hull_edits_move(
    in_hull_edits: tuple[dict[tuple[str, float], float], NDArray[np.float64]],
) -> None:
    """The radius per unit of change is the in-hull presets' p90 move (per unit) of the
    same ±0.05/±0.1 edits: most in-hull edits stay within it, a tenth do not."""
    per_unit = in_hull_edits[1]
    within = float(np.mean(per_unit <= TRUST_PER_UNIT))
    assert 0.85 <= within <= 0.95, within
    # Materials inside the MERL gamut keep the solver without a trust region.
    assert default_solver().trust_per_unit is None
    material = Material.open("gray-plastic")
    assert material.solver("own") is default_solver()


def test_every_outside_material_edits_locally(
    all_outside: dict[str, Material], bound: dict[tuple[str, float], float]
) -> None:
    """Issue 8's done-when, on each out-of-gamut test material and a ±0.05/±0.1 edit of
    each of :data:`DONE_WHEN`: the edit reaches its target or says why not (and then
    moved no further than the trust radius); a reached edit changes no other attribute
    more than the same edit changes it on the in-hull presets; a ±0.05 edit keeps at
    least half the residual; the first 0.05 step changes the attributes no more than
    1.5 times the second (when both are reached)."""
    stopped = 0
    for name, material in all_outside.items():
        ranges = material.reachable_ranges()
        material.goto(0)
        a0 = material.attributes()
        x0 = material.x_source
        for key in DONE_WHEN:
            lo, hi = ranges[key]
            for step in STEPS:
                if not lo <= a0[key] + step <= hi:
                    continue  # refused with the range (test_edits_from_outside_...)
                where = (name, key, step)
                material.goto(0)
                result = material.edit({key: a0[key] + step})
                assert not result.start_clamped and result.inside_hull, where
                a1, x1 = material.attributes(), material.x
                moved = float(np.linalg.norm(x1 - x0))
                assert moved <= _radius(step) + 1e-9, (*where, moved)
                other = max(abs(a1[k] - a0[k]) for k in a0 if k != key)
                # Reached or stopped short: no other attribute moves more than the
                # same edit moves it on some in-hull preset.
                assert other <= bound[(key, step)] + 1e-9, (*where, other)
                if result.reached[key]:
                    assert abs(a1[key] - (a0[key] + step)) <= 0.01, where
                else:
                    _say_why(result, key)
                    stopped += result.stopped_local
                if abs(step) != 0.05:
                    continue
                kept = material.residual_weight
                assert kept >= 0.5, (*where, kept)
                if not lo <= a0[key] + 2 * step <= hi:
                    continue
                second = material.edit({key: a0[key] + 2 * step})
                a2 = material.attributes()
                if not (result.reached[key] and second.reached[key]):
                    _say_why(second if result.reached[key] else result, key)
                    continue
                d1 = np.linalg.norm([a1[k] - a0[k] for k in a0])
                d2 = np.linalg.norm([a2[k] - a1[k] for k in a0])
                assert d1 <= 1.5 * d2, (*where, d1, d2)
    assert stopped > 0  # the cases include edits that need a large move


def test_a_stopped_edit_is_the_best_within_the_radius(all_outside: dict[str, Material]) -> None:
    """An edit that stops to stay local: without the trust region the same solver
    reaches the target by the move the message names, beyond the radius; within the
    radius no sampled point of the edit hull gets nearer the target."""
    material = all_outside["lambert-white"]
    material.goto(0)
    key = "plastic"
    a0 = material.attributes()[key]
    result = material.edit({key: a0 + 0.05})
    assert result.stopped_local and not result.reached[key], result.message
    own = material.solver("own")
    free = Solver(
        own.hull, own.functionals, own.normalisation, own.tol, (own.target_lo, own.target_hi)
    )
    x0 = material.x_source
    far = free.solve(x0, {key: a0 + 0.05})
    need = float(np.linalg.norm(far.x - x0))
    radius = _radius(0.05)
    assert far.reached[key] and need > radius
    assert f"needs a move of {need:.2f}" in result.message
    achieved = material.attributes()[key]
    # Random points of the ball ∩ edit hull: random directions, radii, kept if inside.
    rng = np.random.default_rng(81)
    d = rng.normal(size=(20000, 5))
    d *= (radius * rng.random(20000) ** 0.2 / np.linalg.norm(d, axis=1))[:, None]
    points = x0 + d
    points = points[own.hull.contains(points, 0.0)]
    assert len(points) > 100
    k = own.attributes.index(key)
    sampled = own.values(points)[:, k]
    assert np.min(np.abs(sampled - (a0 + 0.05))) >= abs(achieved - (a0 + 0.05)) - 1e-3
    # With a hold, the same: within the radius, the held attribute kept.
    material.goto(0)
    glossy = material.attributes()["glossy"]
    held = material.edit({key: a0 + 0.05}, hold=["glossy"])
    assert held.stopped_local and "while holding glossy" in held.message, held.message
    assert float(np.linalg.norm(material.x - x0)) <= radius + 1e-9
    assert abs(material.attributes()["glossy"] - glossy) <= 0.01
    assert a0 < material.attributes()[key] < a0 + 0.05


def test_trust_region_of_the_solver() -> None:
    """A solver given a trust region moves at most ``max(min, k·|Δy|)``; far enough it
    is the plain solver (the same point), and without one nothing changes."""
    plain = default_solver()
    names, points = hull.merl_coordinates()
    x0 = points[names.index("gray-plastic")]
    a0 = plain.values(x0)
    key = "glossy"
    k = plain.attributes.index(key)
    target = float(a0[k] + 0.1)
    free = plain.solve(x0, {key: target})
    need = float(np.linalg.norm(free.x - x0))
    assert free.reached[key] and free.trust_radius is None and not free.stopped_local
    # Radius half the move the target needs: stops on the ball, nearer the target.
    tight = Solver(plain.hull, plain.functionals, plain.normalisation, trust_per_unit=need * 5)
    result = tight.solve(x0, {key: target})
    assert result.trust_radius == pytest.approx(max(TRUST_RADIUS_MIN, need * 5 * 0.1))
    assert result.trust_radius < need and result.stopped_local and not result.reached[key]
    moved = float(np.linalg.norm(result.x - x0))
    assert moved == pytest.approx(result.trust_radius, rel=1e-4)
    assert a0[k] < result.values[k] < target - 0.01
    assert f"needs a move of {need:.2f}" in result.message and "to stay local" in result.message
    wide = Solver(plain.hull, plain.functionals, plain.normalisation, trust_per_unit=need * 20)
    np.testing.assert_array_equal(wide.solve(x0, {key: target}).x, free.x)


def test_cli_edit_says_it_stopped_to_stay_local(tmp_path: Path) -> None:
    path = tmp_path / "lambert-white.binary"
    merl.write(path, synthetic.outside_material("lambert-white"))
    out = tmp_path / "edited.binary"
    report = _main_json("edit", str(path), "-o", str(out), "--set", "plastic=+0.05")
    assert report["stopped_local"] is True and report["reached"] == {"plastic": False}
    assert "to stay local" in report["message"] and out.exists()
    gain = report["after"]["attributes"]["plastic"] - report["before"]["attributes"]["plastic"]
    assert 0.0 < gain < 0.05  # moved towards the target, as far as it may


# -- gamut mapping --------------------------------------------------------------------------


def test_parse_keep() -> None:
    attrs = ("a", "b", "c")
    assert parse_keep(None, attrs) == ()
    assert parse_keep("none", attrs) == ()
    assert parse_keep("all", attrs) == attrs
    assert parse_keep("b, a,b", attrs) == ("b", "a")
    assert parse_keep(["c"], attrs) == ("c",)
    with pytest.raises(InputError, match="unknown attribute 'd'"):
        parse_keep("a,d", attrs)


def test_nearest_is_the_euclidean_projection(outside: dict[str, Material]) -> None:
    merl_hull = hull.load_hull()
    eq = ConvexHull(merl_hull.points).equations
    for material in outside.values():
        material.goto(0)
        x0 = material.x
        result = material.bring_into_gamut(None)
        assert result.moved and result.kept == {}
        assert float(np.max(eq[:, :5] @ material.x + eq[:, 5])) <= 1e-9
        expected = _distance_scipy(merl_hull.points, x0)
        assert result.distance == pytest.approx(expected, abs=1e-5)
        assert material.info()["outside_merl_gamut"] is False
        assert material.undo()
        np.testing.assert_array_equal(material.x, x0)


def test_keep_one_attribute_within_tolerance_when_possible(outside: dict[str, Material]) -> None:
    merl_hull = hull.load_hull()
    for name, material in outside.items():
        for key in EDITED:
            material.goto(0)
            before = material.attributes()[key]
            result = material.bring_into_gamut([key])
            assert bool(merl_hull.contains(material.x, 1e-9))
            # The result is the saved file's read-back (result.x), not the state.
            assert result.after == pytest.approx(material.attributes(result.x), abs=1e-12)
            # The MERL hull is connected and spans [0, 1] for each attribute, so the
            # source's value can be kept exactly when it lies in [0, 1].
            if 0.0 <= before <= 1.0:
                assert result.kept[key], (name, key, result.message)
                assert abs(result.after[key] - before) <= KEEP_TOL
            else:
                assert not result.kept[key]
                assert "cannot be kept" in result.message and key in result.message
                # The closest a hull point gets is the MERL extreme on that side.
                assert result.after[key] == pytest.approx(0.0 if before < 0 else 1.0, abs=2e-3)


def test_keep_all_is_nearest_in_attribute_space(outside: dict[str, Material]) -> None:
    solver = default_solver()
    merl_hull = hull.load_hull()
    rng = np.random.default_rng(9)
    samples = np.concatenate([merl_hull.points, merl_hull.random_points(20000, rng)])
    for material in outside.values():
        material.goto(0)
        a0 = solver.values(material.x)
        result = material.bring_into_gamut("all")
        ours = float(np.sum((np.array(list(result.after.values())) - a0) ** 2))
        sampled = float(np.min(np.sum((solver.values(samples) - a0) ** 2, axis=1)))
        assert ours <= sampled + 1e-6
        assert set(result.kept) == set(solver.attributes)


def test_bring_into_gamut_of_a_preset_does_nothing() -> None:
    material = Material.open("gray-plastic")
    result = material.bring_into_gamut("glossy")
    assert not result.moved and result.distance == 0.0 and "already inside" in result.message
    assert not material.can_undo


@pytest.mark.parametrize(
    ("name", "keep"),
    [("beckmann-dark-glossy", "all"), ("ggx-saturated-red-plastic", "glossy,rough")],
)
def test_a_mapped_material_reopens_inside_the_merl_gamut(name: str, keep: str) -> None:
    # Two mappings whose optimum lies on the hull's boundary and whose saved table
    # used to read back about 1e-3 outside it (so the file re-opened "outside").
    material = Material(source=synthetic.outside_material(name), name=name)
    result = material.bring_into_gamut(keep)
    assert result.moved
    reopened = Material(source=material.to_merl(), name="reopened")
    merl_points = hull.load_hull().points
    assert reopened.gamut_distance <= OUTSIDE_TOL, reopened.gamut_distance
    assert _distance_scipy(merl_points, reopened.x) <= OUTSIDE_TOL
    assert result.readback_distance == pytest.approx(reopened.gamut_distance, abs=1e-6)
    # The state is inside the MERL hull too, and the result is the file's read-back
    # (issue 19: the report equals what re-opening the file reads).
    assert _distance_scipy(merl_points, material.x) <= OUTSIDE_TOL
    back = reopened.attributes()
    assert max(abs(back[k] - result.after[k]) for k in back) <= 1e-6
    for key, kept in result.kept.items():
        assert kept == (abs(result.after[key] - result.before[key]) <= KEEP_TOL)


# -- the command line -----------------------------------------------------------------------


def _main_json(*args: str) -> dict[str, Any]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = cli.main([*args, "--json"])
    assert status == 0, err.getvalue()
    data: dict[str, Any] = json.loads(out.getvalue())
    return data


@pytest.fixture(scope="module")
def outside_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("gamut") / "gray-pushed.binary"
    merl.write(path, synthetic.outside_material(NEAR[0]))
    return path


def test_cli_info_and_gamut_keep(outside_file: Path, tmp_path: Path) -> None:
    info = _main_json("info", str(outside_file))
    assert info["outside_merl_gamut"] is True and info["gamut_distance"] > 0.0
    out = tmp_path / "in.binary"
    report = _main_json("gamut", str(outside_file), "-o", str(out), "--keep", "glossy,bright")
    assert set(report["before"]) == set(report["after"]) == set(info["attributes"])
    assert len(report["before"]) == 14
    assert report["before"] == pytest.approx(info["attributes"], abs=1e-12)
    assert report["kept"] == {"glossy": True, "bright": True}
    assert report["distance"] > 0.0 and report["moved"]
    again = _main_json("info", str(out))
    assert again["outside_merl_gamut"] is False
    assert report["input_outside_merl_gamut"] is True
    assert report["input_gamut_distance"] == pytest.approx(info["gamut_distance"], abs=1e-12)
    assert report["gamut_distance_after"] == pytest.approx(again["gamut_distance"], abs=1e-6)
    # The saved file, re-opened, has the attributes the report promised (within the
    # re-projection error of a save).
    for key in ("glossy", "bright"):
        assert abs(again["attributes"][key] - info["attributes"][key]) <= 0.03


def test_cli_gamut_of_a_preset_reports_where_its_file_lies(tmp_path: Path) -> None:
    report = _main_json("gamut", "gray-plastic", "-o", str(tmp_path / "g.binary"), "--nearest")
    assert report["moved"] is False
    assert report["gamut_distance_after"] == 0.0 and report["gamut_distance"] == 0.0
    assert report["outside_merl_gamut"] is report["input_outside_merl_gamut"] is False


def test_cli_edit_gamut_choice(outside_file: Path, tmp_path: Path) -> None:
    own = _main_json(
        "edit", str(outside_file), "-o", str(tmp_path / "a.binary"), "--set", "glossy=+0.05"
    )
    merl_rep = _main_json(
        "edit",
        str(outside_file),
        "-o",
        str(tmp_path / "b.binary"),
        "--set",
        "glossy=+0.05",
        "--gamut",
        "merl",
    )
    assert own["gamut"] == "own" and not own["start_clamped"]
    assert merl_rep["gamut"] == "merl" and merl_rep["start_clamped"]
    assert "outside the hull" in merl_rep["message"]
    assert own["outside_merl_gamut"] is True


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--keep", "shiny"], "unknown attribute 'shiny'"),
        ([], "say what to keep"),
        (["--keep", "glossy", "--nearest"], "exclude each other"),
    ],
)
def test_cli_gamut_errors(outside_file: Path, tmp_path: Path, args: list[str], match: str) -> None:
    out = tmp_path / "x.binary"
    proc = run_cli("gamut", str(outside_file), "-o", str(out), *args)
    assert proc.returncode == 2
    assert match in proc.stderr and proc.stderr.count("\n") == 1
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert not out.exists()


def test_cli_gamut_refuses_to_overwrite(outside_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "exists.binary"
    out.write_bytes(b"keep me")
    proc = run_cli("gamut", str(outside_file), "-o", str(out), "--nearest")
    assert proc.returncode == 2 and "file exists" in proc.stderr
    assert out.read_bytes() == b"keep me"


def test_cli_gamut_refuses_its_input_and_a_folder_as_output(
    outside_file: Path, tmp_path: Path
) -> None:
    # The one overwrite rule (fileio.check_target), before any work: even --force
    # never replaces the input, and a folder is never a file name.
    source = tmp_path / "source.binary"
    source.write_bytes(outside_file.read_bytes())
    before = source.read_bytes()
    same = run_cli("gamut", str(source), "-o", str(source), "--nearest", "--force")
    assert same.returncode == 2 and "is also an input" in same.stderr
    assert same.stderr.count("\n") == 1 and same.stdout == ""
    assert source.read_bytes() == before
    folder = run_cli("gamut", str(source), "-o", str(tmp_path) + "/", "--nearest")
    assert folder.returncode == 2 and "folder name" in folder.stderr


def test_space_report_cross_checks_the_published_points() -> None:
    from brdfedit.commands.space import hull_report

    report = hull_report()
    names, published = hull.published_merl_coordinates()
    points = hull.merl_coordinates()[1]
    eq = ConvexHull(points).equations
    x = published / 100.0
    outside_ref = np.max(x @ eq[:, :5].T + eq[:, 5], axis=1) > 1e-9
    assert report["points"] == 100 and report["facets"] == len(eq)
    assert report["published_outside"] == int(outside_ref.sum())
    far = names.index(report["published_farthest"])
    expected = _distance_scipy(points, x[far])
    assert report["published_distance_max"] == pytest.approx(expected, abs=1e-6)
