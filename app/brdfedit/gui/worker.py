"""The editor's worker thread: every change to the material happens here.

The window never touches the material directly. It submits jobs (open, edit, undo, …)
and, once per frame, picks up the newest :class:`Snapshot` the worker published. That
keeps solves and reconstructions off the UI thread, so the window never freezes.

Stale work is dropped in two places:

* while a slider is dragged, each new value *replaces* a pending edit of the same
  gesture that has not started yet, so the worker always solves for the latest value;
* a solve whose reconstruction would already be superseded by a newer pending edit
  skips the reconstruction (unless the picture would otherwise stay old for longer
  than :data:`MAX_PICTURE_AGE_S`), and snapshots carry a sequence number so the window
  only ever shows the newest one.
"""

from __future__ import annotations

import logging
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..constants import N_COMPONENTS
from ..errors import BrdfEditError

__all__ = [
    "MAX_PICTURE_AGE_S",
    "Job",
    "MaterialWorker",
    "Snapshot",
]

log = logging.getLogger(__name__)

#: Longest time a drag may go without a new reconstruction, seconds.
MAX_PICTURE_AGE_S = 0.12


@dataclass(frozen=True, eq=False)
class Snapshot:
    """What the window shows of the material, published by the worker.

    Attributes
    ----------
    seq
        Sequence number of the job that produced it (increasing).
    generation
        Increases each time a different material is opened.
    name, source
        Display name and where it came from (path or preset name).
    x
        ``(5,)`` lightness coordinates / 100.
    lab
        ``(5, 3)`` (L, a, b) per component.
    attributes
        Normalised attribute values, 0..1 inside the hull.
    table_seq
        Sequence number of the job whose reconstruction ``rgb`` is.
    rgb
        ``(3, 90, 90, 180)`` float32 physical table, or ``None`` when unchanged since
        the previous snapshot of this generation.
    can_undo, can_redo, dirty
        History and save state.
    message
        What the last job did (shown in the status bar).
    unreachable
        Attributes whose last target could not be met.
    inside_hull
        Whether the last edit stayed inside the hull.
    stopped_local
        Whether the last edit stopped short of a target to stay near the material (a
        material from outside the MERL gamut; another edit goes on from there).
    solve_ms, reconstruct_ms
        Duration of the last solve and of the last reconstruction.
    path
        ``(n, 5)`` the x visited during the last edit gesture.
    error
        A user-facing error from the last job, if it failed.
    history, history_index
        One label per history state and the position of the current one.
    colour
        CIE L*a*b* of the material's albedo (what the colour controls act on).
    swatch
        That colour as display sRGB in [0, 1].
    gamut_distance
        How far the material as opened lies outside the MERL hull (x = L/100; 0 inside).
    merl_distance
        How far the current state lies outside the MERL hull (0 inside).
    reachable
        Attribute → (low, high) normalised range over the edit hull (MERL scale).
    edit_hull
        The :class:`brdfedit.hull.Hull` edits move in (``None`` before the first open).
    saved_path
        The file the material was last saved to (``None``: not saved since opened).
    intervals
        Attribute → (low, high) 90 % prediction interval of its value (normalised, MERL
        scale; empty without the study data): how sure the value is.
    others_moved
        Attribute → change of each attribute neither set nor held in the last edit.
    """

    seq: int
    generation: int
    name: str
    source: str
    x: NDArray[np.float64]
    lab: NDArray[np.float64]
    attributes: dict[str, float]
    table_seq: int
    rgb: Any
    can_undo: bool
    can_redo: bool
    dirty: bool
    message: str = ""
    unreachable: tuple[str, ...] = ()
    inside_hull: bool = True
    stopped_local: bool = False
    solve_ms: float = float("nan")
    reconstruct_ms: float = float("nan")
    path: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 5)))
    error: str | None = None
    history: tuple[str, ...] = ()
    history_index: int = -1
    colour: NDArray[np.float64] = field(default_factory=lambda: np.full(3, np.nan))
    swatch: tuple[float, float, float] = (0.5, 0.5, 0.5)
    gamut_distance: float = 0.0
    merl_distance: float = 0.0
    reachable: dict[str, tuple[float, float]] = field(default_factory=dict)
    edit_hull: Any = None
    saved_path: str | None = None
    intervals: dict[str, tuple[float, float]] = field(default_factory=dict)
    others_moved: dict[str, float] = field(default_factory=dict)


@dataclass(eq=False)
class Job:
    """One request to the worker.

    Attributes
    ----------
    kind
        ``"open"``, ``"edit"``, ``"call"``, … (free text, shown in errors).
    run
        Does the work on the material (worker thread); returns a status message or a
        dict of extra snapshot fields. It receives the current material (``None``
        before the first open) and the worker.
    coalesce
        Jobs with the same non-empty key replace each other while pending.
    seq
        Filled in by :meth:`MaterialWorker.submit`.
    submitted
        ``time.perf_counter()`` when submitted.
    locks
        The locks the job runs with: every job gives them to the material before it
        runs (:attr:`brdfedit.material.Material.locks`), so no action that moves the
        material can forget them. Taken from :attr:`MaterialWorker.locks_source` at
        submission unless set.
    """

    kind: str
    run: Callable[[Any, MaterialWorker], Any]
    coalesce: str = ""
    seq: int = 0
    submitted: float = 0.0
    #: The locked attributes when submitted (filled in by :meth:`MaterialWorker.submit`).
    locks: frozenset[str] | None = None


class MaterialWorker:
    """A thread owning the material; see the module docstring.

    Parameters
    ----------
    describe
        Builds the snapshot fields of a material (x, lab, attributes, history flags,
        name, source); called on the worker thread after each job.
    table
        Reconstructs a material's float32 table; called on the worker thread.
    on_error
        Called with (job, exception) for unexpected exceptions (for logging).
    """

    def __init__(
        self,
        describe: Callable[[Any], dict[str, Any]],
        table: Callable[[Any], Any],
        on_error: Callable[[Job, BaseException], None] | None = None,
    ) -> None:
        self._describe = describe
        self._table = table
        self._on_error = on_error
        self._cond = threading.Condition()
        self._queue: deque[Job] = deque()
        self._seq = 0
        self._stop = False
        self._busy: Job | None = None
        self._latest: Snapshot | None = None
        self.material: Any = None
        self.generation = 0
        self._table_seq = 0
        self._table_time = 0.0
        self._need_table = True
        self._path: list[NDArray[np.float64]] = []
        self._path_key = ""
        self._gesture_key = ""
        self._gesture_base = 0
        self._gesture_generation = 0
        #: Called with the material after each successful job (worker thread).
        self.after_job: Callable[[Any], None] | None = None
        #: Gives the locked attributes when a job is submitted (any thread).
        self.locks_source: Callable[[], frozenset[str]] | None = None
        self._original: tuple[int, Any] | None = None
        self._handovers: deque[tuple[int, Callable[[], None]]] = deque()
        self._thread = threading.Thread(target=self._loop, name="brdfedit-worker", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ UI side

    def submit(self, job: Job) -> int:
        """Queue a job (a pending job with the same ``coalesce`` key is replaced).

        Returns
        -------
        int
            The job's sequence number.
        """
        if job.locks is None and self.locks_source is not None:
            job.locks = frozenset(self.locks_source())
        with self._cond:
            self._seq += 1
            job.seq = self._seq
            job.submitted = time.perf_counter()
            if job.coalesce and self._queue and self._queue[-1].coalesce == job.coalesce:
                self._queue[-1] = job
            else:
                self._queue.append(job)
            self._cond.notify()
            return job.seq

    def latest(self) -> Snapshot | None:
        """The newest published snapshot."""
        with self._cond:
            return self._latest

    def take_table(self, after_seq: int) -> tuple[int, Any] | None:
        """The newest table if it is newer than ``after_seq``: ``(table_seq, rgb)``."""
        with self._cond:
            if self._last_rgb is None or self._last_table_seq <= after_seq:
                return None
            return self._last_table_seq, self._last_rgb

    _last_rgb: Any = None
    #: Job of :attr:`_last_rgb`, published before the job's snapshot (see ``_publish``).
    _last_table_seq = 0

    def wait_table(self, after_seq: int, timeout: float) -> None:
        """Block up to ``timeout`` s while a job runs that may bring a table newer than
        ``after_seq`` (the window uses it to show an edit one frame sooner)."""
        deadline = time.perf_counter() + timeout
        with self._cond:
            while self._busy is not None or self._queue:
                if self._last_rgb is not None and self._last_table_seq > after_seq:
                    return
                remaining = deadline - time.perf_counter()
                if remaining <= 0:
                    return
                self._cond.wait(remaining)

    @property
    def original(self) -> tuple[int, Any] | None:
        """``(generation, table)`` of the material as opened, for the A/B view."""
        with self._cond:
            return self._original

    def take_handovers(self, upto_seq: int) -> list[Callable[[], None]]:
        """What jobs up to ``upto_seq`` left for the UI thread (see :meth:`hand_over`),
        in order; the UI thread runs them when it takes the snapshot of ``upto_seq``."""
        with self._cond:
            taken: list[Callable[[], None]] = []
            while self._handovers and self._handovers[0][0] <= upto_seq:
                taken.append(self._handovers.popleft()[1])
            return taken

    @property
    def busy(self) -> bool:
        """Whether a job is running or waiting."""
        with self._cond:
            return self._busy is not None or bool(self._queue)

    @property
    def current_kind(self) -> str:
        """Kind of the running job (empty when idle)."""
        with self._cond:
            return self._busy.kind if self._busy is not None else ""

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until no job is pending or running (for scripts and tests)."""
        deadline = time.perf_counter() + timeout
        with self._cond:
            while self._busy is not None or self._queue:
                remaining = deadline - time.perf_counter()
                if remaining <= 0:
                    return False
                self._cond.wait(remaining)
        return True

    def stop(self) -> None:
        """Finish the running job, drop the rest and end the thread."""
        with self._cond:
            self._stop = True
            self._queue.clear()
            self._cond.notify_all()
        self._thread.join(timeout=10.0)

    # -------------------------------------------------------------- worker side

    def replace_material(self, material: Any) -> None:
        """Make ``material`` the current one (from a job); the next snapshot has its table."""
        self.material = material
        self.generation += 1
        self._need_table = True
        self._path = []
        self._path_key = ""

    def hand_over(self, apply: Callable[[], None]) -> None:
        """From a job: leave ``apply`` (a change of UI state) for the UI thread.

        A job never writes UI state itself; the UI thread runs ``apply`` when it takes
        the snapshot this job publishes (:meth:`take_handovers`). Call it before
        raising, too: a failed job still publishes its snapshot.
        """
        with self._cond:
            seq = self._busy.seq if self._busy is not None else self._seq
            self._handovers.append((seq, apply))

    def set_original(self, table: Any) -> None:
        """From a job: the A/B view's "as opened" table of the current generation."""
        with self._cond:
            self._original = (self.generation, table)

    def invalidate_table(self) -> None:
        """Say the material's table changed (from a job)."""
        self._need_table = True

    def record_path(self, key: str) -> None:
        """Append the current x to the edit path of gesture ``key`` (a new key starts anew)."""
        if self.material is None:
            return
        if key != self._path_key:
            self._path = []
            self._path_key = key
        self._path.append(np.asarray(self.material.x, dtype=np.float64).copy())

    def begin_step(self, key: str) -> None:
        """Start one step of gesture ``key`` (worker thread, from a job).

        The first step remembers the history position; every later step of the same
        gesture goes back there first, so a whole drag is one history entry and each
        value is solved from where the drag began.
        """
        material = self.material
        if material is None:
            return
        if key != self._gesture_key:
            self._gesture_key = key
            self._gesture_base = int(material.history_index)
            self._gesture_generation = self.generation
        elif self._gesture_generation == self.generation:
            if int(material.history_index) != self._gesture_base:
                material.goto(self._gesture_base)

    def end_gesture(self) -> None:
        """Forget the current gesture (an undo, open, … starts afresh)."""
        self._gesture_key = ""

    def newer_pending(self, job: Job) -> bool:
        """Whether a job of the same gesture is waiting behind ``job``."""
        with self._cond:
            return bool(job.coalesce) and any(j.coalesce == job.coalesce for j in self._queue)

    def _loop(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
                job = self._queue.popleft()
                self._busy = job
            if not job.coalesce:
                self.end_gesture()
            extra: dict[str, Any] = {}
            error: str | None = None
            try:
                if job.locks is not None and hasattr(self.material, "locks"):
                    self.material.locks = job.locks  # the one place locks reach the material
                result = job.run(self.material, self)
                if isinstance(result, dict):
                    extra = result
                elif isinstance(result, str):
                    extra = {"message": result}
            except BrdfEditError as exc:
                error = str(exc)
            except Exception as exc:
                error = f"{job.kind} failed: {exc}"
                if self._on_error is not None:
                    self._on_error(job, exc)
                else:
                    traceback.print_exc()
            try:
                self._publish(job, extra, error)
            except Exception as exc:
                # Describing the state failed (a bug, a missing module): say so rather
                # than let the worker thread die and the window wait for it forever.
                log.exception("%s: publishing its result failed", job.kind)
                error = f"{job.kind} failed: {exc}"
                self._set_error_only(job, error)
            if error is None and self.after_job is not None:
                try:
                    self.after_job(self.material)
                except Exception:
                    traceback.print_exc()
            with self._cond:
                self._busy = None
                self._cond.notify_all()

    def _publish(self, job: Job, extra: dict[str, Any], error: str | None) -> None:
        if self.material is None:
            if error is not None:
                self._set_error_only(job, error)
            return
        rgb: Any = None
        recon_ms = float("nan")
        now = time.perf_counter()
        stale = self.newer_pending(job) and now - self._table_time < MAX_PICTURE_AGE_S
        if self._need_table and not stale:
            start = time.perf_counter()
            try:
                rgb = self._table(self.material)  # an array or a display.DisplayTable
            except BrdfEditError as exc:
                error = str(exc)
            recon_ms = (time.perf_counter() - start) * 1000.0
            if rgb is not None:
                self._need_table = False
                self._table_seq = job.seq
                self._table_time = time.perf_counter()
                # The window may show the table now, before the snapshot's description
                # (attributes, gamut) is computed: it is on the slider-to-pixels path.
                with self._cond:
                    if self._original is None or self._original[0] != self.generation:
                        self._original = (self.generation, rgb)
                    self._last_rgb, self._last_table_seq = rgb, job.seq
                    self._cond.notify_all()
        fields_ = self._describe(self.material)
        previous = self._latest
        fields_.update(extra)
        if np.isnan(recon_ms) and previous is not None:
            recon_ms = previous.reconstruct_ms
        if "solve_ms" not in fields_ and previous is not None:
            fields_["solve_ms"] = previous.solve_ms
        snap = Snapshot(
            seq=job.seq,
            generation=self.generation,
            table_seq=self._table_seq,
            rgb=rgb,
            reconstruct_ms=recon_ms,
            path=np.asarray(self._path, dtype=np.float64).reshape(-1, 5),
            error=error,
            **fields_,
        )
        with self._cond:
            self._latest = snap
            self._cond.notify_all()

    def _set_error_only(self, job: Job, error: str) -> None:
        empty = np.full(N_COMPONENTS, np.nan)
        snap = Snapshot(
            seq=job.seq,
            generation=self.generation,
            name="",
            source="",
            x=empty,
            lab=np.full((N_COMPONENTS, 3), np.nan),
            attributes={},
            table_seq=0,
            rgb=None,
            can_undo=False,
            can_redo=False,
            dirty=False,
            message="",
            error=error,
        )
        with self._cond:
            self._latest = snap
