"""The editor on a material from outside the MERL gamut (issue 8), in the real window.

Uses the window helpers and the X display of ``test_gui`` (ImGui Test Engine). The
sliders' display is read from the window's own pixels (issue 17): an off-scale value in
the warning colour, ticks at the MERL scale's 0 and 1 on a slider that spans more, the
grab at the value on that scale, and the reachable band under it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from brdfedit import merl, synthetic
from brdfedit.gui import gamut_ui, slicing
from brdfedit.gui.state import GamutKeep
from test_gui import _settled, _slider, _wait, gui, run_gui, user_dirs

__all__ = ["user_dirs"]  # a fixture used from test_gui

#: The test material: a preset pushed 0.03 past a facet of the hull.
MATERIAL = "pushed-gold-metallic-paint"
#: A "small" drag, and the most any other attribute may move for it.
STEP = 0.05
LOCAL = 0.1


@pytest.fixture(scope="module")
def outside_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("gamut") / f"{MATERIAL}.binary"
    merl.write(path, synthetic.outside_material(MATERIAL))
    return path


def test_shadow_polygon_is_the_projection_of_the_hull() -> None:
    rng = np.random.default_rng(7)
    points = rng.normal(size=(60, 5))
    polygon = slicing.shadow_polygon(points, 1, 3)
    projected = points[:, [1, 3]]
    # Its corners are projected points, every projected point lies in it, and it is
    # counter-clockwise (what point_in_polygon expects).
    assert all(any(np.allclose(c, p) for p in projected) for c in polygon)
    assert all(slicing.point_in_polygon(p, polygon) for p in projected)
    u, v = polygon[:, 0], polygon[:, 1]
    assert 0.5 * np.sum(u * np.roll(v, -1) - np.roll(u, -1) * v) > 0
    # A slice through a far vertex can be a point; the projection still has area.
    tip = np.vstack([points, [[0.0, 0.0, 9.0, 0.0, 9.0]]])
    assert slicing.shadow_polygon(tip, 0, 1).shape[0] >= 3
    assert slicing.shadow_polygon(points[:2], 0, 1).shape == (0, 2)


@gui
def test_outside_material_is_flagged_edits_locally_and_can_be_brought_in(
    x_display: str, user_dirs: Path, outside_file: Path
) -> None:
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        from imgui_bundle import imgui

        snap = state.snap
        seen["distance"] = snap.merl_distance
        seen["notice"] = bool(ctx.item_exists(f"//Attributes/{gamut_ui.BRING_BUTTON}"))
        before = dict(snap.attributes)
        x0 = snap.x.copy()
        ctx.item_input_value(_slider("glossy"), before["glossy"] + STEP)
        _wait(ctx, lambda: _settled(state) and state.snap.can_undo, 60.0, "the edit")
        after = dict(state.snap.attributes)
        seen.update(
            before=before,
            after=after,
            moved=float(np.linalg.norm(state.snap.x - x0)),
            residual=float(state.worker.material.residual_weight),
            unreachable=state.snap.unreachable,
            message=state.snap.message,
        )
        # Back to the material as opened (outside), then bring it in, keeping the
        # nearest point (the popup's default choice).
        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.z)
        _wait(ctx, lambda: _settled(state) and not state.snap.can_undo, 60.0, "the undo")
        seen["distance_undone"] = state.snap.merl_distance
        ctx.yield_(3)
        ctx.item_click(f"//Attributes/{gamut_ui.BRING_BUTTON}")
        ctx.yield_(2)
        ctx.item_click("//$FOCUSED/Bring in")
        _wait(ctx, lambda: _settled(state) and state.snap.merl_distance == 0.0, 60.0, "bring in")
        seen["after_bring"] = state.snap.merl_distance
        ctx.yield_(3)  # let the panel redraw without the notice
        seen["notice_after"] = bool(ctx.item_exists(f"//Attributes/{gamut_ui.BRING_BUTTON}"))
        seen["history"] = state.snap.history

    run_gui(body, source=str(outside_file))
    assert seen["distance"] >= 0.01  # the window knows it lies outside…
    assert seen["notice"]  # …and says so (the notice carries the button)
    before, after = seen["before"], seen["after"]
    assert not seen["unreachable"], seen["message"]
    assert after["glossy"] == pytest.approx(before["glossy"] + STEP, abs=0.01)
    others = {k: abs(after[k] - before[k]) for k in before if k != "glossy"}
    assert max(others.values()) <= LOCAL, others
    assert "outside the hull" not in seen["message"]  # no clamp to the boundary first
    assert seen["moved"] < 0.2
    assert seen["residual"] >= 0.5  # the source's detail is largely kept
    assert seen["distance_undone"] == pytest.approx(seen["distance"])
    assert seen["after_bring"] == 0.0 and not seen["notice_after"]
    assert "into the MERL gamut" in seen["history"][-1]


@gui
def test_bring_into_gamut_keeping_a_chosen_attribute(
    x_display: str, user_dirs: Path, outside_file: Path
) -> None:
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        seen["before"] = dict(state.snap.attributes)
        ctx.item_click(f"//Attributes/{gamut_ui.BRING_BUTTON}")
        ctx.yield_(2)
        ctx.item_click(f"//$FOCUSED/{GamutKeep.CHOSEN.value}")
        ctx.yield_(2)
        ctx.item_check("//$FOCUSED/Glossy##keep-glossy")
        ctx.item_click("//$FOCUSED/Bring in")
        _wait(ctx, lambda: _settled(state) and state.snap.merl_distance == 0.0, 60.0, "bring in")
        seen["after"] = dict(state.snap.attributes)
        seen["message"] = state.snap.message
        seen["label"] = state.snap.history[-1]
        seen["report"] = state.doc.gamut_report
        seen["index"] = state.snap.history_index

    run_gui(body, source=str(outside_file))
    before, after = seen["before"], seen["after"]
    # Keeping glossy is possible inside the MERL hull for this material (it lies 0.03
    # outside, with glossy well inside 0..1): it is kept within the gamut tolerance.
    assert abs(after["glossy"] - before["glossy"]) <= 0.01, seen["message"]
    assert "glossy" in seen["label"]
    # Issue 19: the History says what the saved file keeps, and the whole report (not
    # cut at 120 characters) is kept for the panel to show, wrapped, for this state.
    index, report = seen["report"]
    assert index == seen["index"] and "glossy" in report and "moved" in report
    kept = "cannot be kept" not in report
    assert ("not kept" in seen["label"]) != kept


# ---------------------------------------------------------------- the sliders' display

#: A material whose "plastic" lies beyond the MERL scale (about 1.04) but short of what
#: it can reach (about 1.06); "fabric" is on the scale (about 0.28) with a reach below 0
#: (about -0.04); "rubber" is on the scale with a reach of exactly 0..1.
OFF_SCALE_MATERIAL = "ggx-saturated-red-plastic"
#: The warning colour of an off-scale value (gui.panels.WARN), as bytes.
WARN_RGB = np.array([255.0, 184.0, 77.0])
#: Columns at each end of a slider's frame that its rounded border takes (the scale
#: itself starts 8 pixels in: half the grab and half the frame padding).
EDGE = 4


@pytest.fixture(scope="module")
def off_scale_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("gamut") / f"{OFF_SCALE_MATERIAL}.binary"
    merl.write(path, synthetic.outside_material(OFF_SCALE_MATERIAL))
    return path


def _groups(columns: np.ndarray, weight: np.ndarray) -> list[float]:
    """Weighted centres of the runs of adjacent columns."""
    centres: list[float] = []
    run: list[int] = []
    for c in [*columns.tolist(), None]:
        if c is not None and (not run or c == run[-1] + 1):
            run.append(c)
            continue
        if run:
            w = weight[run]
            centres.append(float(np.sum(np.array(run) * w) / np.sum(w)))
        run = [c] if c is not None else []
    return centres


def _read_slider(pixels: np.ndarray, frame: tuple[int, int, int, int]) -> dict[str, Any]:
    """What a slider's frame shows, from the window's pixels: the x of the MERL scale's
    ticks and of the grab's centre, the reachable band's extent (first and last column)
    and how many pixels have the warning colour.

    ``frame`` is (x0, y0, x1, y1) in pixels, x1 and y1 excluded. Its rows, top down: a
    border, one row of frame only, then the grab (2 rows in) and the text (3 rows in);
    the band fills the last three rows, the border included. The ticks run the full
    height, drawn over everything.
    """
    x0, y0, x1, y1 = frame
    # The item's rectangle holds the label too: the frame ends where the window's
    # background shows between it and the label, in the frame's middle row (its top
    # rows carry the prediction-interval band, its bottom ones the reach band).
    middle = pixels[(y0 + y1) // 2, x0:x1].astype(np.float64)
    background = pixels[(y0 + y1) // 2, min(x1 + 2, pixels.shape[1] - 1)].astype(np.float64)
    # (The frame's fill differs from the background by a few levels only.)
    plain = np.abs(middle - background).max(axis=1) <= 1.0
    end = next((c for c in range(4 * EDGE, len(plain) - 2) if plain[c : c + 3].all()), len(plain))
    x1 = x0 + end
    rgb = pixels[y0:y1, x0:x1].astype(np.float64)

    def lifted(row: np.ndarray) -> np.ndarray:
        """How far each pixel's darkest channel lies above the row's usual one."""
        low = row.min(axis=1)
        return low - np.median(low)

    def neutral(row: np.ndarray) -> np.ndarray:
        return np.asarray(row.max(axis=1) - row.min(axis=1) < 40.0)

    above = rgb[1]  # the frame alone: only the ticks stand out
    tick_lift = lifted(above)
    inner = np.zeros(x1 - x0, dtype=bool)
    inner[EDGE:-EDGE] = True  # not the frame's rounded corners
    tick_cols = np.flatnonzero((tick_lift > 30.0) & neutral(above) & inner)
    ticks = [x0 + c for c in _groups(tick_cols, tick_lift)]
    # The grab: the widest run of grey in a row above the text (ticks taken out).
    grab_row = rgb[3]
    grey = (lifted(grab_row) > 30.0) & neutral(grab_row)
    grey[tick_cols] = False
    runs: list[list[int]] = []
    for c in np.flatnonzero(grey).tolist():
        if runs and c <= runs[-1][-1] + 2:  # (a tick's column may cut it)
            runs[-1].append(c)
        else:
            runs.append([c])
    widest = max(runs, key=lambda r: r[-1] - r[0]) if runs else []
    grab_x = x0 + 0.5 * (widest[0] + widest[-1]) if widest else float("nan")
    # The band: blue in the row above the bottom border.
    band_row = rgb[-2]
    band_cols = np.flatnonzero(band_row[:, 2] - band_row[:, 0] > 60.0)
    band = (x0 + int(band_cols.min()), x0 + int(band_cols.max())) if band_cols.size else None
    warn = int(np.count_nonzero(np.abs(rgb - WARN_RGB).max(axis=2) < 45.0))
    return {"ticks": ticks, "grab": grab_x, "band": band, "warn": warn, "right": x1}


@gui
def test_off_scale_values_show_in_the_warning_colour_on_a_widened_slider(
    x_display: str, user_dirs: Path, off_scale_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from PIL import Image

    from brdfedit.gui import actions

    folder = user_dirs / "pictures"
    monkeypatch.setenv("BRDFEDIT_PICTURES", str(folder))
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        seen["frames"] = {}
        ctx.yield_(3)
        for key in ("plastic", "fabric", "rubber"):
            info = ctx.item_info(_slider(key))
            rect = info.rect_full
            seen["frames"][key] = tuple(
                round(v) for v in (rect.min.x, rect.min.y, rect.max.x, rect.max.y)
            )
        seen["attributes"] = dict(state.snap.attributes)
        seen["reachable"] = dict(state.snap.reachable)
        seen["plot"] = state.view.space_cache.get("plot_rect")
        path = actions.take_screenshot(state, "window")
        _wait(ctx, lambda: Path(path).is_file(), 30.0, "the window's picture")
        seen["picture"] = path

    run_gui(body, source=str(off_scale_file))
    with Image.open(seen["picture"]) as image:
        pixels = np.asarray(image.convert("RGB"))
    values, reach = seen["attributes"], seen["reachable"]
    # The material is as described (else the test would prove nothing).
    assert values["plastic"] > 1.01 and reach["plastic"][1] > values["plastic"] + 0.01
    assert reach["fabric"][0] < -0.01 and 0.0 < values["fabric"] < 1.0
    assert reach["rubber"] == pytest.approx((0.0, 1.0), abs=1e-3)
    shown = {k: _read_slider(pixels, f) for k, f in seen["frames"].items()}
    debug = {k: {**v, "frame": seen["frames"][k]} for k, v in shown.items()}
    # Off the scale: the value in the warning colour; on it, never.
    assert shown["plastic"]["warn"] >= 8, debug
    assert shown["fabric"]["warn"] == 0 and shown["rubber"]["warn"] == 0, debug
    # A slider spanning more than 0..1 marks the scale's 0 and 1; one spanning 0..1 not.
    assert len(shown["rubber"]["ticks"]) == 0, debug
    for key in ("plastic", "fabric"):
        s = shown[key]
        assert len(s["ticks"]) == 2, (key, debug)
        zero, one = s["ticks"]
        unit = one - zero  # pixels per unit of the MERL scale
        frame = seen["frames"][key]
        assert unit > 50.0 and unit < s["right"] - frame[0], (key, debug)

        def scale(x: float, zero: float = zero, unit: float = unit) -> float:
            return (x - zero) / unit

        tolerance = 3.0 / unit  # three pixels
        # The grab sits at the value, read on the scale the ticks give.
        assert scale(s["grab"]) == pytest.approx(values[key], abs=tolerance), (key, debug)
        # The band spans what the material can reach.
        assert s["band"] is not None, (key, debug)
        low, high = reach[key]
        assert scale(s["band"][0]) == pytest.approx(low, abs=tolerance), (key, debug)
        assert scale(s["band"][1] + 1) == pytest.approx(high, abs=tolerance), (key, debug)
    # The space view outlines the edit hull (MERL + this material) in light blue
    # (0.55, 0.75, 1.0) at 0.7 over the heat map: bluer than any viridis colour, and
    # than the cyan iso-contour and the white and grey hull outlines.
    assert seen["plot"] is not None
    (px0, py0), (px1, py1) = seen["plot"]
    plot = pixels[round(py0) : round(py1), round(px0) : round(px1)].astype(int)
    r, g, b = plot[..., 0], plot[..., 1], plot[..., 2]
    outline = int(np.count_nonzero((b >= 190) & (b - g >= 25) & (b - r >= 40)))
    assert outline >= 100, outline
