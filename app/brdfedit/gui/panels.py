"""One function per panel of the editor window, plus menus, status bar and modals.

Each panel function draws from :class:`~brdfedit.gui.app.AppState` and calls
:mod:`brdfedit.gui.actions` for anything that changes the material or files.
"""

from __future__ import annotations

import hashlib
import math
import os
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from imgui_bundle import hello_imgui, imgui, implot
from numpy.typing import NDArray

from ..constants import N_COMPONENTS
from . import actions, apps_panels, backend, fitted, gamut_ui, reach, slicing
from .library import COLLECTION_KEY, THUMBNAIL_SIZE, CollectionView, filter_names
from .state import ABMode, DialogKind, FileDialog, Prompt
from .widgets import attribute_combo, material_or_notice

if TYPE_CHECKING:
    from .state import AppState

__all__ = [
    "attributes_panel",
    "colour_panel",
    "history_panel",
    "library_panel",
    "menus",
    "modals",
    "setup_style",
    "space_panel",
    "status_bar",
    "viewport_panel",
]

COMPONENT_NAMES = ("PC1", "PC2", "PC3", "PC4", "PC5")
MESHES = ("sphere", "teapot")
ENVIRONMENTS = ("studio", "sky", "furnace", "none")
TONEMAPS = ("filmic", "linear")
#: The viewport's A/B combo, in the order of its entries.
AB_MODES = {ABMode.OFF: "A/B off", ABMode.TOGGLE: "A/B toggle", ABMode.SPLIT: "A/B split"}
WARN = imgui.ImVec4(1.0, 0.72, 0.3, 1.0)
DIM = imgui.ImVec4(0.62, 0.62, 0.66, 1.0)
SHIFT_RANGE = 40.0
HEAT_CELLS = 48


def setup_style() -> None:
    """Dark theme, slightly rounder widgets."""
    hello_imgui.imgui_default_settings.setup_default_imgui_style()
    style = imgui.get_style()
    style.frame_rounding = 3.0
    style.grab_rounding = 3.0
    style.window_padding = imgui.ImVec2(8.0, 8.0)


# ------------------------------------------------------------------- attributes


def attributes_panel(state: AppState) -> None:
    """The 14 attribute sliders with a lock each, and the unreachable-target note."""
    snap = material_or_notice(state.snap)
    if snap is None:
        return
    imgui.text(snap.name + ("  (edited)" if snap.dirty else ""))
    imgui.same_line()
    imgui.text_disabled("(?)")
    imgui.set_item_tooltip(
        "Drag a slider to change the material. 0..1 spans what is reachable inside the "
        "space of measured materials. Tick the box on the left to hold an attribute."
    )
    gamut_ui.gamut_notice(state)
    _edit_modes(state)
    imgui.separator()
    for key in backend.ATTRIBUTES:
        _attribute_row(state, key)
    _unreachable_note(state)
    _uncertainty_note(state)


#: The uncertainty band on each slider (distinct from the blue reach band): orange.
INTERVAL_BAND = (255, 170, 60, 150)
INTERVAL_BAND_HEIGHT = 3.0


def _edit_modes(state: AppState) -> None:
    """The toggles of how a slider edit moves the rest: keep the others, keep the colour."""
    still = state.doc.others == "still"
    changed, still = imgui.checkbox("Keep the others", still)
    if changed:
        state.doc.others = "still" if still else "free"
    imgui.set_item_tooltip(
        "On: a slider moves its own attribute and the others as little as the space "
        "allows. Off (free): the others follow the correlations of the measured materials."
    )
    imgui.same_line()
    _, state.doc.keep_colour = imgui.checkbox("Keep colour", state.doc.keep_colour)
    imgui.set_item_tooltip(
        "On: an attribute edit keeps the albedo's a*, b* (the attributes depend on "
        "lightness only). Off: the colour follows the lightness change."
    )


def _draw_interval_band(state: AppState, key: str, span: tuple[float, float], label: str) -> None:
    """Just above the last item (a slider over ``span`` labelled ``label``): the
    value's 90 % prediction interval (``snap.intervals``, from
    :meth:`brdfedit.material.Material.attribute_intervals`), recorded in
    ``state.view.interval_bands``."""
    snap = state.snap
    if snap is None or key not in snap.intervals:
        state.view.interval_bands.pop(key, None)
        return
    rect_min = imgui.get_item_rect_min()
    to_x = gamut_ui.slider_track(span, label)
    lo, hi = snap.intervals[key]
    left, right = to_x(lo), to_x(hi)
    r, g, b, a = INTERVAL_BAND
    colour = imgui.get_color_u32(imgui.ImVec4(r / 255.0, g / 255.0, b / 255.0, a / 255.0))
    # In the gap just above the frame: over the frame it would hide its border, the
    # scale's ticks and the grab's top.
    imgui.get_window_draw_list().add_rect_filled(
        imgui.ImVec2(left, rect_min.y - INTERVAL_BAND_HEIGHT),
        imgui.ImVec2(right, rect_min.y),
        colour,
    )
    state.view.interval_bands[key] = (float(lo), float(hi), float(left), float(right))


def _uncertainty_note(state: AppState) -> None:
    """What the last edit cost the others, and a flag when its change lies inside the
    value's own uncertainty."""
    snap = state.snap
    if snap is None:
        return
    if snap.others_moved and state.doc.last_targets:
        worst = max(snap.others_moved, key=lambda k: abs(snap.others_moved[k]))
        mode = "kept still" if state.doc.others == "still" else "free"
        imgui.text_disabled(
            f"Others ({mode}): largest change {backend.DISPLAY_NAMES[worst]} "
            f"{snap.others_moved[worst]:+.3f}"
        )
    if not snap.intervals:
        return
    for key in state.doc.last_targets:
        start = state.doc.edit_start.get(key)
        if start is None or key not in snap.intervals or key not in snap.attributes:
            continue
        lo, hi = snap.intervals[key]
        change = snap.attributes[key] - start
        if abs(change) > 1e-6 and abs(change) <= 0.5 * (hi - lo):
            imgui.push_text_wrap_pos(0.0)
            imgui.text_disabled(
                f"{backend.DISPLAY_NAMES[key]} {change:+.3f}: within the model's uncertainty "
                f"(90 % interval ±{0.5 * (hi - lo):.2f}, orange band)"
            )
            imgui.pop_text_wrap_pos()


def _attribute_row(state: AppState, key: str) -> None:
    locked = key in state.doc.locks
    changed, locked = imgui.checkbox(f"##lock-{key}", locked)
    imgui.set_item_tooltip("Lock: hold this attribute while others change")
    if changed:
        if locked:
            state.doc.locks.add(key)
        else:
            state.doc.locks.discard(key)
    imgui.same_line()
    imgui.set_next_item_width(-imgui.calc_text_size("Sharpness of reflections").x - 8.0)
    if locked:
        imgui.begin_disabled()
    value = state.value(key)
    # Values outside the MERL scale are shown as they are, in the warning colour.
    span = reach.slider_range(state.snap, key, value)
    off_scale = reach.outside_scale(value)
    if off_scale:
        imgui.push_style_color(imgui.Col_.text.value, WARN)
    moved, new = imgui.slider_float(backend.DISPLAY_NAMES[key], value, span[0], span[1], "%.3f")
    if off_scale:
        imgui.pop_style_color()
    activated = imgui.is_item_activated()
    deactivated = imgui.is_item_deactivated()
    gamut_ui.draw_reach_band(state, key, span, backend.DISPLAY_NAMES[key])
    _draw_interval_band(state, key, span, backend.DISPLAY_NAMES[key])
    imgui.set_item_tooltip(
        backend.TOOLTIPS[key]
        + ("\nOutside the MERL scale 0..1." if off_scale else "")
        + _reach_tip(state, key)
        + _interval_tip(state, key)
    )
    if locked:
        imgui.end_disabled()
    if activated:
        state.view.active_attr = key
        state.view.slider_values[key] = value
        state.doc.new_gesture = True
        state.doc.edit_start = {key: value}
    if moved and not locked:
        state.view.active_attr = key
        state.view.slider_values[key] = float(new)
        actions.begin_edit(state, key, float(new), new_gesture=state.doc.new_gesture)
        state.doc.new_gesture = False
    if deactivated and state.view.active_attr == key:
        state.view.active_attr = None
        state.doc.new_gesture = True
        actions.after_snapshot(state)


def _interval_tip(state: AppState, key: str) -> str:
    snap = state.snap
    if snap is None or key not in snap.intervals:
        return ""
    low, high = snap.intervals[key]
    return f"\nHow sure: a new rating study would give {low:.2f} to {high:.2f} (90 %, orange band)"


def _reach_tip(state: AppState, key: str) -> str:
    snap = state.snap
    if snap is None or key not in snap.reachable:
        return ""
    low, high = snap.reachable[key]
    return f"\nReachable from this material: {low:.2f} to {high:.2f} (blue band)"


def _unreachable_note(state: AppState) -> None:
    snap = state.snap
    if snap is None:
        return
    missing = [k for k in snap.unreachable if k in state.doc.last_targets]
    drifted = [
        k for k in snap.unreachable if k not in state.doc.last_targets and k in state.doc.locks
    ]
    if not missing and not drifted and snap.inside_hull:
        return
    imgui.spacing()
    for key in missing:
        target = state.doc.last_targets[key]
        got = snap.attributes.get(key, float("nan"))
        imgui.push_text_wrap_pos(0.0)
        held = " with the locked attributes held" if state.doc.locks else ""
        if snap.stopped_local:
            # Reachable in the edit hull, but further than one edit moves this material.
            text = (
                f"{backend.DISPLAY_NAMES[key]}: {target:.2f} needs a larger move than one "
                f"edit makes from this material; stopped at {got:.2f}{held}. "
                "Edit again to go on."
            )
        else:
            text = (
                f"{backend.DISPLAY_NAMES[key]}: {target:.2f} is out of reach from here; "
                f"the nearest reachable value is {got:.2f}{held}."
            )
        imgui.text_colored(WARN, text)
        imgui.pop_text_wrap_pos()
    if drifted:
        names = ", ".join(backend.DISPLAY_NAMES[k] for k in drifted)
        imgui.text_colored(WARN, f"Could not hold {names} exactly.")
    if not snap.inside_hull:
        imgui.text_colored(WARN, "The edit stopped at the edge of the space.")


# ----------------------------------------------------------------------- colour


COLOUR_CONTROLS = (
    ("a", "a*", -60.0, 60.0, "Green (-) to red (+), CIELab a* of the albedo; lightness kept"),
    ("b", "b*", -60.0, 60.0, "Blue (-) to yellow (+), CIELab b* of the albedo; lightness kept"),
    ("chroma", "Chroma", 0.0, 90.0, "Colourfulness C*: 0 is grey; the hue is kept"),
)


def colour_panel(state: AppState) -> None:
    """CIELab a*/b* and chroma of the material's albedo, with a swatch of it."""
    snap = state.snap
    if snap is None or not np.all(np.isfinite(snap.colour)):
        return
    r, g, b = snap.swatch
    imgui.color_button(
        "Colour##swatch",
        imgui.ImVec4(r, g, b, 1.0),
        imgui.ColorEditFlags_.no_tooltip.value,
        imgui.ImVec2(64.0, 64.0),
    )
    imgui.same_line()
    imgui.begin_group()
    lightness, a_star, b_star = (float(v) for v in snap.colour)
    chroma = math.hypot(a_star, b_star)
    imgui.text("Albedo colour (CIELab)")
    imgui.text_disabled(f"L* {lightness:.1f}  a* {a_star:+.1f}  b* {b_star:+.1f}  C* {chroma:.1f}")
    if imgui.button("Reset colour"):
        actions.reset_colour(state)
    imgui.set_item_tooltip("Back to the colour the material was opened with")
    imgui.end_group()
    current = {"a": a_star, "b": b_star, "chroma": chroma}
    for channel, label, low, high, tip in COLOUR_CONTROLS:
        shown = state.view.colour_value if state.view.colour_active == channel else current[channel]
        imgui.set_next_item_width(-70.0)
        moved, value = imgui.slider_float(label, shown, low, high, "%.1f")
        activated, deactivated = imgui.is_item_activated(), imgui.is_item_deactivated()
        imgui.set_item_tooltip(tip)
        if activated:
            state.view.colour_active = channel
            state.view.colour_value = shown
            state.doc.new_gesture = True
        if moved:
            state.view.colour_active = channel
            state.view.colour_value = float(value)
            actions.set_colour(state, channel, float(value), new_gesture=state.doc.new_gesture)
            state.doc.new_gesture = False
        if deactivated and state.view.colour_active == channel:
            state.view.colour_active = None
            state.doc.new_gesture = True


# --------------------------------------------------------------------- viewport


def _combo(label: str, current: str, choices: tuple[str, ...], width: float) -> str | None:
    imgui.set_next_item_width(width)
    shown = current if current in choices else os.path.basename(current)
    picked: str | None = None
    if imgui.begin_combo(label, shown):
        for choice in choices:
            if imgui.selectable(choice, choice == current)[0]:
                picked = choice
        imgui.end_combo()
    return picked


def viewport_panel(state: AppState) -> None:
    """The rendered material with orbit/zoom and the view options."""
    viewport = state.viewport
    if viewport is None:
        imgui.text_disabled("no GL context")
        return
    s = state.settings
    picked = _combo("Mesh", s.mesh, MESHES, 90.0)
    if picked is not None:
        s.mesh = picked
        actions.apply_view_settings(state)
    imgui.same_line()
    picked = _combo("Light", s.environment, ENVIRONMENTS, 90.0)
    if picked is not None:
        s.environment = picked
        actions.apply_view_settings(state)
    imgui.same_line()
    imgui.set_next_item_width(90.0)
    moved, s.env_rotation = imgui.slider_float("Rotation", s.env_rotation, -180.0, 180.0, "%.0f°")
    imgui.same_line()
    imgui.set_next_item_width(90.0)
    moved2, s.exposure = imgui.slider_float("EV", s.exposure, -4.0, 4.0, "%+.1f")
    imgui.same_line()
    picked = _combo("Tone", s.tonemap, TONEMAPS, 70.0)
    if picked is not None:
        s.tonemap = picked
    if moved or moved2 or picked is not None:
        actions.apply_view_settings(state)
    imgui.same_line()
    changed_bg, s.show_background = imgui.checkbox("Background", s.show_background)
    if changed_bg:
        actions.apply_view_settings(state)

    imgui.set_next_item_width(110.0)
    modes = list(AB_MODES)
    _, chosen = imgui.combo("##abmode", modes.index(state.view.ab_mode), list(AB_MODES.values()))
    state.view.ab_mode = modes[chosen]
    if state.view.ab_mode is ABMode.TOGGLE:
        imgui.same_line()
        _, state.view.show_original = imgui.checkbox("Show original (B)", state.view.show_original)
        if imgui.is_window_focused() and imgui.is_key_pressed(imgui.Key.b, False):
            state.view.show_original = not state.view.show_original
    elif state.view.ab_mode is ABMode.SPLIT:
        imgui.same_line()
        imgui.set_next_item_width(90.0)
        _, state.view.split = imgui.slider_float("Split", state.view.split, 0.0, 1.0, "%.2f")
    fitted.draw_controls(state)
    imgui.same_line()
    if imgui.button("Mesh file…"):
        _ask_path(state, DialogKind.MESH)
    imgui.same_line()
    if imgui.button("Environment file…"):
        _ask_path(state, DialogKind.ENVIRONMENT)
    imgui.same_line()
    if imgui.button("Screenshot"):
        actions.take_screenshot(state, "viewport")
    imgui.set_item_tooltip("PNG of the render (F12: the whole window)")
    imgui.same_line()
    if imgui.button("EXR"):
        actions.take_screenshot(state, "exr")
    imgui.set_item_tooltip("The linear (HDR) render as OpenEXR")

    avail = imgui.get_content_region_avail()
    side = max(64.0, min(avail.x, avail.y - 4.0))
    viewport.resize(int(side))
    origin = imgui.get_cursor_screen_pos()
    offset_x = max(0.0, (avail.x - side) * 0.5)
    top_left = imgui.ImVec2(origin.x + offset_x, origin.y)
    _draw_render(state, top_left, side)
    imgui.set_cursor_screen_pos(top_left)
    imgui.invisible_button("viewport-canvas", imgui.ImVec2(side, side))
    io = imgui.get_io()
    if imgui.is_item_active() and imgui.is_mouse_dragging(0, 0.0):
        delta = io.mouse_delta
        if delta.x or delta.y:
            viewport.camera.orbit(delta.x, delta.y)
            viewport.touch()
    if imgui.is_item_hovered() and io.mouse_wheel:
        viewport.camera.zoom_by(io.mouse_wheel)
        viewport.touch()
    if viewport.error:
        imgui.text_colored(WARN, viewport.error)


def _draw_render(state: AppState, top_left: Any, side: float) -> None:
    viewport = state.viewport
    assert viewport is not None
    draw = imgui.get_window_draw_list()
    # GL textures hold the bottom row first; the CPU preview's is uploaded top first.
    v0, v1 = (0.0, 1.0) if viewport.is_preview else (1.0, 0.0)
    end = imgui.ImVec2(top_left.x + side, top_left.y + side)
    if state.view.ab_mode is ABMode.SPLIT:
        cut = top_left.x + side * state.view.split
        draw.add_image(
            imgui.ImTextureRef(viewport.texture_id(original=True)),
            top_left,
            imgui.ImVec2(cut, end.y),
            imgui.ImVec2(0.0, v0),
            imgui.ImVec2(state.view.split, v1),
        )
        draw.add_image(
            imgui.ImTextureRef(viewport.texture_id()),
            imgui.ImVec2(cut, top_left.y),
            end,
            imgui.ImVec2(state.view.split, v0),
            imgui.ImVec2(1.0, v1),
        )
        draw.add_line(
            imgui.ImVec2(cut, top_left.y),
            imgui.ImVec2(cut, end.y),
            imgui.get_color_u32(imgui.ImVec4(1, 1, 1, 0.8)),
            1.5,
        )
        left, right = fitted.labels(state)
        draw.add_text(imgui.ImVec2(top_left.x + 6, top_left.y + 4), 0xFFFFFFFF, left)
        right_x = end.x - imgui.calc_text_size(right).x - 6
        draw.add_text(imgui.ImVec2(right_x, top_left.y + 4), 0xFFFFFFFF, right)
    else:
        original = state.view.ab_mode is ABMode.TOGGLE and state.view.show_original
        draw.add_image(
            imgui.ImTextureRef(viewport.texture_id(original=original)),
            top_left,
            end,
            imgui.ImVec2(0.0, v0),
            imgui.ImVec2(1.0, v1),
        )
        if state.view.ab_mode is ABMode.TOGGLE:
            b_label, a_label = fitted.labels(state)
            label = b_label if original else a_label
            draw.add_text(imgui.ImVec2(top_left.x + 6, top_left.y + 4), 0xFFFFFFFF, label)
    w, h = viewport.size
    draw.add_text(
        imgui.ImVec2(top_left.x + 6, end.y - 18), 0xB0FFFFFF, f"{viewport.samples} spp · {w}×{h}"
    )
    hint = "drag: orbit · wheel: zoom"
    draw.add_text(
        imgui.ImVec2(end.x - imgui.calc_text_size(hint).x - 6, end.y - 18), 0x90FFFFFF, hint
    )


def _ask_path(state: AppState, kind: DialogKind) -> None:
    if state.prefs.native_dialogs:
        from imgui_bundle import portable_file_dialogs as pfd

        filters = (
            ["Meshes", "*.obj *.ply *.glb *.gltf *.stl", "All files", "*"]
            if kind is DialogKind.MESH
            else ["Environment images", "*.hdr *.exr", "All files", "*"]
        )
        native = pfd.open_file(f"Choose a {kind.value}", "", filters)
        state.dialogs.dialog = FileDialog(kind, native)
    else:
        state.dialogs.dialog = FileDialog(kind)


# ------------------------------------------------------------------- space view


def _space_data(state: AppState) -> dict[str, Any] | None:
    core, snap = state.core, state.snap
    if core is None or snap is None or not np.all(np.isfinite(snap.x)):
        return None
    s = state.settings
    i, j = s.pair
    key = (s.attribute, i, j, tuple(np.round(snap.x, 6)))
    cached = state.view.space_cache.get("space")
    if cached is not None and cached["key"] == key:
        return cached
    # While the user drags (or an edit is being worked on) the heat map and profiles
    # stay as they were; the marker and path move at once and the plots catch up when
    # the gesture settles, so the view costs nothing on the frames that show an edit.
    interacting = (
        state.view.active_attr is not None
        or state.view.colour_active is not None
        or (state.worker is not None and state.worker.busy)
    )
    if cached is not None and interacting and cached["key"][:3] == key[:3]:
        return cached
    ranges = state.view.space_cache.get("ranges")
    if ranges is None or state.view.space_cache.get("ranges_generation") != snap.generation:
        # Wide enough for the material's own point when it lies outside the MERL hull.
        vertices = core.vertices if snap.edit_hull is None else snap.edit_hull.vertices
        ranges = slicing.axis_ranges(vertices)
        state.view.space_cache["ranges"] = ranges
        state.view.space_cache["ranges_generation"] = snap.generation
    box = np.stack([ranges[i], ranges[j]])

    def attribute(points: NDArray[np.float64]) -> NDArray[np.float64]:
        return core.attribute(points, s.attribute)

    heat = slicing.heat_grid(attribute, snap.x, i, j, box, HEAT_CELLS)
    # The hull edits use: the MERL hull plus the material's own point when it lies
    # outside; the MERL hull alone is then drawn too, dimmer.
    edit_hull = snap.edit_hull
    A, b = state.edit_halfspaces()
    polygon = slicing.slice_polygon(A, b, snap.x, i, j, box)
    merl_polygon = (
        polygon if edit_hull is None else slicing.slice_polygon(core.A, core.b, snap.x, i, j, box)
    )
    # Outline of the edit hull along the other components (a slice through its tip,
    # where an outside material sits, may be a single point).
    shadow = (
        np.zeros((0, 2)) if edit_hull is None else slicing.shadow_polygon(edit_hull.vertices, i, j)
    )
    ts, values = slicing.profiles(attribute, snap.x, ranges, 64)
    intervals = [slicing.line_interval(A, b, snap.x, k) for k in range(N_COMPONENTS)]
    data = {
        "key": key,
        "heat": np.ascontiguousarray(heat),
        "polygon": polygon,
        "merl_polygon": merl_polygon,
        "shadow": shadow,
        "box": box,
        "ts": ts,
        "values": values,
        "intervals": intervals,
        "ranges": ranges,
    }
    state.view.space_cache["space"] = data
    return data


def _outline(label: str, polygon: NDArray[np.float64], colour: Any, weight: float) -> None:
    """Draw a polygon ``(n, 2)`` as a closed line (nothing when it has under 3 corners)."""
    if polygon.shape[0] < 3:
        return
    closed = np.vstack([polygon, polygon[:1]])
    spec = implot.Spec(line_color=colour, line_weight=weight)
    implot.plot_line(
        label, np.ascontiguousarray(closed[:, 0]), np.ascontiguousarray(closed[:, 1]), spec
    )


def space_panel(state: AppState) -> None:
    """Heat map of an attribute over two components, the hull slice, and 1-D profiles."""
    snap, s = state.snap, state.settings
    if snap is None or state.core is None:
        imgui.text_disabled("the space is loading")
        return
    attribute_combo(s, "Attribute")
    i, j = s.pair
    imgui.same_line()
    imgui.set_next_item_width(64.0)
    changed_i, i = imgui.combo("×", i, list(COMPONENT_NAMES))
    imgui.same_line()
    imgui.set_next_item_width(64.0)
    changed_j, j = imgui.combo("##vertical", j, list(COMPONENT_NAMES))
    if (changed_i or changed_j) and i != j:
        s.pair = (i, j)
    data = _space_data(state)
    if data is None:
        return
    i, j = s.pair
    avail = imgui.get_content_region_avail()
    height = max(120.0, min(avail.x * 0.9, avail.y - 120.0))
    implot.push_colormap(implot.Colormap_.viridis.value)
    box = data["box"]
    flags = implot.Flags_.no_legend.value | implot.Flags_.no_menus.value
    flags |= implot.Flags_.no_box_select.value | implot.Flags_.crosshairs.value
    if implot.begin_plot("##space", imgui.ImVec2(-70.0, height), flags):
        axis_flags = implot.AxisFlags_.lock.value | implot.AxisFlags_.no_menus.value
        implot.setup_axes(
            f"{COMPONENT_NAMES[i]} (L/100)", f"{COMPONENT_NAMES[j]} (L/100)", axis_flags, axis_flags
        )
        implot.setup_axes_limits(
            box[0, 0], box[0, 1], box[1, 0], box[1, 1], implot.Cond_.always.value
        )
        implot.plot_heatmap(
            "##heat",
            data["heat"],
            0.0,
            1.0,
            "",
            implot.Point(box[0, 0], box[1, 0]),
            implot.Point(box[0, 1], box[1, 1]),
        )
        polygon = data["polygon"]
        merl_polygon = data["merl_polygon"]
        shadow = data["shadow"]
        if snap.merl_distance > gamut_ui.SHOW_DISTANCE:
            _outline("edit hull outline", shadow, imgui.ImVec4(0.55, 0.75, 1.0, 0.7), 1.0)
        if merl_polygon is not polygon:
            _outline("MERL hull", merl_polygon, imgui.ImVec4(0.7, 0.7, 0.75, 0.6), 1.0)
        _outline("hull", polygon, imgui.ImVec4(1, 1, 1, 0.95), 2.0)
        path = snap.path
        if path.shape[0] >= 2:
            spec = implot.Spec(line_color=imgui.ImVec4(1.0, 0.45, 0.2, 1.0), line_weight=2.0)
            implot.plot_line(
                "path", np.ascontiguousarray(path[:, i]), np.ascontiguousarray(path[:, j]), spec
            )
        spec = implot.Spec(
            marker=implot.Marker_.circle.value,
            marker_size=6.0,
            marker_fill_color=imgui.ImVec4(1.0, 0.3, 0.3, 1.0),
            marker_line_color=imgui.ImVec4(1, 1, 1, 1),
        )
        apps_panels.space_overlay(state, data)
        implot.plot_scatter("current", np.array([snap.x[i]]), np.array([snap.x[j]]), spec)
        plot_pos, plot_size = implot.get_plot_pos(), implot.get_plot_size()
        state.view.space_cache["plot_rect"] = (
            (plot_pos.x, plot_pos.y),
            (plot_pos.x + plot_size.x, plot_pos.y + plot_size.y),
        )
        if implot.is_plot_hovered():
            mouse = implot.get_plot_mouse_pos()
            inside = slicing.point_in_polygon((mouse.x, mouse.y), polygon)
            point = snap.x.copy()
            point[i], point[j] = mouse.x, mouse.y
            value = float(state.core.attribute(point, s.attribute))
            imgui.set_tooltip(
                f"{backend.DISPLAY_NAMES[s.attribute]} {value:.2f}"
                + ("  (click to move here)" if inside else "  (outside the space)")
            )
            if imgui.is_mouse_clicked(0):
                if inside:
                    actions.jump_to(state, point)
                else:
                    state.say("that point is outside the space of measured materials")
        implot.end_plot()
    imgui.same_line()
    implot.colormap_scale("##scale", 0.0, 1.0, imgui.ImVec2(60.0, height))
    implot.pop_colormap()
    if snap.merl_distance > gamut_ui.SHOW_DISTANCE:
        imgui.push_text_wrap_pos(0.0)
        imgui.text_disabled(
            "White: the hull edits use (MERL + this material) through the material; "
            "grey: the MERL hull; blue: the edit hull's outline over all other components."
            + (
                " Here the slice is only the material's own point (a tip of the edit hull)."
                if data["polygon"].shape[0] < 3
                else ""
            )
        )
        imgui.pop_text_wrap_pos()
    apps_panels.contour_controls(state)
    _profiles(state, data)


def _profiles(state: AppState, data: dict[str, Any]) -> None:
    snap = state.snap
    assert snap is not None
    avail = imgui.get_content_region_avail()
    width = (avail.x - 4 * imgui.get_style().item_spacing.x) / 5.0
    height = max(70.0, min(110.0, avail.y - 4.0))
    flags = (
        implot.Flags_.no_legend.value
        | implot.Flags_.no_menus.value
        | implot.Flags_.no_box_select.value
        | implot.Flags_.no_inputs.value
    )
    for k in range(N_COMPONENTS):
        if k:
            imgui.same_line()
        if implot.begin_plot(
            f"{COMPONENT_NAMES[k]}##profile{k}", imgui.ImVec2(width, height), flags
        ):
            lock = implot.AxisFlags_.lock.value | implot.AxisFlags_.no_tick_labels.value
            implot.setup_axes("", "", lock, lock)
            low, high = data["ranges"][k]
            implot.setup_axes_limits(low, high, 0.0, 1.0, implot.Cond_.always.value)
            ts = np.ascontiguousarray(data["ts"][k])
            values = np.ascontiguousarray(data["values"][k])
            interval = data["intervals"][k]
            if interval is not None:
                inside = (ts >= interval[0]) & (ts <= interval[1])
                if np.any(inside):
                    spec = implot.Spec(fill_color=imgui.ImVec4(0.3, 0.6, 1.0, 0.25))
                    implot.plot_shaded(
                        "reachable",
                        np.ascontiguousarray(ts[inside]),
                        np.ascontiguousarray(values[inside]),
                        0.0,
                        spec,
                    )
            implot.plot_line("value", ts, values)
            spec = implot.Spec(marker=implot.Marker_.circle.value, marker_size=4.0)
            current = float(state.value(state.settings.attribute))
            implot.plot_scatter("current", np.array([snap.x[k]]), np.array([current]), spec)
            implot.end_plot()


# ---------------------------------------------------------------------- history


def history_panel(state: AppState) -> None:
    """Undo/redo and the list of edits."""
    snap = state.snap
    if snap is None:
        return
    buttons = (
        ("Undo", snap.can_undo, actions.undo, "Ctrl+Z"),
        ("Redo", snap.can_redo, actions.redo, "Ctrl+Y / Ctrl+Shift+Z"),
    )
    for n, (label, possible, step, shortcut) in enumerate(buttons):
        if n:
            imgui.same_line()
        imgui.begin_disabled(not possible)
        if imgui.button(label):
            step(state)
        imgui.end_disabled()
        imgui.set_item_tooltip(shortcut)
    imgui.separator()
    if not snap.history:
        imgui.text_disabled("no edits yet")
        return
    for k, label in enumerate(snap.history):
        current = k == snap.history_index
        colour = None if k <= snap.history_index else DIM
        if colour is not None:
            imgui.push_style_color(imgui.Col_.text, colour)
        clicked = imgui.selectable(f"{k:3d}  {label}##hist{k}", current)[0]
        if colour is not None:
            imgui.pop_style_color()
        imgui.set_item_tooltip("Click to go back (or forward) to this state")
        if clicked and not current:
            actions.goto(state, k)


# ---------------------------------------------------------------------- library


def library_panel(state: AppState) -> None:
    """Presets and the user's own materials as searchable grids of thumbnails; a click
    opens one, files dropped onto the panel join "My materials"."""
    pos, size = imgui.get_window_pos(), imgui.get_window_size()
    state.view.library_rect = (pos.x, pos.y, pos.x + size.x, pos.y + size.y)
    # Two radio buttons, not a tab bar: the cells keep their IDs under the window.
    if imgui.radio_button("Presets", state.view.library_tab == 0):
        state.view.library_tab = 0
    imgui.same_line()
    if imgui.radio_button("My materials", state.view.library_tab == 1):
        state.view.library_tab = 1
    imgui.same_line()
    if state.view.library_tab == 1:
        _collection_tab(state)
    else:
        _presets_tab(state)


def _step_thumbnails(state: AppState) -> None:
    thumbs = state.thumbnails
    if thumbs is not None:
        busy = state.view.active_attr is not None or (
            state.worker is not None and state.worker.busy
        )
        thumbs.pause(busy)
        if not busy:
            thumbs.step(15.0)


def _thumbnail_grid(
    state: AppState, items: list[tuple[str, str, str, str, str | None]], current: str, prefix: str
) -> None:
    """Cells of (thumbnail key, id, label, tooltip, source to open or None: not usable);
    the button of a cell is ``##<prefix>-<id>`` (no "/": the test engine's separator)."""
    thumbs = state.thumbnails
    cell = THUMBNAIL_SIZE + 12.0
    columns = max(1, int(imgui.get_content_region_avail().x // (cell + 8.0)))
    for n, (key, ident, label, tip, source) in enumerate(items):
        if n % columns:
            imgui.same_line()
        imgui.begin_group()
        visible = imgui.is_rect_visible(imgui.ImVec2(cell, cell + 20.0))
        usable = source is not None
        texture = thumbs.texture_id(key) if thumbs is not None and visible and usable else None
        if texture is None and thumbs is not None:
            texture = thumbs.placeholder_id()
        size = imgui.ImVec2(THUMBNAIL_SIZE, THUMBNAIL_SIZE)
        chosen = usable and source == current
        if chosen:
            imgui.push_style_color(imgui.Col_.button, imgui.ImVec4(0.9, 0.5, 0.2, 1.0))
        # Always an image button (a placeholder until the thumbnail exists): one ID.
        button = f"##{prefix}-{ident}"
        clicked = imgui.image_button(button, imgui.ImTextureRef(texture or 0), size)
        if chosen:
            imgui.pop_style_color()
        imgui.set_item_tooltip(tip)
        shown = label if len(label) <= 15 else label[:14] + "…"
        if usable:
            imgui.text(shown)
        else:
            imgui.text_disabled(shown)
        imgui.end_group()
        if clicked and source is not None:
            actions.request_open_source(state, source)


def _presets_tab(state: AppState) -> None:
    imgui.set_next_item_width(240.0)
    _, state.view.library_filter = imgui.input_text_with_hint(
        "##search", "search presets", state.view.library_filter
    )
    thumbs = state.thumbnails
    names = filter_names(backend.presets(), state.view.library_filter)
    imgui.same_line()
    pending = thumbs.pending if thumbs is not None else 0
    imgui.text_disabled(
        f"{len(names)} presets" + (f" · {pending} thumbnails to make" if pending else "")
    )
    _step_thumbnails(state)
    current = state.snap.source if state.snap is not None else ""
    _thumbnail_grid(state, [(n, n, n, n, n) for n in names], current, "preset")


def _collection_tab(state: AppState) -> None:
    if state.collection is None:
        state.collection = CollectionView()
    view = state.collection
    imgui.set_next_item_width(240.0)
    _, state.view.collection_filter = imgui.input_text_with_hint(
        "##search-mine", "search my materials", state.view.collection_filter
    )
    rows = view.items(state.view.collection_filter)
    imgui.same_line()
    note = f" · {view.message}" if view.message else ""
    imgui.text_disabled(f"{len(rows)} of {len(view.collection().entries)} materials{note}")
    if not view.collection().entries:
        imgui.text_disabled(
            "Drop .binary or .h5 files (or folders) here, or run `brdfedit collection add`."
        )
    _step_thumbnails(state)
    thumbs = state.thumbnails
    coll = view.collection()
    items: list[tuple[str, str, str, str, str | None]] = []
    for entry, status in rows:
        if status == "ok" and thumbs is not None:
            key = thumbs.add_entry(entry, coll)
        else:
            key = f"{COLLECTION_KEY}{entry.path}"
        # A file that disappeared or changed is marked and not opened from here.
        usable = status in ("ok", "stale")
        label = entry.name if usable else f"{entry.name} ({status})"
        tip = entry.path if usable else f"{entry.path}: {status} (brdfedit collection refresh)"
        # The id: the entry's hash of its path (a path holds "/").
        ident = hashlib.sha256(entry.path.encode()).hexdigest()[:12]
        items.append((key, ident, label, tip, entry.path if usable else None))
    current = state.snap.source if state.snap is not None else ""
    _thumbnail_grid(state, items, current, "mine")


# ------------------------------------------------------------------------ menus


def menus(state: AppState) -> None:
    """File, Edit and View menus."""
    if imgui.begin_menu("File"):
        if imgui.menu_item("Open…", "Ctrl+O", False)[0]:
            actions.request_open(state)
        if imgui.begin_menu("Open recent", bool(state.settings.recent)):
            for item in state.settings.recent:
                if imgui.menu_item(item, "", False)[0]:
                    actions.request_open_source(state, item)
            imgui.end_menu()
        imgui.separator()
        if imgui.menu_item("Save", "Ctrl+S", False, state.snap is not None)[0]:
            actions.request_save(state, save_as=False)
        if imgui.menu_item("Save as…", "Ctrl+Shift+S", False, state.snap is not None)[0]:
            actions.request_save(state, save_as=True)
        fitted.export_menu(state)
        imgui.separator()
        if imgui.menu_item("Screenshot of the window", "F12", False)[0]:
            actions.take_screenshot(state)
        if imgui.menu_item("Render as PNG", "", False)[0]:
            actions.take_screenshot(state, "viewport")
        if imgui.menu_item("Linear render as EXR", "", False)[0]:
            actions.take_screenshot(state, "exr")
        imgui.separator()
        if imgui.menu_item("Quit", "", False)[0]:
            if actions.confirm_exit(state):
                hello_imgui.get_runner_params().app_shall_exit = True
        imgui.end_menu()
    if imgui.begin_menu("Edit"):
        snap = state.snap
        if imgui.menu_item("Undo", "Ctrl+Z", False, bool(snap and snap.can_undo))[0]:
            actions.undo(state)
        if imgui.menu_item("Redo", "Ctrl+Y", False, bool(snap and snap.can_redo))[0]:
            actions.redo(state)
        if imgui.menu_item("Unlock all", "", False, bool(state.doc.locks))[0]:
            state.doc.locks.clear()
        imgui.end_menu()
    hello_imgui.show_view_menu(hello_imgui.get_runner_params())


# ------------------------------------------------------------------- status bar


def status_bar(state: AppState) -> None:
    """What the program is doing and how long the last solve, reconstruction and frame took."""
    worker = state.worker
    if state.startup.loading:
        imgui.text(f"{state.startup.progress.read()[0]} …")
    elif worker is not None and worker.busy:
        imgui.text(f"working: {worker.current_kind or 'queued'}")
    else:
        message = state.status if time.perf_counter() - state.status_time < 8.0 else "ready"
        imgui.text(message[:120])
    snap = state.snap
    if snap is not None:
        imgui.same_line(max(imgui.get_window_width() - 560.0, 300.0))
        imgui.text_disabled(
            f"solve {_ms(snap.solve_ms)} · reconstruction {_ms(snap.reconstruct_ms)} · "
            f"frame {state.frame.ms:.0f} ms"
        )
        if state.viewport is not None:
            imgui.same_line()
            imgui.text_disabled(f"· {state.viewport.samples} spp")
        if state.frame.latency.results_ms:
            imgui.same_line()
            imgui.text_disabled(f"· slider-to-pixels {state.frame.latency.results_ms[-1]:.0f} ms")


def _ms(value: float) -> str:
    return "–" if not np.isfinite(value) else f"{value:.1f} ms"


# ------------------------------------------------------------------------ modals


def modals(state: AppState) -> None:
    """Start-up progress, in-app file dialog and the modal prompts (:class:`Prompt`)."""
    if state.startup.loading:
        _loading_overlay(state)
        return
    if state.dialogs.dialog is not None and state.dialogs.dialog.native is None:
        _path_dialog(state)
    # One prompt at a time: two modals opened in one frame close each other, and
    # neither could be answered. The next one opens once the first is answered.
    for prompt in state.prompts()[:1]:
        draw = _PROMPTS[prompt]
        _centered_popup(prompt.value, lambda draw=draw: draw(state))


def _centered_popup(title: str, body: Any) -> None:
    if not imgui.is_popup_open(title):
        imgui.open_popup(title)
    viewport = imgui.get_main_viewport()
    imgui.set_next_window_pos(
        viewport.get_center(), imgui.Cond_.appearing.value, imgui.ImVec2(0.5, 0.5)
    )
    if imgui.begin_popup_modal(title, None, imgui.WindowFlags_.always_auto_resize.value)[0]:
        body()
        imgui.end_popup()


def _loading_overlay(state: AppState) -> None:
    viewport = imgui.get_main_viewport()
    imgui.set_next_window_pos(
        viewport.get_center(), imgui.Cond_.always.value, imgui.ImVec2(0.5, 0.5)
    )
    imgui.set_next_window_size(imgui.ImVec2(460.0, 0.0))
    flags = (
        imgui.WindowFlags_.no_decoration.value
        | imgui.WindowFlags_.no_move.value
        | imgui.WindowFlags_.no_saved_settings.value
    )
    imgui.begin("##loading", None, flags)
    imgui.text("Preparing the control space (the first launch builds it, up to a minute)")
    stage, fraction = state.startup.progress.read()
    imgui.progress_bar(
        fraction if fraction > 0 else -1.0 * imgui.get_time(),
        imgui.ImVec2(-1.0, 0.0),
        stage,
    )
    imgui.end()


def _load_error(state: AppState) -> None:
    imgui.text_colored(WARN, state.startup.error or "")
    if imgui.button("Quit"):
        hello_imgui.get_runner_params().app_shall_exit = True


def _path_dialog(state: AppState) -> None:
    dialog = state.dialogs.dialog
    assert dialog is not None
    kind = dialog.kind
    title = {
        DialogKind.OPEN: "Open a MERL BRDF",
        DialogKind.SAVE: "Save as",
        DialogKind.EXPORT: "Export",
    }.get(kind, f"Choose a {kind.value} file")

    def body() -> None:
        imgui.text("File path:")
        imgui.set_next_item_width(520.0)
        if imgui.is_window_appearing():
            imgui.set_keyboard_focus_here()
        entered, dialog.path = imgui.input_text(
            "##path", dialog.path, imgui.InputTextFlags_.enter_returns_true.value
        )
        if kind is DialogKind.OPEN and state.settings.recent:
            imgui.text_disabled("recent:")
            for item in state.settings.recent[:6]:
                if imgui.selectable(item, False)[0]:
                    dialog.path = item
        ok = imgui.button("OK") or entered
        imgui.same_line()
        cancel = imgui.button("Cancel")
        if ok:
            path = os.path.expanduser(dialog.path.strip())
            state.dialogs.dialog = None
            imgui.close_current_popup()
            actions.finish_path(state, dialog, path)
        elif cancel:
            state.dialogs.dialog = None
            imgui.close_current_popup()

    _centered_popup(title, body)


def _overwrite_prompt(state: AppState) -> None:
    path = state.dialogs.confirm_overwrite or ""
    imgui.text(f"{path} already exists.")
    imgui.text("Replace it with the edited material?")
    if imgui.button("Replace"):
        state.dialogs.confirm_overwrite = None
        imgui.close_current_popup()
        actions.save_to(state, path, overwrite=True)
    imgui.same_line()
    if imgui.button("Cancel"):
        state.dialogs.confirm_overwrite = None
        state.dialogs.after_save = None
        imgui.close_current_popup()


def _unsaved_prompt(state: AppState) -> None:
    name = state.snap.name if state.snap is not None else "the material"
    what = "quitting" if state.dialogs.quit_prompt else f"opening {state.dialogs.pending_open}"
    imgui.text(f"{name} has unsaved edits. Save them before {what}?")
    if imgui.button("Save"):
        pending, quitting = _close_unsaved_prompt(state)
        state.dialogs.after_save = actions.QUIT if quitting else pending
        actions.request_save(state, save_as=False)
    imgui.same_line()
    if imgui.button("Discard"):
        pending, quitting = _close_unsaved_prompt(state)
        if quitting:
            from . import settings

            settings.clear_autosave()  # the user chose to discard the edits
            state.prefs.autosave_enabled = False
            hello_imgui.get_runner_params().app_shall_exit = True
        elif pending is not None:
            actions.open_source(state, pending)
    imgui.same_line()
    if imgui.button("Cancel"):
        _close_unsaved_prompt(state)


def _close_unsaved_prompt(state: AppState) -> tuple[str | None, bool]:
    """Close the unsaved-edits prompt; returns what it asked about: (the source to
    open, whether quitting)."""
    dialogs = state.dialogs
    asked = dialogs.pending_open, dialogs.quit_prompt
    dialogs.quit_prompt = False
    dialogs.pending_open = None
    imgui.close_current_popup()
    return asked


def _recover_prompt(state: AppState) -> None:
    record = state.dialogs.recover
    if record is None:
        return
    imgui.text("The last session ended with unsaved edits of")
    imgui.text(f"  {record.source}  ({record.n_states} history states).")
    if imgui.button("Recover"):
        state.dialogs.recover = None
        imgui.close_current_popup()
        actions.recover(state, record)
    imgui.same_line()
    if imgui.button("Discard"):
        state.dialogs.recover = None
        imgui.close_current_popup()
        from . import settings

        settings.clear_autosave()


#: What each modal prompt draws (see :meth:`AppState.prompts`).
_PROMPTS = {
    Prompt.CANNOT_START: _load_error,
    Prompt.REPLACE: _overwrite_prompt,
    Prompt.UNSAVED: _unsaved_prompt,
    Prompt.RECOVER: _recover_prompt,
    Prompt.REPLACE_EXPORT: fitted.replace_export_prompt,
}
