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

Slow work (opening a reference, solving a sweep, rendering its thumbnails' tables,
ranking presets) runs on a background thread of :class:`Tasks`; it returns results
and the UI thread alone puts them into :class:`AppsState`.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from imgui_bundle import imgui, implot
from numpy.typing import NDArray

from . import backend, contours, slicing
from .worker import Job, MaterialWorker

if TYPE_CHECKING:
    from .app import AppState

__all__ = [
    "CONTOUR_STEP_DEFAULT",
    "AppsState",
    "Tasks",
    "contour_controls",
    "move_along_contour",
    "space_overlay",
]

log = logging.getLogger(__name__)

#: Default arc length of one "move along the contour" click, x = L/100 units.
CONTOUR_STEP_DEFAULT = 0.05
CONTOUR_STEP_RANGE = (0.005, 0.3)
#: How much further outside the hull than where it starts a contour walk may go.
HULL_SLACK = 1e-9
CONTOUR_COLOUR = imgui.ImVec4(0.25, 1.0, 0.95, 1.0)
CONTOUR_OUTSIDE = imgui.ImVec4(0.25, 1.0, 0.95, 0.35)
ORIGIN_COLOUR = imgui.ImVec4(1.0, 0.85, 0.2, 1.0)
WARN = imgui.ImVec4(1.0, 0.72, 0.3, 1.0)


class Tasks:
    """One background thread for the panels' slow work; results come back as futures."""

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="brdfedit-apps")
        self._lock = threading.Lock()

    def submit(self, fn: Callable[[], Any]) -> Future[Any]:
        """Run ``fn()`` in the background."""
        with self._lock:
            return self._pool.submit(fn)

    def stop(self) -> None:
        """Drop queued work and end the thread (the running task finishes)."""
        self._pool.shutdown(wait=False, cancel_futures=True)


@dataclass
class AppsState:
    """What the application panels remember (part of :class:`~brdfedit.gui.app.AppState`).

    Attributes
    ----------
    contour_step
        Arc length of one contour move, x units.
    contour_origin
        ``(x, attribute, generation)`` where the current walk along a contour began.
    contour_cache
        Segments of the drawn contour, keyed by the space view's key.
    """

    contour_step: float = CONTOUR_STEP_DEFAULT
    contour_origin: tuple[NDArray[np.float64], str, int] | None = None
    contour_cache: dict[str, Any] = field(default_factory=dict)
    tasks: Tasks | None = None

    def background(self) -> Tasks:
        """The background thread (started on first use)."""
        if self.tasks is None:
            self.tasks = Tasks()
        return self.tasks


# ------------------------------------------------------------------ iso-contours


def _hull_margin(state: AppState) -> Callable[[NDArray[np.float64]], bool]:
    """The region a contour walk from the current point may use: the hull, or (for a
    material that starts outside it) no further outside than it starts."""
    core, snap = state.core, state.snap
    assert core is not None and snap is not None
    start = max(float(np.max(core.A @ snap.x - core.b)), 0.0)

    def inside(point: NDArray[np.float64]) -> bool:
        return bool(np.max(core.A @ point - core.b) <= start + HULL_SLACK)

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
        imgui.same_line()
        imgui.text_disabled(f"{name}: {start:.3f} at the start (diamond), {now:.3f} here")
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
        state.apps.contour_origin = (start_x, attribute, snap.generation)
    target = step.x.copy()
    label = f"along the contour of {attribute}={step.level:.3f}"
    note = "" if not step.stopped else " (stopped at the edge of the space)"
    state.gesture += 1
    gesture = f"contour-{state.gesture}"

    def job(material: Any, w: MaterialWorker) -> str:
        # set_lab, not jump_to: the walk stays in the region it was allowed (a material
        # outside the hull is not pulled inside, which would change the held attribute).
        lab = material.lab
        lab[:, 0] = 100.0 * target
        material.set_lab(lab, label)
        w.invalidate_table()
        w.record_path(gesture)
        return f"moved {step.walked:.3f} along the contour, {name} held at {step.level:.3f}{note}"

    if state.worker is None:
        return False
    state.worker.submit(Job("contour", job))
    return True
