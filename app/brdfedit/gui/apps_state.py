"""What the application panels remember, and the threads their slow work runs on.

Kept apart from :mod:`brdfedit.gui.apps_panels` (which draws) so that
:mod:`brdfedit.gui.state` can hold an :class:`AppsState` without importing the panels
(and, through them, the actions that take the state): the import picture stays acyclic.
Nothing here imports imgui.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable, Hashable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import BrdfEditError, InputError
from .library import ThumbnailRenderer
from .worker import Job, MaterialWorker

__all__ = [
    "CAPTURE_TIMEOUT_S",
    "CONTOUR_STEP_DEFAULT",
    "SWEEP_SAMPLES",
    "SWEEP_STEPS_DEFAULT",
    "SWEEP_THUMBNAIL",
    "AppsState",
    "Captured",
    "Reference",
    "SweepStrip",
    "TableThumbnails",
    "Tasks",
    "capture",
    "on_worker",
]

log = logging.getLogger(__name__)

#: Default arc length of one "move along the contour" click, x = L/100 units.
CONTOUR_STEP_DEFAULT = 0.05
#: Longest wait of the background thread for the worker's answer, seconds.
CAPTURE_TIMEOUT_S = 60.0
#: Sweep strip: default number of steps, thumbnail side and samples per pixel.
SWEEP_STEPS_DEFAULT = 6
SWEEP_THUMBNAIL = 88
SWEEP_SAMPLES = 24


class Tasks:
    """One background thread for the panels' slow work; results come back as futures.

    It also keeps a private *mirror* of the edited material (same source, same space)
    that follows the current coordinates, so comparisons, sweeps and rankings never
    touch the worker's material and never hold up an edit. The thread is a daemon:
    closing the window never waits for a long task (e.g. the first ranking of the
    presets).
    """

    def __init__(self) -> None:
        self._queue: queue.Queue[tuple[Future[Any], Callable[[], Any]] | None] = queue.Queue()
        self._stopped = threading.Event()
        self._mirror: tuple[int, Any] | None = None  # (generation, Material); this thread only
        self._thread = threading.Thread(target=self._loop, name="brdfedit-apps", daemon=True)
        self._thread.start()

    def submit(self, fn: Callable[[], Any]) -> Future[Any]:
        """Run ``fn()`` in the background (after the tasks submitted before it)."""
        future: Future[Any] = Future()
        if self._stopped.is_set():
            future.cancel()
            return future
        self._queue.put((future, fn))
        return future

    def stop(self) -> None:
        """Drop queued work and end the thread (a running task is abandoned)."""
        self._stopped.set()
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                break
            if item is not None:
                item[0].cancel()
        self._queue.put(None)

    def _loop(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            future, fn = item
            if not future.set_running_or_notify_cancel():
                continue
            try:
                future.set_result(fn())
            except BaseException as exc:  # handed to the UI thread, which reports it
                future.set_exception(exc)

    def wait(self, future: Future[Any], timeout: float = CAPTURE_TIMEOUT_S) -> Any:
        """The result of a worker job's future (background thread); gives up on stop."""
        deadline = time.perf_counter() + timeout
        while not future.done():
            if self._stopped.is_set():
                raise BrdfEditError("the editor is closing")
            if time.perf_counter() > deadline:
                raise BrdfEditError("the material is busy: try again")
            time.sleep(0.05)
        return future.result()

    def mirror(self, worker: MaterialWorker, generation: int, lab: NDArray[np.float64]) -> Any:
        """The mirror of the worker's material at coordinates ``lab`` (background thread).

        Raises
        ------
        BrdfEditError
            When the material changed meanwhile (the result would be stale) or none is open.
        """
        from ..material import Material

        if self._mirror is None or self._mirror[0] != generation:
            captured = self.wait(capture(worker))
            if captured.generation != generation:
                raise BrdfEditError("the material changed meanwhile")
            material = Material(source=captured.source, name=captured.name, space=captured.space)
            material.residual_override = captured.residual_override
            self._mirror = (generation, material)
        material = self._mirror[1]
        if not np.array_equal(material.lab, lab):
            material.set_lab(np.asarray(lab, dtype=np.float64), "mirror")
        return material


@dataclass(frozen=True)
class Captured:
    """What a reference or the mirror needs of the worker's material (read on its thread)."""

    generation: int
    source: Any
    name: str
    space: Any
    residual_override: float | None
    history: tuple[NDArray[np.float64], ...]
    labels: tuple[str, ...]


def capture(worker: MaterialWorker) -> Future[Captured]:
    """Ask the worker for the material's source, space and history coordinates."""

    def read(material: Any, generation: int) -> Captured:
        return Captured(
            generation,
            material.source,
            str(material.name),
            material.space,
            material.residual_override,
            tuple(np.array(e.lab, dtype=np.float64) for e in material.history),
            tuple(str(e.label) for e in material.history),
        )

    return on_worker(worker, read, "capture")


@dataclass(frozen=True)
class Reference:
    """The second material of the Compare panel and of the A/B view.

    Attributes
    ----------
    token
        Negative and unique: the A/B view's key for its table.
    name
        What the A/B view and the panel call it.
    material
        A private :class:`~brdfedit.material.Material` (read on the background thread).
    rgb
        Its display table ``(3, 90, 90, 180)`` float32.
    attributes
        Its normalised attribute values.
    """

    token: int
    name: str
    material: Any
    rgb: NDArray[np.float32]
    attributes: dict[str, float]


@dataclass(frozen=True)
class SweepStrip:
    """A sweep of the current material along one attribute, with its thumbnails' keys."""

    key: tuple[Any, ...]
    attribute: str
    steps: tuple[Any, ...]  # brdfedit.sweep.SweepStep
    stop: int | None


@dataclass
class AppsState:
    """What the application panels remember (part of :class:`~brdfedit.gui.state.AppState`).

    Attributes
    ----------
    contour_step
        Arc length of one contour move, x units.
    contour_origin
        ``(x, attribute, generation, history index)`` where the current walk along a
        contour began.
    contour_cache
        Segments of the drawn contour, keyed by the space view's key.
    reference
        The chosen second material (``None``: the A/B view shows the original).
    comparison
        The newest :class:`brdfedit.compare.Comparison` of the material with it, and
        ``comparison_key`` what it was computed for.
    compare_bars
        The values the bar chart draws (``"a"``, ``"b"``: 14 each, ATTRIBUTES order).
    sweep
        The newest sweep strip; ``sweep_pending`` the one being made.
    similar
        The newest ranking ``[(preset, distance)]`` and ``similar_key`` its query.
    analysis
        The Analysis window's :class:`brdfedit.gui.apps_panels.AnalysisViews`;
        ``analysis_population``, ``analysis_cluster`` and ``analysis_attribute`` its
        choices, ``analysis_drawn`` what its correlation tab shows (for scripts).
    """

    contour_step: float = CONTOUR_STEP_DEFAULT
    contour_origin: tuple[NDArray[np.float64], str, int, int] | None = None
    contour_cache: dict[str, Any] = field(default_factory=dict)
    tasks: Tasks | None = None
    # compare
    reference: Reference | None = None
    reference_pending: Future[Reference] | None = None
    reference_filter: str = ""
    reference_path: str = ""
    next_token: int = -2
    comparison: Any = None
    comparison_key: tuple[Any, ...] = ()
    comparison_pending: Future[Any] | None = None
    comparison_pending_key: tuple[Any, ...] = ()
    compare_bars: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    # sweep
    sweep_steps: int = SWEEP_STEPS_DEFAULT
    sweep_to: float | None = None
    sweep: SweepStrip | None = None
    sweep_pending: Future[tuple[SweepStrip, list[NDArray[np.float32]]]] | None = None
    thumbs: TableThumbnails | None = None
    # similar
    similar_by_selected: bool = False
    similar: list[tuple[str, float]] = field(default_factory=list)
    similar_key: tuple[Any, ...] = ()
    similar_pending: Future[list[tuple[str, float]]] | None = None
    similar_pending_key: tuple[Any, ...] = ()
    # analysis
    analysis: Any = None
    analysis_pending: Future[Any] | None = None
    analysis_population: str = "mos"
    analysis_cluster: int = 0
    analysis_attribute: str = "metallic"
    analysis_drawn: dict[str, Any] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)

    def background(self) -> Tasks:
        """The background thread (started on first use)."""
        if self.tasks is None:
            self.tasks = Tasks()
        return self.tasks

    def reference_table(self) -> tuple[int, NDArray[np.float32]] | None:
        """``(token, table)`` of the reference for the A/B view, if one is chosen."""
        ref = self.reference
        return None if ref is None else (ref.token, ref.rgb)

    def ab_label(self) -> str:
        """What the A/B view calls its second picture."""
        return "original" if self.reference is None else self.reference.name


class TableThumbnails(ThumbnailRenderer):
    """Small renders of arbitrary tables (the sweep strip), made on the UI thread.

    Parameters
    ----------
    ctx
        The window's moderngl context (``None``: CPU previews).
    samples
        Samples per pixel of each thumbnail.
    """

    def __init__(self, ctx: Any, samples: int = SWEEP_SAMPLES) -> None:
        super().__init__(ctx, SWEEP_THUMBNAIL, samples)
        self._queue: list[tuple[Hashable, NDArray[np.float32]]] = []

    def add(self, key: Hashable, rgb: NDArray[np.float32]) -> None:
        """Queue a table (the thumbnail appears once rendered)."""
        self._queue.append((key, rgb))

    def clear(self) -> None:
        """Forget every thumbnail and queued table."""
        super().clear()
        self._queue.clear()

    @property
    def pending(self) -> int:
        """Thumbnails still to be made."""
        return len(self._queue) + self.rendering

    def _next_table(self) -> tuple[Hashable, NDArray[np.float32]] | None:
        return self._queue.pop(0) if self._queue else None


def on_worker(worker: MaterialWorker, fn: Callable[[Any, int], Any], kind: str) -> Future[Any]:
    """Run ``fn(material, generation)`` as a worker job; its result comes back as a future.

    The solver keeps per-call caches, so every solve happens on the worker thread.
    """
    future: Future[Any] = Future()

    def job(material: Any, w: MaterialWorker) -> str:
        if material is None:
            future.set_exception(InputError("no material is open"))
            return ""
        try:
            future.set_result(fn(material, w.generation))
        except BaseException as exc:  # handed back through the future
            future.set_exception(exc)
        return ""

    worker.submit(Job(kind, job))
    return future
