"""Tests of :mod:`brdfedit.sweep` (issue 9, points 3–4).

Independent expectations: equal attribute steps (a formula), the published CIEDE2000
test pairs of Sharma, Wu and Dalal (2005) for the image differences, the hull rebuilt
here with scipy for the feasibility of every step.
"""

from __future__ import annotations

import colour
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from brdfedit import hull, synthetic
from brdfedit import sweep as S
from brdfedit.errors import InputError
from brdfedit.functionals import ATTRIBUTES
from brdfedit.material import Material

FABRIC, METAL = "blue-fabric", "chrome"
#: The issue's tolerance on a sweep's steps.
STEP_TOL = 0.01
#: Sharma et al. (2005), Table 1, pairs 17–20: reference (50, 2.5, 0) and ΔE00.
SHARMA_REFERENCE = (50.0, 2.5, 0.0)
SHARMA_PAIRS = (
    ((73.0, 25.0, -18.0), 27.1492),
    ((61.0, -5.0, 29.0), 22.8977),
    ((56.0, -27.0, -3.0), 31.9030),
    ((58.0, 24.0, 15.0), 19.4535),
)
#: colour-science's sRGB ↔ Lab round trip moves Lab by ~1e-3 (its sRGB matrix and D65
#: white are rounded differently), which moves ΔE00 by up to ~2e-3.
DE_TOL = 5e-3


@pytest.fixture(scope="module")
def fabric() -> Material:
    return Material.open(FABRIC)


@pytest.fixture(scope="module")
def metal(fabric: Material) -> Material:
    return Material.open(METAL, space=fabric.space)


@pytest.fixture(scope="module")
def qhull_inside() -> object:
    # The MERL hull edits use: of our projections of the 100 presets, rebuilt by scipy.
    _, points = hull.merl_coordinates()
    eq = ConvexHull(points).equations

    def inside(x: np.ndarray) -> bool:
        return bool(np.all(eq[:, :5] @ x + eq[:, 5] <= 1e-9))

    return inside


def test_sweep_takes_equal_monotone_steps(fabric: Material, qhull_inside: object) -> None:
    steps = S.sweep(fabric, "metallic", 0.9, 6)
    assert len(steps) == 7 and [s.index for s in steps] == list(range(7))
    start = fabric.attributes()["metallic"]
    assert steps[0].achieved == pytest.approx(start, abs=1e-12)
    assert np.array_equal(steps[0].lab, fabric.lab)
    expected = start + (0.9 - start) * np.arange(7) / 6
    achieved = np.array([s.achieved for s in steps])
    stop = S.hull_stop(steps)
    reached = slice(None) if stop is None else slice(0, stop)
    # Equally spaced within 0.01 where reached, and strictly increasing there.
    assert np.max(np.abs(achieved[reached] - expected[reached])) <= STEP_TOL
    assert np.all(np.diff(achieved[reached]) > 0)
    assert stop is None  # metallic 0.9 is reachable from blue fabric
    for s in steps[1:]:
        assert qhull_inside(s.x)  # type: ignore[operator]
        assert np.array_equal(s.lab[:, 1:], fabric.lab[:, 1:])  # colour untouched
        assert s.attributes["metallic"] == pytest.approx(s.achieved)
        assert s.reached
    # The material itself is unchanged.
    assert not fabric.edited
    # Downwards too: glossy of chrome to 0.1.
    down = S.sweep(Material.open(METAL, space=fabric.space), "glossy", 0.1, 4)
    values = np.array([s.achieved for s in down])
    assert np.all(np.diff(values) < 0)


def test_hull_stop_reports_the_first_unreached_step(fabric: Material) -> None:
    steps = S.sweep(fabric, "bright", 0.5, 2)
    assert S.hull_stop(steps) is None
    stopped = [*steps[:2], S.SweepStep(2, 0.5, 0.4, False, steps[2].x, steps[2].lab, {}, "hull")]
    assert S.hull_stop(stopped) == 2


def test_sweep_of_an_outside_material_moves_as_its_edits_do() -> None:
    # Issue 8's rule: from outside the MERL gamut a sweep's steps move in the material's
    # own edit hull, locally, exactly as `edit` moves it; "merl" clamps the start first.
    material = Material(source=synthetic.outside_material("ggx-rough-silver"), name="silver")
    assert material.outside_merl_gamut
    start = material.attributes()["fabric"]
    goal = min(1.0, start + 0.4)
    steps = S.sweep(material, "fabric", goal, 4)
    np.testing.assert_array_equal(material.x, material.x_source)  # not changed
    first = steps[1]
    edit = material.solver("own").solve(material.x, {"fabric": first.target})
    np.testing.assert_allclose(first.x, edit.x, atol=1e-12)
    assert not edit.start_clamped
    clamped = S.sweep(material, "fabric", goal, 4, gamut="merl")
    merl_first = material.solver("merl").solve(material.x, {"fabric": first.target})
    assert merl_first.start_clamped
    np.testing.assert_allclose(clamped[1].x, merl_first.x, atol=1e-12)
    # The own-hull step stays near the material; the clamped one jumps to the hull.
    own_move = float(np.linalg.norm(first.x - material.x))
    merl_move = float(np.linalg.norm(clamped[1].x - material.x))
    assert own_move < merl_move
    assert merl_move >= material.gamut_distance - 1e-9
    with pytest.raises(InputError, match="unknown gamut"):
        S.sweep(material, "fabric", goal, 4, gamut="mine")


def test_sweep_rejects_bad_arguments(fabric: Material) -> None:
    for args in (("shiny", 0.5, 3), ("glossy", 1.5, 3), ("glossy", 0.5, 0), ("glossy", 0.5, 65)):
        with pytest.raises(InputError):
            S.sweep(fabric, *args)  # type: ignore[arg-type]


def test_interpolation_rows(fabric: Material, metal: Material, qhull_inside: object) -> None:
    result = S.interpolate(fabric, metal, 6)
    assert len(result.linear) == len(result.perceptual) == 7
    lab_a, lab_b = fabric.lab, metal.lab
    y_a = np.array([fabric.attributes()[k] for k in ATTRIBUTES])
    y_b = np.array([metal.attributes()[k] for k in ATTRIBUTES])
    for k, (lin, per) in enumerate(zip(result.linear, result.perceptual, strict=True)):
        t = k / 6
        assert lin.t == per.t == pytest.approx(t)
        # Linear: straight in (L, a, b).
        assert np.allclose(lin.lab, (1 - t) * lab_a + t * lab_b, atol=1e-12)
        # Perceptual: a and b as the linear row; targets on the straight attribute line.
        assert np.allclose(per.lab[:, 1:], lin.lab[:, 1:], atol=1e-12)
        target = np.array([per.targets[a] for a in ATTRIBUTES])
        assert np.allclose(target, (1 - t) * y_a + t * y_b, atol=1e-12)
        if 0 < k < 6:
            assert qhull_inside(per.x)  # type: ignore[operator]
            # Closer to the attribute line than the linear row at every interior step.
            assert per.attribute_error < lin.attribute_error
    assert np.allclose(result.perceptual[0].lab, lab_a) and np.allclose(
        result.perceptual[-1].lab, lab_b
    )
    assert result.pc_linear == []
    data = result.to_dict()
    assert len(data["attribute_step_sizes"]["perceptual"]) == 6
    assert data["attribute_step_cv"]["perceptual"] >= 0.0


def test_pc_row_is_straight_in_the_coefficients(fabric: Material, metal: Material) -> None:
    result = S.interpolate(fabric, metal, 4, pc_row=True)
    space = fabric.space
    alpha_a, alpha_b = space.lab_to_alpha(fabric.lab), space.lab_to_alpha(metal.lab)
    assert list(result.rows()) == ["linear", "perceptual", "pc_linear"]
    for k, step in enumerate(result.pc_linear):
        t = k / 4
        assert np.allclose(space.lab_to_alpha(step.lab), (1 - t) * alpha_a + t * alpha_b, atol=1e-9)
    assert np.allclose(result.pc_linear[0].lab, fabric.lab, atol=1e-9)
    assert np.allclose(result.pc_linear[-1].lab, metal.lab, atol=1e-9)
    # x = L/100 is not linear in α: the interior points differ from the linear row's.
    assert not np.allclose(result.pc_linear[2].x, result.linear[2].x, atol=1e-3)


def _srgb(lab: tuple[float, float, float]) -> np.ndarray:
    return np.asarray(colour.XYZ_to_sRGB(colour.Lab_to_XYZ(np.array(lab))), dtype=float)


def test_frame_differences_match_published_ciede2000_pairs() -> None:
    ref = _srgb(SHARMA_REFERENCE)
    for lab, published in SHARMA_PAIRS:
        frames = [ref.reshape(1, 1, 3), _srgb(lab).reshape(1, 1, 3)]
        assert S.frame_differences(frames)[0] == pytest.approx(published, abs=DE_TOL)
    # Mean over pixels: two pixels, two pairs.
    pair_a, pair_b = SHARMA_PAIRS[0], SHARMA_PAIRS[1]
    one = np.stack([ref, ref]).reshape(1, 2, 3)
    two = np.stack([_srgb(pair_a[0]), _srgb(pair_b[0])]).reshape(1, 2, 3)
    mean = (pair_a[1] + pair_b[1]) / 2
    assert S.frame_differences([one, two])[0] == pytest.approx(mean, abs=DE_TOL)


def test_uniformity_is_the_cv_of_the_steps() -> None:
    ref = _srgb(SHARMA_REFERENCE).reshape(1, 1, 3)
    (lab_a, d_a), (lab_b, d_b) = SHARMA_PAIRS[0], SHARMA_PAIRS[1]
    frames = [_srgb(lab_a).reshape(1, 1, 3), ref, _srgb(lab_b).reshape(1, 1, 3)]
    steps = np.array([d_a, d_b])
    assert S.uniformity(frames) == pytest.approx(steps.std() / steps.mean(), abs=1e-4)
    # uint8 frames in even grey steps: equal differences, CV ≈ 0 (rounding aside).
    grey = [np.full((4, 4, 3), v, np.uint8) for v in (60, 90, 120, 150)]
    assert S.uniformity(grey) < 0.1
    with pytest.raises(InputError):
        S.uniformity(grey[:1])
    with pytest.raises(InputError):
        S.frame_differences([grey[0], np.zeros((2, 2, 3), np.uint8)])


def test_flip_differences_between_frames() -> None:
    # Issue 19 part 6: ꟻLIP between successive frames. Identical frames differ by 0;
    # black against white is about the largest difference ꟻLIP gives (near 1).
    black = np.zeros((24, 24, 3), dtype=np.uint8)
    white = np.full((24, 24, 3), 255, dtype=np.uint8)
    steps = S.flip_differences([black, black, white])
    assert steps[0] == 0.0 and steps[1] > 0.9
    grey = np.full((24, 24, 3), 128, dtype=np.uint8)
    half = S.flip_differences([black, grey, white])
    assert 0.0 < half[0] < steps[1] and 0.0 < half[1] < steps[1]
    assert S.uniformity_of(half) == pytest.approx(np.std(half) / np.mean(half))
    with pytest.raises(InputError):
        S.flip_differences([black])
    with pytest.raises(InputError):
        S.flip_differences([black, np.zeros((8, 8, 3), dtype=np.uint8)])
