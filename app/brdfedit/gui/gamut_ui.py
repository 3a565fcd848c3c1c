"""The attribute panel's gamut parts: reachable bands and the gamut notice.

A material from outside the MERL gamut (DESIGN §5.1) keeps its true attribute values
on the MERL scale, so a slider may read 1.224: the slider then spans its reachable
range, the value shows in the warning colour, and a thin band under each slider shows
what is reachable from the material (ticks mark the MERL scale's 0 and 1). A notice says
how far the material lies outside, and offers "Bring into the MERL gamut, keeping …".
The sliders' spans follow :mod:`brdfedit.gui.reach`.

Only the UI thread calls these; the mapping itself runs as a worker job
(:func:`brdfedit.gui.actions.bring_into_gamut`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from imgui_bundle import imgui

from ..gamut import OUTSIDE_TOL
from . import actions, backend
from .state import GamutKeep

if TYPE_CHECKING:
    from .state import AppState

__all__ = [
    "BAND",
    "BRING_BUTTON",
    "BRING_POPUP",
    "KEEP_ARGUMENT",
    "draw_reach_band",
    "gamut_notice",
    "slider_track",
]

WARN = imgui.ImVec4(1.0, 0.72, 0.3, 1.0)
DIM = imgui.ImVec4(0.62, 0.62, 0.66, 1.0)
#: Colour of the reachable band under a slider (RGBA bytes as ImGui packs them).
BAND = (90, 170, 255, 150)
TICK = (255, 255, 255, 170)
#: Height of the band in pixels.
BAND_HEIGHT = 3.0
#: Distances (x = L/100) up to this count as inside: the re-projection noise of a saved
#: file, as for ``Material.outside_merl_gamut``.
SHOW_DISTANCE = OUTSIDE_TOL
BRING_BUTTON = "Bring into the MERL gamut…"
BRING_POPUP = "Bring into the MERL gamut"
#: What :meth:`Material.bring_into_gamut` gets for each choice of the popup ("chosen":
#: the ticked attributes).
KEEP_ARGUMENT: dict[GamutKeep, str | None] = {GamutKeep.NEAREST: None, GamutKeep.ALL: "all"}


def _pack(rgba: tuple[int, int, int, int]) -> int:
    r, g, b, a = rgba
    return (a << 24) | (b << 16) | (g << 8) | r


def slider_track(span: tuple[float, float], label: str) -> Callable[[float], float]:
    """For the last item (a slider over ``span`` labelled ``label``): the screen x of
    a value on its track, where the grab's centre would be (clamped to the span)."""
    rect_min, rect_max = imgui.get_item_rect_min(), imgui.get_item_rect_max()
    style = imgui.get_style()
    # The item rectangle includes the label on the right of the frame.
    frame_right = rect_max.x - imgui.calc_text_size(label).x - style.item_inner_spacing.x
    # The grab's centre travels between these x (ImGui insets it by half its size).
    inset = style.frame_padding.x * 0.5 + style.grab_min_size * 0.5
    x0, x1 = rect_min.x + inset, frame_right - inset
    low, high = span
    width = max(high - low, 1e-9)

    def to_x(v: float) -> float:
        return x0 + (min(max(v, low), high) - low) / width * (x1 - x0)

    return to_x


def draw_reach_band(state: AppState, key: str, span: tuple[float, float], label: str) -> None:
    """Under the last item (a slider over ``span`` labelled ``label``): the reachable
    band, and ticks at the MERL scale's 0 and 1 when the slider spans more."""
    snap = state.snap
    if snap is None or key not in snap.reachable:
        return
    rect_min, rect_max = imgui.get_item_rect_min(), imgui.get_item_rect_max()
    low, high = span
    to_x = slider_track(span, label)
    draw = imgui.get_window_draw_list()
    reach_low, reach_high = snap.reachable[key]
    y1 = rect_max.y
    y0 = y1 - BAND_HEIGHT
    draw.add_rect_filled(
        imgui.ImVec2(to_x(reach_low), y0), imgui.ImVec2(to_x(reach_high), y1), _pack(BAND)
    )
    if low < 0.0 or high > 1.0:
        for v in (0.0, 1.0):
            x = to_x(v)
            draw.add_line(imgui.ImVec2(x, rect_min.y), imgui.ImVec2(x, y1), _pack(TICK), 1.0)


def gamut_notice(state: AppState) -> None:
    """Say whether the material lies outside the MERL gamut; offer to bring it in."""
    snap = state.snap
    if snap is None:
        return
    report = state.doc.gamut_report
    here = snap.history[snap.history_index] if snap.history else ""
    if report is not None and report[0] == snap.history_index and here.startswith("into the"):
        # The whole report of the mapping that made this state, wrapped (not cut).
        imgui.push_text_wrap_pos(0.0)
        imgui.text(report[1])
        imgui.pop_text_wrap_pos()
    if snap.merl_distance > SHOW_DISTANCE:
        imgui.push_text_wrap_pos(0.0)
        imgui.text_colored(
            WARN,
            f"Outside the MERL gamut by {snap.merl_distance:.3f} (in x = L/100). "
            "Edits move locally from here; values beyond 0..1 lie beyond every "
            "MERL material.",
        )
        imgui.pop_text_wrap_pos()
        if imgui.button(BRING_BUTTON):
            state.doc.gamut_keep_mode = state.doc.gamut_keep_mode or GamutKeep.NEAREST
            imgui.open_popup(BRING_POPUP)
        imgui.set_item_tooltip(
            "Move the material into the hull of the MERL materials, keeping the attributes "
            "you choose as close as possible"
        )
        _bring_popup(state)
    elif snap.gamut_distance > SHOW_DISTANCE:
        imgui.text_colored(
            DIM, f"Opened {snap.gamut_distance:.3f} outside the MERL gamut; now inside it."
        )


def _bring_popup(state: AppState) -> None:
    if not imgui.begin_popup(BRING_POPUP):
        return
    imgui.text("Keep:")
    for mode in GamutKeep:
        if imgui.radio_button(mode.value, state.doc.gamut_keep_mode is mode):
            state.doc.gamut_keep_mode = mode
    if state.doc.gamut_keep_mode is GamutKeep.CHOSEN:
        for key in backend.ATTRIBUTES:
            ticked = key in state.doc.gamut_keep
            changed, ticked = imgui.checkbox(f"{backend.DISPLAY_NAMES[key]}##keep-{key}", ticked)
            if changed:
                if ticked:
                    state.doc.gamut_keep.add(key)
                else:
                    state.doc.gamut_keep.discard(key)
    chosen = state.doc.gamut_keep_mode is not GamutKeep.CHOSEN or bool(state.doc.gamut_keep)
    if not chosen:
        imgui.begin_disabled()
    if imgui.button("Bring in"):
        mode = state.doc.gamut_keep_mode or GamutKeep.NEAREST
        keep: list[str] | str | None = (
            sorted(state.doc.gamut_keep) if mode is GamutKeep.CHOSEN else KEEP_ARGUMENT[mode]
        )
        actions.bring_into_gamut(state, keep)
        imgui.close_current_popup()
    if not chosen:
        imgui.end_disabled()
    imgui.same_line()
    if imgui.button("Cancel"):
        imgui.close_current_popup()
    imgui.end_popup()
