"""The paper's applications in the editor: iso-contours, compare, sweep, similar, analysis.

* The space view draws the iso-contour of the current material's value of the selected
  attribute (Fig. 15) and offers a walk along it that holds the attribute.
* The Compare panel sets a second material (a preset, a file or a state of the edit
  history) as the reference of the A/B view and lists the per-attribute distances
  beside the global metrics (Fig. 13).
* The Sweep strip shows the material at equal steps of the selected attribute
  (Fig. 11); a click applies a step.
* The Similar list ranks the presets by attribute distance; a click opens one.
* The Analysis window shows the correlation matrix (Fig. 8), the survey scores of a
  cluster (Fig. 7) and α1–α2 slices (Fig. 9).

Slow work (opening a reference, reconstructing a sweep's tables, comparing, ranking
presets) runs on a background thread of :class:`Tasks`; solves run as worker jobs (the
solver's caches are not meant for two threads). Both return results, and the UI thread
alone puts them into :class:`AppsState`.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from imgui_bundle import imgui, implot
from numpy.typing import NDArray

from ..errors import BrdfEditError, InputError
from ..gamut import INSIDE_TOL
from . import actions, backend, contours, slicing
from .apps_state import (
    SWEEP_THUMBNAIL,
    Reference,
    SweepStrip,
    TableThumbnails,
    capture,
    on_worker,
)
from .library import filter_names
from .state import ABMode
from .widgets import attribute_combo, material_or_notice
from .worker import Job, MaterialWorker

if TYPE_CHECKING:
    from .state import AppState

__all__ = [
    "CLUSTER_PLOTS",
    "SIMILAR_TOP",
    "AnalysisViews",
    "BoxView",
    "CorrelationView",
    "analysis_panel",
    "apply_sweep_step",
    "choose_reference",
    "class_codes",
    "clear_reference",
    "compare_panel",
    "contour_controls",
    "frame",
    "make_sweep",
    "move_along_contour",
    "similar_panel",
    "space_overlay",
    "sweep_panel",
]

log = logging.getLogger(__name__)

CONTOUR_STEP_RANGE = (0.005, 0.3)
#: How much further outside the hull than where it starts a contour walk may go: the
#: solver's own tolerance on hull membership.
HULL_SLACK = INSIDE_TOL
CONTOUR_COLOUR = imgui.ImVec4(0.25, 1.0, 0.95, 1.0)
CONTOUR_OUTSIDE = imgui.ImVec4(0.25, 1.0, 0.95, 0.35)
ORIGIN_COLOUR = imgui.ImVec4(1.0, 0.85, 0.2, 1.0)
WARN = imgui.ImVec4(1.0, 0.72, 0.3, 1.0)
#: Largest number of steps of the sweep strip.
SWEEP_STEPS_MAX = 10
#: Time per frame the sweep thumbnails may render, milliseconds.
SWEEP_BUDGET_MS = 12.0
#: Rows of the Similar list.
SIMILAR_TOP = 8
#: The bar colours of A and B (the first two of implot's "deep" colour map).
COLOUR_A = imgui.ImVec4(0.298, 0.447, 0.690, 1.0)
COLOUR_B = imgui.ImVec4(0.867, 0.518, 0.322, 1.0)


# ------------------------------------------------------------------ iso-contours


def _hull_margin(state: AppState) -> Callable[[NDArray[np.float64]], bool]:
    """The region a contour walk from the current point may use: the hull edits move in
    (:meth:`AppState.edit_halfspaces`, the region the space view draws the contour
    inside), or (for a point that lies outside it) no further outside than it starts."""
    snap = state.snap
    assert snap is not None
    A, b = state.edit_halfspaces()
    start = max(float(np.max(A @ snap.x - b)), 0.0)

    def inside(point: NDArray[np.float64]) -> bool:
        return bool(np.max(A @ point - b) <= start + HULL_SLACK)

    return inside


def _contour_data(state: AppState, data: dict[str, Any]) -> dict[str, Any] | None:
    snap, core = state.snap, state.core
    if snap is None or core is None:
        return None
    key = data["key"]
    cached = state.apps.contour_cache
    if cached.get("key") == key:
        return cached
    attribute = state.settings.attribute
    level = float(core.attribute(snap.x, attribute))
    segments = contours.iso_segments(data["heat"], level, data["box"])
    polygon = data["polygon"]
    inside = contours.segments_inside(segments, lambda p: slicing.point_in_polygon(p, polygon))
    cached.clear()
    cached.update(key=key, level=level, segments=segments, inside=inside)
    return cached


def _plot_segments(label: str, segments: NDArray[np.float64], colour: Any) -> None:
    if segments.shape[0] == 0:
        return
    points = segments.reshape(-1, 2)
    spec = implot.Spec(line_color=colour, line_weight=2.0, flags=implot.LineFlags_.segments.value)
    implot.plot_line(
        label, np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1]), spec
    )


def space_overlay(state: AppState, data: dict[str, Any]) -> None:
    """Inside the space view's plot: the iso-contour and where the last walk began."""
    contour = _contour_data(state, data)
    if contour is None:
        return
    segments, inside = contour["segments"], contour["inside"]
    _plot_segments("iso-contour (outside)", segments[~inside], CONTOUR_OUTSIDE)
    _plot_segments("iso-contour", segments[inside], CONTOUR_COLOUR)
    origin = state.apps.contour_origin
    snap = state.snap
    if origin is not None and snap is not None and origin[2] == snap.generation:
        i, j = state.settings.pair
        spec = implot.Spec(
            marker=implot.Marker_.diamond.value,
            marker_size=6.0,
            marker_fill_color=ORIGIN_COLOUR,
            marker_line_color=imgui.ImVec4(0, 0, 0, 1),
        )
        implot.plot_scatter(
            "contour start", np.array([origin[0][i]]), np.array([origin[0][j]]), spec
        )


def contour_controls(state: AppState) -> None:
    """Under the space view: step along the iso-contour, holding the attribute."""
    snap = state.snap
    if snap is None or state.core is None:
        return
    name = backend.DISPLAY_NAMES[state.settings.attribute]
    imgui.text("Along the iso-contour:")
    imgui.same_line()
    back = imgui.arrow_button("##contour-back", imgui.Dir.left)
    imgui.set_item_tooltip(f"Move along the contour, holding {name}")
    imgui.same_line()
    forward = imgui.arrow_button("##contour-forward", imgui.Dir.right)
    imgui.set_item_tooltip(f"Move along the contour, holding {name}")
    imgui.same_line()
    imgui.set_next_item_width(110.0)
    low, high = CONTOUR_STEP_RANGE
    _, state.apps.contour_step = imgui.slider_float(
        "Step##contour", state.apps.contour_step, low, high, "%.3f"
    )
    imgui.set_item_tooltip("Arc length of one move, in L/100 units")
    origin = state.apps.contour_origin
    same = origin is not None and origin[1] == state.settings.attribute
    if origin is not None and same and origin[2] == snap.generation:
        start = float(state.core.attribute(origin[0], origin[1]))
        now = float(state.core.attribute(snap.x, origin[1]))
        if imgui.small_button("Show beside the start"):
            # Fig. 15: the two points side by side, equal in this attribute, unlike in look.
            choose_reference(state, "history", origin[3])
        imgui.set_item_tooltip("The start and the current material in the A/B split view")
        imgui.same_line()
        imgui.text_disabled(f"{name} {start:.3f} at the start (diamond), {now:.3f} here")
    if back or forward:
        move_along_contour(state, -1.0 if back else 1.0)


def move_along_contour(state: AppState, direction: float) -> bool:
    """Walk one step along the iso-contour of the selected attribute, then move there.

    Returns whether a move was submitted (a walk blocked at once by the hull is not).
    """
    snap, core = state.snap, state.core
    if snap is None or core is None:
        return False
    attribute = state.settings.attribute
    i, j = state.settings.pair
    start_x = snap.x.copy()

    def evaluate(points: NDArray[np.float64]) -> NDArray[np.float64]:
        return core.attribute(points, attribute)

    step = contours.step_along_contour(
        evaluate,
        start_x,
        i,
        j,
        direction * state.apps.contour_step,
        inside=_hull_margin(state),
    )
    name = backend.DISPLAY_NAMES[attribute]
    if step.walked <= 1e-6:
        reason = {
            "outside": "the contour leaves the space of measured materials this way",
            "flat": f"{name} is flat here: no contour to follow",
            "diverged": "could not follow the contour here",
        }.get(step.stopped, "no move")
        state.say(reason)
        return False
    origin = state.apps.contour_origin
    if origin is None or origin[2] != snap.generation or origin[1] != attribute:
        state.apps.contour_origin = (start_x, attribute, snap.generation, snap.history_index)
    target = step.x.copy()
    label = f"along the contour of {attribute}={step.level:.3f}"
    note = "" if not step.stopped else " (stopped at the edge of the space)"
    state.doc.gesture += 1
    gesture = f"contour-{state.doc.gesture}"

    def job(material: Any, w: MaterialWorker) -> str:
        # set_lab, not jump_to: the walk stays in the region it was allowed (a material
        # outside the hull is not pulled inside, which would change the held attribute).
        lab = material.lab
        lab[:, 0] = 100.0 * target
        # With locks, the lock rule keeps the walked attribute as well as the locked
        # ones (the point then leaves the plane of the walk); without, the walk stays
        # in its plane on the contour.
        material.set_lab(lab, label, keep=(attribute,) if material.locks else ())
        w.invalidate_table()
        w.record_path(gesture)
        return f"moved {step.walked:.3f} along the contour, {name} held at {step.level:.3f}{note}"

    if state.worker is None:
        return False
    state.worker.submit(Job("contour", job))
    return True


# ---------------------------------------------------------------- shared plumbing


def _idle(state: AppState) -> bool:
    """No drag in progress and the worker idle: background work may start."""
    worker = state.worker
    return (
        state.ready
        and worker is not None
        and not worker.busy
        and state.view.active_attr is None
        and state.view.colour_active is None
    )


def _lab_key(state: AppState) -> tuple[Any, ...]:
    snap = state.snap
    assert snap is not None
    return (snap.generation, np.round(snap.lab, 9).tobytes())


def _take(state: AppState, future: Future[Any], what: str) -> tuple[bool, Any]:
    """``(True, result)`` of a done ``future`` that succeeded; errors are reported."""
    try:
        return True, future.result()
    except BrdfEditError as exc:
        log.info("%s: %s", what, exc)
        message = str(exc)
    except Exception as exc:  # a bug in the background work: reported, not fatal
        log.exception("%s failed", what)
        message = f"{what} failed: {exc}"
    state.apps.errors[what] = message
    state.say(message)
    return False, None


def _got_reference(state: AppState, ref: Reference) -> bool:
    apps = state.apps
    apps.reference = ref
    apps.comparison = None
    apps.comparison_key = ()
    apps.compare_bars = {}
    state.view.ab_mode = ABMode.SPLIT  # show it: the split view against the chosen material
    state.say(f"comparing with {ref.name}")
    return True


def _got_comparison(state: AppState, result: Any) -> bool:
    apps = state.apps
    key = apps.comparison_pending_key
    if apps.reference is None or key[-1] != apps.reference.token:
        return False  # made for a reference no longer chosen
    apps.comparison = result
    apps.comparison_key = key
    apps.compare_bars = _bars(result)
    return True


def _got_sweep(state: AppState, made: tuple[SweepStrip, list[NDArray[np.float32]]]) -> bool:
    strip, tables = made
    thumbs = _thumbs(state)
    thumbs.clear()
    for k, table in enumerate(tables):
        thumbs.add((strip.key, k), table)
    state.apps.sweep = strip
    return True


def _got_similar(state: AppState, ranking: list[tuple[str, float]]) -> bool:
    state.apps.similar = list(ranking)
    state.apps.similar_key = state.apps.similar_pending_key
    return True


def _got_analysis(state: AppState, views: AnalysisViews) -> bool:
    state.apps.analysis = views
    return True


#: The background results :func:`frame` collects: the ``AppsState`` field of the future,
#: the key of its errors (:func:`_take`) and what takes a success in (returns whether it
#: was used; a used one clears the earlier error).
_RESULTS: tuple[tuple[str, str, Callable[[AppState, Any], bool]], ...] = (
    ("reference_pending", "compare", _got_reference),
    ("comparison_pending", "compare", _got_comparison),
    ("sweep_pending", "sweep", _got_sweep),
    ("similar_pending", "similar", _got_similar),
    ("analysis_pending", "analysis", _got_analysis),
)


def frame(state: AppState) -> None:
    """Once per frame (UI thread): collect background results, schedule follow-ups."""
    apps = state.apps
    for name, what, take_in in _RESULTS:
        future = getattr(apps, name)
        if future is None or not future.done():
            continue
        setattr(apps, name, None)
        ok, result = _take(state, future, what)
        if ok and take_in(state, result):
            apps.errors.pop(what, None)
    _schedule_comparison(state)
    if apps.thumbs is not None and apps.thumbs.pending:
        apps.thumbs.step(SWEEP_BUDGET_MS)


def _thumbs(state: AppState) -> TableThumbnails:
    if state.apps.thumbs is None:
        state.apps.thumbs = TableThumbnails(state.ctx)
    return state.apps.thumbs


def _set_lab_job(state: AppState, lab: NDArray[np.float64], label: str, message: str) -> int:
    """Ask the worker to put the material at coordinates ``lab`` (one history entry)."""
    target = np.array(lab, dtype=np.float64)
    state.doc.gesture += 1
    gesture = f"apply-{state.doc.gesture}"

    def job(material: Any, w: MaterialWorker) -> str:
        if material is None:
            raise InputError("no material is open")
        material.set_lab(target, label)
        w.invalidate_table()
        w.record_path(gesture)
        return message

    if state.worker is None:
        raise RuntimeError("the editor has not started")
    return state.worker.submit(Job("apply", job))


# ------------------------------------------------------------------------ compare


def choose_reference(state: AppState, kind: str, value: str | int) -> None:
    """Open a second material for the Compare panel and the A/B view (in the background).

    Parameters
    ----------
    kind
        ``"preset"`` or ``"file"`` (``value`` its name or path), or ``"history"``
        (``value`` the index of a state of the edit history).
    """
    apps, worker = state.apps, state.worker
    if worker is None:
        return
    token = apps.next_token
    apps.next_token -= 1
    tasks = apps.background()
    if kind in ("preset", "file"):
        source = os.path.expanduser(str(value)).strip()
        if kind == "file" and not os.path.isfile(source):
            message = f"{source or '(empty path)'}: no such file"
            apps.errors["compare"] = message
            state.say(message)
            return

        def task() -> Reference:
            material = backend.open_material(source)
            rgb = np.array(material.rgb_table(), dtype=np.float32)
            return Reference(token, str(material.name), material, rgb, material.attributes())

    elif kind == "history":
        index = int(value)

        def task() -> Reference:
            from ..material import Material

            captured = tasks.wait(capture(worker))
            if not 0 <= index < len(captured.history):
                raise InputError(f"the history has no state {index}")
            name = f"{captured.name} · state {index}"
            material = Material(source=captured.source, name=name, space=captured.space)
            material.residual_override = captured.residual_override
            material.set_lab(captured.history[index], captured.labels[index])
            rgb = np.array(material.rgb_table(), dtype=np.float32)
            return Reference(token, name, material, rgb, material.attributes())

    else:
        raise ValueError(f"unknown reference kind {kind!r}")
    apps.errors.pop("compare", None)
    apps.reference_pending = tasks.submit(task)


def clear_reference(state: AppState) -> None:
    """Back to comparing with the original (the A/B view shows the material as opened)."""
    state.apps.reference = None
    state.apps.comparison = None
    state.apps.comparison_key = ()
    state.apps.compare_bars = {}


def _schedule_comparison(state: AppState) -> None:
    apps, ref = state.apps, state.apps.reference
    if ref is None or apps.comparison_pending is not None or not _idle(state):
        return
    key = (*_lab_key(state), ref.token)
    if key == apps.comparison_key or (
        "compare" in apps.errors and key == apps.comparison_pending_key
    ):
        return  # done, or failed for this very state (no retry loop)
    snap, worker, tasks = state.snap, state.worker, apps.background()
    assert snap is not None and worker is not None
    generation, lab = snap.generation, snap.lab.copy()

    def task() -> Any:
        from ..compare import compare

        return compare(tasks.mirror(worker, generation, lab), ref.material)

    apps.comparison_pending_key = key
    apps.comparison_pending = tasks.submit(task)


def _bars(comparison: Any) -> dict[str, NDArray[np.float64]]:
    keys = backend.ATTRIBUTES
    return {
        "a": np.array([comparison.attributes_a[k] for k in keys], dtype=np.float64),
        "b": np.array([comparison.attributes_b[k] for k in keys], dtype=np.float64),
        "distance": np.array([comparison.attribute_distance[k] for k in keys], dtype=np.float64),
    }


def compare_panel(state: AppState) -> None:
    """Choose a second material; its attributes beside the material's; global metrics."""
    snap = material_or_notice(state.snap)
    if snap is None:
        return
    _reference_chooser(state)
    apps = state.apps
    ref = apps.reference
    if apps.reference_pending is not None:
        imgui.text_disabled("opening the second material …")
    if "compare" in apps.errors:
        imgui.text_colored(WARN, apps.errors["compare"])
    if ref is None:
        imgui.text_disabled(
            "Choose a second material: a preset, a file or a state of the history. "
            "The A/B view then shows it beside the edited one."
        )
        return
    imgui.separator()
    stale = apps.comparison is None or apps.comparison_key[:2] != _lab_key(state)
    avail = imgui.get_content_region_avail()
    plot_width = max(260.0, avail.x - 250.0)
    _compare_bars(state, ref, imgui.ImVec2(plot_width, max(160.0, avail.y - 4.0)))
    imgui.same_line()
    imgui.begin_group()
    imgui.text_colored(COLOUR_A, f"A  {snap.name}")
    imgui.text_colored(COLOUR_B, f"B  {ref.name}")
    comparison = apps.comparison
    if comparison is None:
        imgui.text_disabled("computing …")
    else:
        if stale:
            imgui.text_disabled("(updating …)")
        imgui.spacing()
        imgui.text(f"attribute distance  {comparison.attribute_space_distance:.3f}")
        imgui.set_item_tooltip("Euclidean norm of the 14 differences |ŷ_k(A) − ŷ_k(B)|")
        imgui.text(f"RMSE                {comparison.rmse:.4g}")
        imgui.set_item_tooltip("Root mean square of the BRDF differences, sr⁻¹")
        imgui.text(f"cos-weighted RMSE   {comparison.cosine_weighted_rmse:.4g}")
        imgui.set_item_tooltip("Weighted by cos θi · cos θo, sr⁻¹")
        imgui.text(f"cube-root metric    {comparison.cube_root:.4g}")
        imgui.set_item_tooltip(
            "Cosine-weighted RMS of the cube roots (Fores et al. 2012): closer to perception"
        )
        imgui.text(f"ΔE2000 of albedo    {comparison.delta_e2000:.2f}")
        imgui.spacing()
        order = np.argsort(-apps.compare_bars["distance"])[:3]
        names = ", ".join(backend.DISPLAY_NAMES[backend.ATTRIBUTES[k]] for k in order)
        imgui.push_text_wrap_pos(0.0)
        imgui.text_disabled(f"most different: {names}")
        imgui.pop_text_wrap_pos()
    if imgui.button("Clear##reference"):
        clear_reference(state)
    imgui.set_item_tooltip("Compare with the original again")
    imgui.end_group()


def _reference_chooser(state: AppState) -> None:
    apps, snap = state.apps, state.snap
    assert snap is not None
    imgui.set_next_item_width(200.0)
    shown = apps.reference.name if apps.reference is not None else "choose a preset"
    if imgui.begin_combo("##reference-preset", shown, imgui.ComboFlags_.height_large.value):
        if imgui.is_window_appearing():
            imgui.set_keyboard_focus_here()
        _, apps.reference_filter = imgui.input_text_with_hint(
            "##reference-filter", "search", apps.reference_filter
        )
        for name in filter_names(backend.presets(), apps.reference_filter):
            if imgui.selectable(f"{name}##reference-{name}", False)[0]:
                choose_reference(state, "preset", name)
        imgui.end_combo()
    imgui.set_item_tooltip("Compare with a preset")
    imgui.same_line()
    imgui.set_next_item_width(120.0)
    labels = [f"{k}: {label}" for k, label in enumerate(snap.history)]
    if imgui.begin_combo("##reference-history", "history state"):
        for k, label in enumerate(labels):
            if imgui.selectable(f"{label}##reference-state-{k}", False)[0]:
                choose_reference(state, "history", k)
        imgui.end_combo()
    imgui.set_item_tooltip("Compare with an earlier (or later) state of this material")
    imgui.same_line()
    imgui.set_next_item_width(max(120.0, imgui.get_content_region_avail().x - 110.0))
    entered, apps.reference_path = imgui.input_text_with_hint(
        "##reference-path",
        "or a .binary file path",
        apps.reference_path,
        imgui.InputTextFlags_.enter_returns_true.value,
    )
    imgui.same_line()
    if imgui.button("Compare file") or entered:
        choose_reference(state, "file", apps.reference_path)


def _compare_bars(state: AppState, ref: Reference, size: Any) -> None:
    bars = state.apps.compare_bars
    snap = state.snap
    assert snap is not None
    keys = backend.ATTRIBUTES
    if bars:
        values = np.concatenate([bars["a"], bars["b"]])
    else:  # before the first comparison: the attribute values we already know
        a = np.array([snap.attributes[k] for k in keys])
        b = np.array([ref.attributes[k] for k in keys])
        values = np.concatenate([a, b])
    flags = (
        implot.Flags_.no_menus.value
        | implot.Flags_.no_box_select.value
        | implot.Flags_.no_legend.value  # the names beside the plot say which is which
    )
    if implot.begin_plot("##compare-bars", size, flags):
        lock = implot.AxisFlags_.lock.value
        implot.setup_axes("", "", lock, lock | implot.AxisFlags_.invert.value)
        implot.setup_axes_limits(0.0, 1.0, -0.6, len(keys) - 0.4, implot.Cond_.always.value)
        implot.setup_axis_ticks(
            implot.ImAxis_.y1.value,
            [float(k) for k in range(len(keys))],
            [backend.DISPLAY_NAMES[k] for k in keys],
        )
        implot.push_colormap(implot.Colormap_.deep.value)
        spec = implot.Spec(flags=implot.BarGroupsFlags_.horizontal.value)
        implot.plot_bar_groups([f"A {snap.name}", f"B {ref.name}"], values, 0.75, 0.0, spec)
        implot.pop_colormap()
        implot.end_plot()


# -------------------------------------------------------------------------- sweep


def make_sweep(state: AppState) -> None:
    """Solve the sweep of the selected attribute (on the worker, quick), then reconstruct
    its tables in the background; the UI thread renders them."""
    snap, apps, worker = state.snap, state.apps, state.worker
    if snap is None or worker is None or not snap.attributes:
        return
    attribute = state.settings.attribute
    value = float(snap.attributes[attribute])
    to = apps.sweep_to if apps.sweep_to is not None else (1.0 if value < 0.5 else 0.0)
    steps = int(apps.sweep_steps)
    tasks = apps.background()

    def solve(material: Any, generation: int) -> tuple[tuple[Any, ...], list[Any]]:
        from .. import sweep as sweeping

        lab = np.asarray(material.lab, dtype=np.float64)
        key = (generation, np.round(lab, 9).tobytes(), attribute, float(to), steps)
        return key, sweeping.sweep(material, attribute, float(to), steps)

    def task() -> tuple[SweepStrip, list[NDArray[np.float32]]]:
        from .. import sweep as sweeping

        key, solved = tasks.wait(on_worker(worker, solve, "sweep"))
        mirror = tasks.mirror(worker, key[0], solved[0].lab)
        labs = [s.lab for s in solved]
        tables = [np.array(t, dtype=np.float32) for t in sweeping.step_tables(mirror, labs)]
        strip = SweepStrip(key, attribute, tuple(solved), sweeping.hull_stop(solved))
        return strip, tables

    apps.sweep_pending = tasks.submit(task)


def apply_sweep_step(state: AppState, index: int) -> None:
    """Make step ``index`` of the strip the current material (one history entry)."""
    strip, snap = state.apps.sweep, state.snap
    if strip is None or snap is None:
        return
    if strip.key[0] != snap.generation:
        state.say("this strip belongs to another material: make a new one")
        return
    step = strip.steps[index]
    name = backend.DISPLAY_NAMES[strip.attribute]
    _set_lab_job(
        state,
        step.lab,
        f"sweep step {index}: {strip.attribute}={step.achieved:.3f}",
        f"sweep step {index}: {name} {step.achieved:.3f}",
    )


def sweep_panel(state: AppState) -> None:
    """A strip of thumbnails along the selected attribute; a click applies a step."""
    apps, s = state.apps, state.settings
    snap = material_or_notice(state.snap)
    if snap is None:
        return
    attribute_combo(s, "##sweep-attribute")
    imgui.set_item_tooltip("The attribute to sweep (the space view's attribute)")
    imgui.same_line()
    value = float(snap.attributes[s.attribute])
    to = apps.sweep_to if apps.sweep_to is not None else (1.0 if value < 0.5 else 0.0)
    imgui.set_next_item_width(100.0)
    moved, to = imgui.slider_float("to##sweep", to, 0.0, 1.0, "%.2f")
    if moved:
        apps.sweep_to = float(to)
    imgui.same_line()
    imgui.set_next_item_width(90.0)
    _, apps.sweep_steps = imgui.slider_int("steps##sweep", apps.sweep_steps, 2, SWEEP_STEPS_MAX)
    imgui.same_line()
    busy = apps.sweep_pending is not None
    imgui.begin_disabled(busy)
    if imgui.button("Make strip"):
        make_sweep(state)
    imgui.end_disabled()
    imgui.set_item_tooltip(
        f"From the current {backend.DISPLAY_NAMES[s.attribute]} ({value:.2f}) to {to:.2f} "
        "in equal steps, each solved from the previous one inside the space"
    )
    strip = apps.sweep
    if busy:
        imgui.same_line()
        imgui.text_disabled("solving the steps …")
    elif strip is not None and strip.key[:2] != _lab_key(state):
        imgui.same_line()
        imgui.text_disabled("(made for an earlier state)")
    if "sweep" in apps.errors:
        imgui.text_colored(WARN, apps.errors["sweep"])
    if strip is None:
        imgui.text_disabled("Make a strip to see the material along the attribute.")
        return
    if strip.stop is not None:
        imgui.text_colored(
            WARN, f"The space stops the sweep from step {strip.stop} on (shown in orange)."
        )
    thumbs = _thumbs(state)
    placeholder = state.thumbnails.placeholder_id() if state.thumbnails is not None else 0
    size = imgui.ImVec2(SWEEP_THUMBNAIL, SWEEP_THUMBNAIL)
    cell = (
        SWEEP_THUMBNAIL + 2.0 * imgui.get_style().frame_padding.x + imgui.get_style().item_spacing.x
    )
    columns = max(1, int(imgui.get_content_region_avail().x // cell))
    for k, step in enumerate(strip.steps):
        if k % columns:
            imgui.same_line()
        imgui.begin_group()
        texture = thumbs.texture_id((strip.key, k)) or placeholder
        warn = not step.reached
        if warn:
            imgui.push_style_color(imgui.Col_.button, imgui.ImVec4(0.9, 0.5, 0.2, 1.0))
        clicked = imgui.image_button(f"##sweep-{k}", imgui.ImTextureRef(texture), size)
        if warn:
            imgui.pop_style_color()
        imgui.set_item_tooltip(
            f"step {k}: {backend.DISPLAY_NAMES[strip.attribute]} {step.achieved:.3f} "
            f"(target {step.target:.3f}); click to apply"
        )
        imgui.text(f"{step.achieved:.2f}" if k else f"{step.achieved:.2f} now")
        imgui.end_group()
        if clicked:
            apply_sweep_step(state, k)


# ------------------------------------------------------------------------ similar


def _schedule_similar(state: AppState) -> None:
    apps = state.apps
    if apps.similar_pending is not None or not _idle(state):
        return
    by = (state.settings.attribute,) if apps.similar_by_selected else None
    key = (*_lab_key(state), by)
    if key == apps.similar_key or ("similar" in apps.errors and key == apps.similar_pending_key):
        return
    snap, worker, tasks = state.snap, state.worker, apps.background()
    assert snap is not None and worker is not None
    generation, lab = snap.generation, snap.lab.copy()

    def task() -> list[tuple[str, float]]:
        from ..compare import similar

        # The panel lists the material itself first (its row shows where it stands).
        mirror = tasks.mirror(worker, generation, lab)
        return similar(mirror, None, by, SIMILAR_TOP, include_self=True)

    apps.similar_pending_key = key
    apps.similar_pending = tasks.submit(task)


def similar_panel(state: AppState) -> None:
    """The presets nearest to the material in attribute space; a click opens one."""
    if (snap := material_or_notice(state.snap)) is None:
        return
    apps = state.apps
    _schedule_similar(state)
    name = backend.DISPLAY_NAMES[state.settings.attribute]
    if imgui.radio_button("all attributes", not apps.similar_by_selected):
        apps.similar_by_selected = False
    imgui.same_line()
    if imgui.radio_button(f"only {name}##similar-by", apps.similar_by_selected):
        apps.similar_by_selected = True
    current_key = (
        *_lab_key(state),
        (state.settings.attribute,) if apps.similar_by_selected else None,
    )
    if apps.similar_pending is not None:
        imgui.same_line()
        imgui.text_disabled(
            "ranking the presets (the first time tabulates them, about a minute) …"
            if not apps.similar
            else "updating …"
        )
    if "similar" in apps.errors:
        imgui.text_colored(WARN, apps.errors["similar"])
    if not apps.similar:
        return
    if apps.similar_key != current_key:
        imgui.text_disabled("(for an earlier state)")
    imgui.separator()
    for rank, (preset, distance) in enumerate(apps.similar):
        if imgui.small_button(f"B##similar-compare-{preset}"):
            choose_reference(state, "preset", preset)
        imgui.set_item_tooltip(f"Compare with {preset}")
        imgui.same_line()
        selected = preset == snap.source
        clicked = imgui.selectable(
            f"{rank + 1:2d}. {preset}   {distance:.3f}###similar-{preset}", selected
        )[0]
        imgui.set_item_tooltip("Click to open this preset")
        if clicked and not selected:
            actions.request_open_source(state, preset)


# ----------------------------------------------------------------------- analysis

#: The paper's Fig. 8 shading, by class code −3..3 (negative strong … grey … positive strong).
SHADING_COLOURS = np.array(
    [
        [0.70, 0.10, 0.12, 1.0],  # negative, |r| > 0.8
        [0.88, 0.36, 0.32, 1.0],  # negative, 0.7 < |r| <= 0.8
        [0.98, 0.70, 0.64, 1.0],  # negative, |r| <= 0.7
        [0.45, 0.45, 0.47, 1.0],  # not significant (p > 0.05)
        [0.66, 0.80, 0.98, 1.0],  # positive, |r| <= 0.7
        [0.30, 0.55, 0.92, 1.0],  # positive, 0.7 < |r| <= 0.8
        [0.10, 0.25, 0.72, 1.0],  # positive, |r| > 0.8
    ],
    dtype=np.float32,
)
SHADING_LEGEND = (
    ("p > 0.05", 3),
    ("r ≤ 0.7", 4),
    ("0.7 < r ≤ 0.8", 5),
    ("r > 0.8", 6),
    ("−r ≤ 0.7", 2),
    ("0.7 < −r ≤ 0.8", 1),
    ("−r > 0.8", 0),
)
POPULATIONS = ("mos", "functionals")
_colormap: dict[str, int] = {}


def _frozen(array: Any, dtype: Any) -> NDArray[Any]:
    """A contiguous read-only copy (what implot takes, shared by every frame)."""
    out = np.array(array, dtype=dtype, order="C")
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class CorrelationView:
    """One population's Fig. 8, ready to draw (computed once, in the background).

    Attributes
    ----------
    result
        The :class:`brdfedit.analysis.Correlation`.
    pearson
        (14, 14) Pearson's r, float64.
    codes
        (14, 14) shading codes −3..3 (:func:`class_codes`); ``heat`` the same as float64.
    cells
        The numbers written in the cells, row by row.
    same_trend
        Share of the pairs where Spearman agrees (``Correlation.same_trend``).
    """

    result: Any
    pearson: NDArray[np.float64]
    codes: NDArray[np.int64]
    heat: NDArray[np.float64]
    cells: tuple[tuple[str, ...], ...]
    same_trend: float

    @classmethod
    def of(cls, result: Any) -> CorrelationView:
        """The view of a correlation."""
        pearson = _frozen(result.pearson, np.float64)
        codes = _frozen(class_codes(result), np.int64)
        cells = tuple(tuple(f"{r:.2f}" for r in row) for row in pearson)
        return cls(result, pearson, codes, _frozen(codes, np.float64), cells, result.same_trend())


@dataclass(frozen=True)
class BoxView:
    """One Fig. 7 box plot, ready to draw: quartiles per attribute and the materials."""

    median: NDArray[np.float64]
    below: NDArray[np.float64]  # median − first quartile
    above: NDArray[np.float64]  # third quartile − median
    points_x: NDArray[np.float64]
    points_y: NDArray[np.float64]
    top: float

    @classmethod
    def of(cls, values: Any, top: float | None) -> BoxView:
        """The box plot of ``values`` (n_materials, 14); ``top`` the y limit (None: from
        the values)."""
        values = np.asarray(values, dtype=np.float64)
        q1, median, q3 = np.nanpercentile(values, [25, 50, 75], axis=0)
        xs = np.arange(values.shape[1], dtype=np.float64)
        spread = np.linspace(-0.2, 0.2, values.shape[0]) if values.shape[0] > 1 else np.zeros(1)
        high = top if top is not None else float(np.nanmax(values)) * 1.1 + 1e-6
        return cls(
            _frozen(median, np.float64),
            _frozen(median - q1, np.float64),
            _frozen(q3 - median, np.float64),
            _frozen((xs[None, :] + spread[:, None]).ravel(), np.float64),
            _frozen(values.ravel(), np.float64),
            high,
        )


#: The two box plots of a cluster: title, ``ClusterStats`` field, y limit (None: from
#: the values).
CLUSTER_PLOTS = (
    ("Mean score", "mean_scores", 1.0),
    ("Agreement (variance of the ratings)", "agreement", None),
)


@dataclass(frozen=True)
class AnalysisViews:
    """What the Analysis window shows, computed once in the background (its inputs are
    the study's data, not the material) and drawn from as is every frame."""

    correlations: dict[str, CorrelationView]  # population → its Fig. 8
    clusters: dict[str, Any]  # cluster → brdfedit.analysis.ClusterStats
    boxes: dict[str, tuple[BoxView, ...]]  # cluster → its CLUSTER_PLOTS
    slices: Any  # brdfedit.analysis.Slices over all 14 attributes
    grids: dict[tuple[str, str], NDArray[np.float64]]  # (attribute, level) → heat map rows


def _compute_analysis() -> AnalysisViews:
    from .. import analysis

    correlations = {p: CorrelationView.of(analysis.correlation(p)) for p in POPULATIONS}
    clusters = analysis.cluster_agreement()
    boxes = {
        name: tuple(BoxView.of(getattr(stats, field), top) for _, field, top in CLUSTER_PLOTS)
        for name, stats in clusters.items()
    }
    slices = analysis.slices(backend.ATTRIBUTES)
    # implot draws a heat map's first row at the top: rows from high x2 down.
    grids = {
        (key, level): _frozen(values[::-1], np.float64)
        for key, levels in slices.values.items()
        for level, values in levels.items()
    }
    return AnalysisViews(correlations, clusters, boxes, slices, grids)


def class_codes(correlation: Any) -> NDArray[np.int64]:
    """(14, 14) shading codes −3..3 of a correlation (0: not significant)."""
    from ..analysis import shading_class

    n = correlation.pearson.shape[0]
    codes = np.zeros((n, n), dtype=np.int64)
    for i in range(n):
        for j in range(n):
            sign, strength = shading_class(correlation.pearson[i, j], correlation.pearson_p[i, j])
            codes[i, j] = strength if sign == "positive" else -strength
    return codes


def _shading_colormap() -> int:
    if "fig8" not in _colormap:
        _colormap["fig8"] = int(implot.add_colormap("brdfedit-fig8", SHADING_COLOURS, True))
    return _colormap["fig8"]


def analysis_panel(state: AppState) -> None:
    """The correlation matrix (Fig. 8), a cluster's scores (Fig. 7), α1–α2 slices (Fig. 9)."""
    apps = state.apps
    if apps.analysis is None:
        if apps.analysis_pending is None and "analysis" not in apps.errors:
            apps.analysis_pending = apps.background().submit(_compute_analysis)
        if "analysis" in apps.errors:
            imgui.text_colored(WARN, apps.errors["analysis"])
        else:
            imgui.text_disabled("computing the correlations and the survey statistics …")
        return
    views: AnalysisViews = apps.analysis
    if imgui.begin_tab_bar("##analysis-tabs"):
        if imgui.begin_tab_item("Correlations (Fig. 8)")[0]:
            _correlation_view(state, views)
            imgui.end_tab_item()
        if imgui.begin_tab_item("Clusters (Fig. 7)")[0]:
            _cluster_view(state, views)
            imgui.end_tab_item()
        if imgui.begin_tab_item("Slices (Fig. 9)")[0]:
            _slice_view(state, views)
            imgui.end_tab_item()
        imgui.end_tab_bar()


def _correlation_view(state: AppState, views: AnalysisViews) -> None:
    apps = state.apps
    for name, label in (("mos", "rated stimuli (MOS)"), ("functionals", "400 materials")):
        if imgui.radio_button(f"{label}##population-{name}", apps.analysis_population == name):
            apps.analysis_population = name
        imgui.same_line()
    population = apps.analysis_population
    drawn = views.correlations[population]
    if apps.analysis_drawn.get("population") != population:
        # What is drawn, for scripts and tests (read-only arrays, shared with the view).
        apps.analysis_drawn.update(population=population, pearson=drawn.pearson, codes=drawn.codes)
    result, matrix, codes = drawn.result, drawn.pearson, drawn.codes
    imgui.push_text_wrap_pos(0.0)
    imgui.text_disabled(
        f"Pearson r over {result.n} samples: the {result.description}. Spearman's ρ agrees "
        f"in sign and significance on {100 * drawn.same_trend:.0f} % of the 91 pairs."
    )
    imgui.pop_text_wrap_pos()
    n = len(backend.ATTRIBUTES)
    avail = imgui.get_content_region_avail()
    side = max(240.0, min(avail.x - 300.0, avail.y - 4.0))
    flags = (
        implot.Flags_.no_legend.value
        | implot.Flags_.no_menus.value
        | implot.Flags_.no_box_select.value
        | implot.Flags_.no_mouse_text.value
    )
    implot.push_colormap(_shading_colormap())
    if implot.begin_plot("##correlation", imgui.ImVec2(side + 130.0, side), flags):
        lock = implot.AxisFlags_.lock.value | implot.AxisFlags_.no_grid_lines.value
        implot.setup_axes("", "", lock, lock)
        implot.setup_axes_limits(0.0, n, 0.0, n, implot.Cond_.always.value)
        centres = [k + 0.5 for k in range(n)]
        # Numbers along x (the names do not fit under 14 columns), names with them on y.
        implot.setup_axis_ticks(implot.ImAxis_.x1.value, centres, [str(k + 1) for k in range(n)])
        implot.setup_axis_ticks(
            implot.ImAxis_.y1.value,
            [n - 0.5 - k for k in range(n)],
            [
                f"{backend.DISPLAY_NAMES[key]} {k + 1:2d}"
                for k, key in enumerate(backend.ATTRIBUTES)
            ],
        )
        implot.plot_heatmap(
            "##shading",
            drawn.heat,
            -3.0,
            3.0,
            "",
            implot.Point(0.0, 0.0),
            implot.Point(float(n), float(n)),
        )
        for i in range(n):
            for j in range(n):
                if i != j:
                    light = abs(int(codes[i, j])) == 1  # pale shades: dark text reads better
                    colour = (
                        imgui.ImVec4(0.1, 0.1, 0.12, 1.0) if light else imgui.ImVec4(1, 1, 1, 1)
                    )
                    implot.push_style_color(implot.Col_.inlay_text.value, colour)
                    implot.plot_text(drawn.cells[i][j], j + 0.5, n - 0.5 - i)
                    implot.pop_style_color()
        if implot.is_plot_hovered():
            mouse = implot.get_plot_mouse_pos()
            j, i = int(mouse.x), n - 1 - int(mouse.y)
            if 0 <= i < n and 0 <= j < n:
                imgui.set_tooltip(
                    f"{backend.DISPLAY_NAMES[backend.ATTRIBUTES[i]]} × "
                    f"{backend.DISPLAY_NAMES[backend.ATTRIBUTES[j]]}\n"
                    f"Pearson r {matrix[i, j]:+.3f}, p {result.pearson_p[i, j]:.2g}\n"
                    f"Spearman ρ {result.spearman[i, j]:+.3f}, p {result.spearman_p[i, j]:.2g}"
                )
        implot.end_plot()
    implot.pop_colormap()
    imgui.same_line()
    imgui.begin_group()
    imgui.text("Shading (Fig. 8)")
    for label, code in SHADING_LEGEND:
        r, g, b, _ = (float(c) for c in SHADING_COLOURS[code])
        imgui.color_button(f"##shade-{code}", imgui.ImVec4(r, g, b, 1.0), 0, imgui.ImVec2(14, 14))
        imgui.same_line()
        imgui.text(label)
    imgui.end_group()


def _cluster_view(state: AppState, views: AnalysisViews) -> None:
    apps = state.apps
    names = list(views.clusters)
    if not names:
        imgui.text_disabled("no cluster has rated materials")
        return
    apps.analysis_cluster = min(apps.analysis_cluster, len(names) - 1)
    imgui.set_next_item_width(160.0)
    _, apps.analysis_cluster = imgui.combo("cluster##fig7", apps.analysis_cluster, names)
    stats = views.clusters[names[apps.analysis_cluster]]
    imgui.same_line()
    imgui.text_disabled(
        f"{len(stats.materials)} rated MERL materials; bars: median over them, "
        "whiskers: quartiles, dots: the materials"
    )
    avail = imgui.get_content_region_avail()
    height = max(140.0, (avail.y - 8.0) / 2.0)
    boxes = views.boxes[names[apps.analysis_cluster]]
    for (title, _, _), box in zip(CLUSTER_PLOTS, boxes, strict=True):
        _box_plot(title, box, imgui.ImVec2(-1.0, height))


#: The x positions of the attributes in a box plot.
_BOX_XS = np.arange(len(backend.ATTRIBUTES), dtype=np.float64)


def _box_plot(title: str, box: BoxView, size: Any) -> None:
    n = len(backend.ATTRIBUTES)
    flags = implot.Flags_.no_legend.value | implot.Flags_.no_menus.value
    if implot.begin_plot(f"{title}##fig7-{title}", size, flags):
        lock = implot.AxisFlags_.lock.value
        implot.setup_axes("", "", lock, lock)
        implot.setup_axes_limits(-0.6, n - 0.4, 0.0, box.top, implot.Cond_.always.value)
        implot.setup_axis_ticks(
            implot.ImAxis_.x1.value, [float(k) for k in range(n)], list(backend.ATTRIBUTES)
        )
        implot.plot_bars("median", _BOX_XS, box.median, 0.6)
        implot.plot_error_bars("quartiles", _BOX_XS, box.median, box.below, box.above)
        spec = implot.Spec(marker=implot.Marker_.circle.value, marker_size=2.5)
        implot.plot_scatter("materials", box.points_x, box.points_y, spec)
        implot.end_plot()


def _slice_view(state: AppState, views: AnalysisViews) -> None:
    apps = state.apps
    keys = list(backend.ATTRIBUTES)
    index = keys.index(apps.analysis_attribute) if apps.analysis_attribute in keys else 0
    imgui.set_next_item_width(200.0)
    changed, index = imgui.combo("attribute##fig9", index, [backend.DISPLAY_NAMES[k] for k in keys])
    if changed:
        apps.analysis_attribute = keys[index]
    result = views.slices
    key = keys[index]
    x1, x2 = result.x1, result.x2
    avail = imgui.get_content_region_avail()
    side = max(160.0, min((avail.x - 90.0) / 2.0 - 8.0, avail.y - 40.0))
    implot.push_colormap(implot.Colormap_.viridis.value)
    for n, level in enumerate(("low", "high")):
        if n:
            imgui.same_line()
        rest = ", ".join(f"{v:.2f}" for v in result.levels[level])
        imgui.begin_group()
        imgui.text(f"α3..α5 {level}: ({rest})")
        flags = implot.Flags_.no_legend.value | implot.Flags_.no_menus.value
        if implot.begin_plot(f"##fig9-{level}", imgui.ImVec2(side, side), flags):
            lock = implot.AxisFlags_.lock.value
            implot.setup_axes("α1 (L1/100)", "α2 (L2/100)", lock, lock)
            implot.setup_axes_limits(x1[0], x1[-1], x2[0], x2[-1], implot.Cond_.always.value)
            implot.plot_heatmap(
                f"##fig9-heat-{level}",
                views.grids[key, level],
                0.0,
                1.0,
                "",
                implot.Point(float(x1[0]), float(x2[0])),
                implot.Point(float(x1[-1]), float(x2[-1])),
            )
            implot.end_plot()
        imgui.end_group()
    imgui.same_line()
    implot.colormap_scale("##fig9-scale", 0.0, 1.0, imgui.ImVec2(60.0, side))
    implot.pop_colormap()
