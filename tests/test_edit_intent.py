"""Edits that do what the artist means (issue 20): locks bind every move, "keep the
others", colour that stays, and how sure each value is."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from brdfedit import config, functionals
from brdfedit.errors import InputError
from brdfedit.hull import Hull
from brdfedit.solver import LOCK_TOL, Solver, default_solver

try:
    config.serrano_dir()
    HAVE_DATA = True
except Exception:  # pragma: no cover - depends on the machine
    HAVE_DATA = False

needs_data = pytest.mark.skipif(not HAVE_DATA, reason="serrano2016 dataset not available")

#: Three linear functionals on the unit cube (rows: attributes), for closed forms.
LINEAR = np.array(
    [
        [1.0, -2.0, 0.5, 0.0, 1.5],
        [0.5, 1.0, 0.0, -1.0, 0.0],
        [0.0, 0.5, 1.0, 1.0, -0.5],
    ]
)


class _Linear:
    def evaluate(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(x) @ LINEAR.T

    def gradient(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.broadcast_to(LINEAR, (*np.shape(x)[:-1], *LINEAR.shape)).copy()


@pytest.fixture(scope="module")
def linear(tmp_path_factory: pytest.TempPathFactory) -> tuple[Solver, NDArray[np.float64]]:
    """A solver over the unit cube with :data:`LINEAR`, and its normalised rows."""
    cube = np.array(np.meshgrid(*[[0.0, 1.0]] * 5)).reshape(5, -1).T
    config.set_cache_dir(tmp_path_factory.mktemp("cache"))
    try:
        solver = Solver(Hull(cube), _Linear(), None)
    finally:
        config.set_cache_dir(None)
    lo = np.sum(np.minimum(LINEAR, 0), axis=1)
    hi = np.sum(np.maximum(LINEAR, 0), axis=1)
    return solver, LINEAR / (hi - lo)[:, None]


# ------------------------------------------------------------------ keep the others


def test_still_gives_the_closed_form_least_change_point(
    linear: tuple[Solver, NDArray[np.float64]],
) -> None:
    # Setting ŷ_0 by Δ while minimising ‖C_o d‖² + μ‖d‖² (C_o the normalised other
    # rows): d = M⁻¹c (Δ / cᵀM⁻¹c), M = C_oᵀC_o + μI (Lagrange), inside the cube.
    solver, rows = linear
    x0 = np.full(5, 0.5)
    y0 = solver.values(x0)
    mu = 1e-4  # the solver's tie-break weight (_STILL_MU)
    m_inv = np.linalg.inv(rows[1:].T @ rows[1:] + mu * np.eye(5))
    c = rows[0]
    for delta in (0.05, -0.1):
        result = solver.solve(x0, {0: y0[0] + delta}, others="still")
        expected = x0 + m_inv @ c * (delta / (c @ m_inv @ c))
        np.testing.assert_allclose(result.x, expected, atol=1e-6)
        free = solver.solve(x0, {0: y0[0] + delta})
        # The free edit is the orthogonal step: it moves the others more.
        np.testing.assert_allclose(free.x, x0 + delta * c / (c @ c), atol=1e-5)
        assert result.others == "still" and free.others == "free"
        moved = np.array(list(result.others_moved.values()))
        np.testing.assert_allclose(moved, rows[1:] @ (expected - x0), atol=1e-6)
        assert np.sum(moved**2) < np.sum(np.array(list(free.others_moved.values())) ** 2)


def test_unknown_others_mode_is_an_input_error(linear: tuple[Solver, NDArray[np.float64]]) -> None:
    solver, _ = linear
    with pytest.raises(InputError, match="others must be one of free, still"):
        solver.solve(np.full(5, 0.5), {0: 0.5}, others="frozen")


def test_hold_near_is_the_orthogonal_projection_onto_the_locks(
    linear: tuple[Solver, NDArray[np.float64]],
) -> None:
    # Keeping ŷ_1 and ŷ_2 of the reference: the nearest point to the proposal on the
    # plane W(x − ref) = 0 is p − Wᵀ(WWᵀ)⁻¹W(p − ref).
    solver, rows = linear
    ref = np.full(5, 0.5)
    proposal = ref + np.array([0.1, -0.05, 0.08, 0.02, -0.1])
    w = rows[1:]
    expected = proposal - w.T @ np.linalg.solve(w @ w.T, w @ (proposal - ref))
    move = solver.hold_near(ref, proposal, [1, 2])
    assert move.held and move.adjusted and not move.blocked
    np.testing.assert_allclose(move.x, expected, atol=1e-6)
    # A proposal that keeps them already is left as it is.
    same = solver.hold_near(ref, expected, [1, 2])
    assert not same.adjusted
    np.testing.assert_array_equal(same.x, expected)


@needs_data
@pytest.mark.parametrize("attribute", ["glossy", "metallic", "bright", "rubber"])
def test_still_reaches_what_free_reaches_and_moves_the_others_less(attribute: str) -> None:
    solver = default_solver()
    k = solver.attributes.index(attribute)
    rng = np.random.default_rng(20)
    points = solver.hull.points[rng.choice(len(solver.hull.points), 5, replace=False)]
    for x0 in solver.hull.nudge(points):
        y0 = solver.values(x0)
        for delta in (0.05, -0.1):
            target = float(np.clip(y0[k] + delta, 0.0, 1.0))
            free = solver.solve(x0, {attribute: target}, hold=["soft"] if k != 5 else [])
            still = solver.solve(
                x0, {attribute: target}, hold=["soft"] if k != 5 else [], others="still"
            )
            assert still.inside_hull
            if free.reached[attribute]:
                assert still.reached[attribute], still.message
            if k != 5:
                assert still.held_drift["soft"] <= 1e-3
            ss = {r.others: sum(v * v for v in r.others_moved.values()) for r in (free, still)}
            assert ss["still"] <= ss["free"] + 1e-9, ss


# ------------------------------------------------------------------------ the locks


@pytest.fixture()
def material():  # type: ignore[no-untyped-def]
    if not HAVE_DATA:
        pytest.skip("datasets not available")
    from brdfedit.material import Material

    try:
        return Material.open("red-fabric")
    except Exception as exc:  # pragma: no cover - depends on the machine
        pytest.skip(f"preset not available: {exc}")


LOCKS = frozenset({"ceramic", "soft"})


def _drift(before: dict[str, float], after: dict[str, float]) -> float:
    return max(abs(after[k] - before[k]) for k in LOCKS)


def test_a_jump_keeps_the_locked_attributes(material) -> None:  # type: ignore[no-untyped-def]
    # The space view's pick: without locks this very jump moves them (checked first).
    before = material.attributes()
    proposal = material.x + np.array([0.08, -0.06, 0.0, 0.0, 0.0])
    assert _drift(before, material.attributes(proposal)) > 0.02
    material.locks = LOCKS
    material.jump_to(proposal, "pick")
    assert _drift(before, material.attributes()) <= LOCK_TOL
    assert np.linalg.norm(material.x - before_x(material)) > 0.01  # it did move


def before_x(material) -> NDArray[np.float64]:  # type: ignore[no-untyped-def]
    return np.asarray(material.history[-2].lab[:, 0] / 100.0)


def test_set_lab_keeps_the_locks_and_the_walked_attribute(material) -> None:  # type: ignore[no-untyped-def]
    # The contour walk and the sweep step put coordinates directly (set_lab).
    before = material.attributes()
    lab = material.lab
    lab[:2, 0] += np.array([5.0, -4.0])
    material.locks = LOCKS
    material.set_lab(lab, "along the contour", keep=("glossy",))
    after = material.attributes()
    assert _drift(before, after) <= LOCK_TOL
    assert abs(after["glossy"] - before["glossy"]) <= LOCK_TOL
    # The colour channels came through unchanged.
    np.testing.assert_array_equal(material.lab[:, 1:], lab[:, 1:])


def test_an_edit_and_a_sweep_hold_the_locks(material) -> None:  # type: ignore[no-untyped-def]
    from brdfedit import sweep

    material.locks = LOCKS
    before = material.attributes()
    steps = sweep.sweep(material, "glossy", min(1.0, before["glossy"] + 0.2), 3)
    for step in steps:
        assert _drift(before, step.attributes) <= LOCK_TOL
    result = material.edit({"glossy": before["glossy"] + 0.1})
    assert set(result.held) == LOCKS
    assert _drift(before, material.attributes()) <= LOCK_TOL
    # The history says what happened: before → reached, and the target.
    label = material.history[-1].label
    reached = material.attributes()["glossy"]
    assert label.startswith(
        f"glossy {before['glossy']:.3f} → {reached:.3f}, target {before['glossy'] + 0.1:.3f}"
    )


def test_a_jump_that_cannot_keep_the_locks_is_refused(material) -> None:  # type: ignore[no-untyped-def]
    # Five coordinates cannot keep thirteen attributes anywhere but where they are.
    from brdfedit.functionals import ATTRIBUTES

    material.locks = frozenset(ATTRIBUTES[:13])
    n = len(material.history)
    with pytest.raises(InputError, match="cannot keep"):
        material.jump_to(material.x + np.array([0.1, 0.1, 0.0, 0.0, 0.0]), "pick")
    assert len(material.history) == n


# ----------------------------------------------------------------------------- colour


@needs_data
@pytest.mark.parametrize("name", ["red-plastic", "gold-metallic-paint", "green-acrylic"])
def test_colour_keep_restores_the_albedo_ab(name: str, tmp_path: Path) -> None:
    from brdfedit.material import Material

    material = Material.open(name)
    start = material.colour()
    attrs = material.attributes()
    key = "metallic" if attrs["metallic"] < 0.6 else "bright"
    result = material.edit({key: attrs[key] + 0.3 if attrs[key] < 0.6 else attrs[key] - 0.3})
    followed = material.colour()
    material.undo()
    kept_result = material.edit(
        {key: attrs[key] + 0.3 if attrs[key] < 0.6 else attrs[key] - 0.3}, colour="keep"
    )
    # The attributes do not depend on a, b: the same as the plain edit.
    assert kept_result.achieved[key] == pytest.approx(result.achieved[key], abs=1e-9)
    out = material.save(tmp_path / f"{name}.binary")
    saved = Material.open(out).colour()
    assert math.hypot(*(saved[1:] - start[1:])) <= 1.0, (start, saved)
    # Without it the colour drifts (the reason for the rule).
    assert math.hypot(*(followed[1:] - start[1:])) > 1.0


# ----------------------------------------------------------------------- how sure


def test_conformal_half_widths_on_gaussian_errors() -> None:
    # |N(0, σ)| errors: the 90 % half-width is σ·1.6449, and out of fold about 90 % of
    # the rows fall within the half-width of the other folds.
    rng = np.random.default_rng(3)
    sigma = np.array([0.1, 0.2])
    errors = np.abs(rng.normal(size=(4000, 2)) * sigma)
    folds = np.arange(4000) % 10
    q, coverage = functionals.conformal_half_widths(errors, folds, 0.9)
    np.testing.assert_allclose(q, 1.6449 * sigma, rtol=0.05)
    np.testing.assert_allclose(coverage, 0.9, atol=0.015)
    with pytest.raises(InputError):
        functionals.conformal_half_widths(errors, folds, 1.5)


@needs_data
def test_intervals_are_calibrated_out_of_fold() -> None:
    intervals = functionals.load_intervals()
    assert intervals.level == 0.9
    assert np.all((intervals.coverage >= 0.88) & (intervals.coverage <= 0.92)), intervals.coverage
    # About 1.645 RMSE of the cross-validated errors (0.11-0.17 MOS): 0.15-0.3.
    assert np.all((intervals.half_width > 0.1) & (intervals.half_width < 0.4))


@needs_data
def test_info_gives_each_attribute_its_interval(material) -> None:  # type: ignore[no-untyped-def]
    from brdfedit.hull import load_normalisation

    info = material.info()
    q = functionals.load_intervals().half_width
    scale = load_normalisation().scale
    for i, key in enumerate(functionals.ATTRIBUTES):
        lo, hi = info["attribute_intervals"][key]
        value = info["attributes"][key]
        assert lo < value < hi
        assert hi - lo == pytest.approx(2 * q[i] * scale[i], rel=1e-9)
        assert value - lo == pytest.approx(hi - value, rel=1e-9)
    # brdfedit info prints them beside the values.
    from brdfedit.commands.info import format_info

    text = format_info(info)
    lo, hi = info["attribute_intervals"]["glossy"]
    assert f"{lo:6.3f} .. {hi:6.3f}" in text and "90% interval" in text


@needs_data
def test_bringing_into_the_gamut_keeps_the_locks_too() -> None:
    # The gamut map keeps the locked attributes along with those asked for: with a
    # lock it reports the lock among the kept, and it moves that attribute less than
    # the geometric nearest point does.
    from brdfedit import synthetic
    from brdfedit.material import Material

    material = Material(source=synthetic.outside_material("lambert-white"), name="white")
    before = material.attributes()
    nearest = material.bring_into_gamut(None)
    assert nearest.kept == {}
    material.undo()
    material.locks = frozenset({"bright"})
    locked = material.bring_into_gamut(None)
    assert set(locked.kept) == {"bright"}
    assert abs(locked.after["bright"] - before["bright"]) <= abs(
        nearest.after["bright"] - before["bright"]
    )


def test_the_analytic_editor_holds_the_locks() -> None:
    # The editor's analytic-model sliders solve with the window's locks as holds
    # (gui.fitted._solve): the attribute a free edit moves most stays put when locked.
    from brdfedit.gui import fitted
    from test_analytic import _inside_template
    from test_analytic import synthetic_editor as make_editor

    editor = make_editor.__wrapped__()  # type: ignore[attr-defined]
    start = _inside_template()
    before = editor.attributes(start)
    targets = {"glossy": min(before["glossy"] + 0.15, 0.95)}
    free, _ = fitted._solve(editor, start, targets)
    moved = {k: abs(free.attributes[k] - before[k]) for k in before if k != "glossy"}
    lock = max(moved, key=lambda k: moved[k])
    assert moved[lock] > 0.02
    held, _ = fitted._solve(editor, start, targets, (lock,))
    assert abs(held.attributes[lock] - before[lock]) <= 0.01
    assert held.reached["glossy"] or "unreachable" in held.message
