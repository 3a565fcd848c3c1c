"""The editor on a material from outside the MERL gamut (issue 8), in the real window.

Uses the window helpers and the X display of ``test_gui`` (ImGui Test Engine).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from brdfedit import merl, synthetic
from brdfedit.gui import gamut_ui, slicing
from brdfedit.gui.state import GamutKeep
from test_gui import _settled, _slider, _wait, gui, run_gui, user_dirs, x_display

__all__ = ["user_dirs", "x_display"]  # fixtures used from test_gui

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
