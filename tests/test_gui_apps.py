"""The application panels in the real window (marked ``gui``): contour, compare, sweep,
similar presets and the analysis window. Uses the window driver of ``test_gui``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from brdfedit.gui.settings import Settings
from brdfedit.gui.state import ABMode
from test_gui import _picture, _settled, _wait, run_gui
from test_gui import user_dirs as user_dirs  # fixtures, re-exported for this module

gui = pytest.mark.gui


@gui
def test_moving_along_the_contour_holds_the_attribute(
    x_display: str,
    user_dirs: Path,
) -> None:
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        seen["x0"] = state.snap.x.copy()
        seen["before"] = dict(state.snap.attributes)
        seen["segments"] = state.apps.contour_cache["segments"].copy()
        seen["box"] = state.view.space_cache["space"]["box"].copy()
        pixels = _picture(ctx, state)
        ctx.item_click("//Space/##contour-forward")
        _wait(ctx, lambda: _settled(state) and state.snap.can_undo, 60.0, "the contour move")
        seen["x1"] = state.snap.x.copy()
        seen["after"] = dict(state.snap.attributes)
        seen["origin"] = state.apps.contour_origin
        seen["history"] = state.snap.history
        seen["picture"] = float(np.abs(_picture(ctx, state) - pixels).mean())
        # Fig. 15: the start beside the current material, in the A/B split view.
        ctx.item_click("//Space/Show beside the start")
        _wait(ctx, lambda: state.apps.reference is not None, 120.0, "the start as B")
        seen["reference"] = dict(state.apps.reference.attributes)
        seen["ab_mode"] = state.view.ab_mode

    run_gui(body, source="red-fabric", settings=Settings(attribute="glossy", pair=(0, 1)))
    x0, x1 = seen["x0"], seen["x1"]
    before, after = seen["before"], seen["after"]
    # The drawn contour passes through the material's point (within a grid cell).
    ends = seen["segments"].reshape(-1, 2)
    cell = (seen["box"][0, 1] - seen["box"][0, 0]) / 48
    assert np.hypot(ends[:, 0] - x0[0], ends[:, 1] - x0[1]).min() < cell
    # The move held the attribute and changed the material (and its look).
    assert abs(after["glossy"] - before["glossy"]) <= 0.01
    assert np.hypot(x1[0] - x0[0], x1[1] - x0[1]) > 0.02
    np.testing.assert_allclose(x1[2:], x0[2:], atol=1e-12)
    assert max(abs(after[k] - before[k]) for k in before if k != "glossy") > 0.01
    assert seen["picture"] > 0.5
    np.testing.assert_allclose(seen["origin"][0], x0)
    assert seen["history"][-1].startswith("along the contour of glossy")
    for key, value in before.items():
        assert seen["reference"][key] == pytest.approx(value, abs=1e-9), key
    assert seen["ab_mode"] is ABMode.SPLIT


def _show(ctx: Any, title: str) -> None:
    """Bring a docked panel's tab to the front (and make it visible)."""
    from imgui_bundle import hello_imgui

    window = hello_imgui.get_runner_params().docking_params.dockable_window_of_name(title)
    assert window is not None, title
    window.is_visible = True
    window.focus_window_at_next_frame = True
    ctx.yield_(3)


def _window_rect(title: str) -> tuple[float, float, float, float]:
    from imgui_bundle import imgui

    window = imgui.internal.find_window_by_name(title)
    assert window is not None, title
    return window.pos.x, window.pos.y, window.size.x, window.size.y


@gui
def test_compare_against_a_preset(x_display: str, user_dirs: Path) -> None:
    from brdfedit.compare import compare
    from brdfedit.functionals import ATTRIBUTES
    from brdfedit.material import Material

    shot = user_dirs / "compare.png"
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        _show(ctx, "Compare")
        ctx.set_ref("//Compare")
        ctx.item_input_value("##reference-path", str(user_dirs / "missing.binary"))  # + Enter
        _wait(ctx, lambda: "compare" in state.apps.errors, 10.0, "the error")
        seen["error"] = state.apps.errors["compare"]
        seen["after_error"] = state.apps.reference
        ctx.combo_click("##reference-preset/gold-metallic-paint##reference-gold-metallic-paint")
        _wait(ctx, lambda: state.apps.reference is not None, 120.0, "the second material")
        _wait(
            ctx,
            lambda: state.apps.comparison is not None and state.apps.comparison_pending is None,
            120.0,
            "the comparison",
        )
        seen["bars"] = {k: v.copy() for k, v in state.apps.compare_bars.items()}
        seen["comparison"] = state.apps.comparison.to_dict()
        seen["ab_mode"] = state.view.ab_mode
        seen["b_table_is_reference"] = state.viewport._original_rgb is state.apps.reference.rgb
        # Let the split view refine, then photograph the window.
        ctx.yield_(40)
        seen["viewport"] = _window_rect("Viewport")
        state.auto.screenshot_requests.append((str(shot), "window"))
        _wait(ctx, lambda: not state.auto.screenshot_requests and shot.is_file(), 30.0, "the shot")

    run_gui(body)
    assert "missing.binary" in seen["error"] and "no such file" in seen["error"]
    assert seen["after_error"] is None
    expected = compare(Material.open("blue-fabric"), Material.open("gold-metallic-paint"))
    bars = seen["bars"]
    np.testing.assert_allclose(bars["a"], [expected.attributes_a[k] for k in ATTRIBUTES], atol=1e-9)
    np.testing.assert_allclose(bars["b"], [expected.attributes_b[k] for k in ATTRIBUTES], atol=1e-9)
    np.testing.assert_allclose(
        bars["distance"], [expected.attribute_distance[k] for k in ATTRIBUTES], atol=1e-9
    )
    got = seen["comparison"]
    for key in ("rmse", "cosine_weighted_rmse", "cube_root", "delta_e2000"):
        assert got[key] == pytest.approx(getattr(expected, key), rel=1e-6), key
    assert got["a"] == "blue-fabric" and got["b"] == "gold-metallic-paint"
    # The split view shows the chosen material on the left, the edited one on the right.
    assert seen["ab_mode"] is ABMode.SPLIT and seen["b_table_is_reference"]
    from PIL import Image

    with Image.open(shot) as image:
        pixels = np.asarray(image.convert("RGB"), dtype=np.float64)
    x, y, w, h = (round(v) for v in seen["viewport"])
    middle = x + w // 2
    band = pixels[y + h // 3 : y + 2 * h // 3]
    left = band[:, middle - w // 6 : middle - 4].reshape(-1, 3).mean(axis=0)
    right = band[:, middle + 4 : middle + w // 6].reshape(-1, 3).mean(axis=0)
    # Gold is redder than blue, the blue fabric bluer than red.
    assert left[0] - left[2] > right[0] - right[2] + 10.0, (left, right)


@gui
def test_clicking_a_sweep_thumbnail_applies_its_step(x_display: str, user_dirs: Path) -> None:
    seen: dict[str, Any] = {}
    k = 3

    def body(ctx: Any, state: Any) -> None:
        _show(ctx, "Sweep")
        ctx.set_ref("//Sweep")
        ctx.item_click("Make strip")
        _wait(
            ctx,
            lambda: state.apps.sweep is not None and state.apps.thumbs.pending == 0,
            300.0,
            "the strip",
        )
        strip = state.apps.sweep
        seen["textures"] = [state.apps.thumbs.texture_id((strip.key, n)) for n in range(7)]
        seen["steps"] = strip.steps
        seen["before"] = dict(state.snap.attributes)
        ctx.item_click(f"##sweep-{k}")
        _wait(ctx, lambda: _settled(state) and state.snap.can_undo, 60.0, "the step")
        seen["after"] = dict(state.snap.attributes)
        seen["x"] = state.snap.x.copy()
        seen["history"] = state.snap.history

    run_gui(body, settings=Settings(attribute="glossy"))
    steps = seen["steps"]
    assert len(steps) == 7  # the start and 6 steps
    assert all(t is not None and t > 0 for t in seen["textures"])
    start = seen["before"]["glossy"]
    # Equal steps from the current value towards 1 (the default for a low value).
    targets = np.array([s.target for s in steps])
    np.testing.assert_allclose(targets, start + (1.0 - start) * np.arange(7) / 6, atol=1e-9)
    step = steps[k]
    assert step.reached
    assert seen["after"]["glossy"] == pytest.approx(step.target, abs=0.01)
    np.testing.assert_allclose(seen["x"], step.x, atol=1e-12)
    assert seen["history"][-1].startswith(f"sweep step {k}: glossy=")


@gui
def test_the_analysis_window_shows_the_correlation_matrix(x_display: str, user_dirs: Path) -> None:
    from brdfedit import analysis

    shot = user_dirs / "analysis.png"
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        _show(ctx, "Analysis")
        _wait(ctx, lambda: "pearson" in state.apps.analysis_drawn, 120.0, "the analysis")
        ctx.yield_(2)
        drawn = state.apps.analysis_drawn
        seen["mos"] = (drawn["population"], drawn["pearson"].copy(), drawn["codes"].copy())
        state.auto.screenshot_requests.append((str(shot), "window"))
        _wait(ctx, lambda: not state.auto.screenshot_requests and shot.is_file(), 30.0, "the shot")
        ctx.item_click("//Analysis/**/400 materials##population-functionals")
        ctx.yield_(3)
        drawn = state.apps.analysis_drawn
        seen["functionals"] = (drawn["population"], drawn["pearson"].copy())

    run_gui(body)
    population, matrix, codes = seen["mos"]
    assert population == "mos"
    # Pearson's r of the 346 stimuli's mean opinion scores, straight from numpy.
    _, scores = analysis.mos_population()
    np.testing.assert_allclose(matrix, np.corrcoef(scores, rowvar=False), atol=1e-9)
    np.testing.assert_allclose(matrix, matrix.T)
    np.testing.assert_allclose(np.diag(matrix), 1.0)
    # The shading classes follow the paper's rule from r and p.
    from scipy import stats

    for i, j in [(0, 1), (2, 3), (6, 7), (8, 9), (4, 12)]:
        r, p = stats.pearsonr(scores[:, i], scores[:, j])
        expected = 0 if p > 0.05 else int(np.sign(r)) * (1 + (abs(r) > 0.7) + (abs(r) > 0.8))
        assert codes[i, j] == expected, (i, j, r, p)
    population, matrix = seen["functionals"]
    assert population == "functionals"
    np.testing.assert_allclose(matrix, analysis.correlation("functionals").pearson, atol=1e-12)
    assert shot.is_file()


@gui
def test_similar_presets_rank_the_material_first_and_open_on_click(
    x_display: str, user_dirs: Path
) -> None:
    from brdfedit.compare import similar
    from brdfedit.gui.apps_panels import SIMILAR_TOP
    from brdfedit.material import Material

    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        _show(ctx, "Similar")
        # The first ranking ever tabulates the 100 presets (cached afterwards).
        _wait(ctx, lambda: bool(state.apps.similar), 900.0, "the ranking")
        seen["ranking"] = list(state.apps.similar)
        second = seen["ranking"][1][0]
        ctx.item_click(f"//Similar/###similar-{second}")
        _wait(ctx, lambda: _settled(state) and state.snap.source == second, 120.0, "the preset")
        seen["opened"] = state.snap.source

    run_gui(body)
    ranking = seen["ranking"]
    # The panel lists the material itself first (include_self), as a reference row.
    expected = similar(Material.open("blue-fabric"), top=SIMILAR_TOP, include_self=True)
    assert [name for name, _ in ranking] == [name for name, _ in expected]
    np.testing.assert_allclose([d for _, d in ranking], [d for _, d in expected], atol=1e-9)
    assert ranking[0] == ("blue-fabric", pytest.approx(0.0, abs=1e-12))
    assert seen["opened"] == ranking[1][0]
