"""What the editor window shows and remembers, in typed parts.

:class:`AppState` is the one object every panel and action receives. Its fields are
grouped by who owns them:

* :class:`ViewState` (``state.view``): how things are shown (drags in progress, the
  A/B view, caches of drawn views, pictures read back);
* :class:`DocumentState` (``state.doc``): the open document beyond the material itself
  (locks, gestures);
* :class:`DialogState` (``state.dialogs``): file dialogs and the modal prompts;
* :class:`Preferences` (``state.prefs``): remembered settings and session options;
* :class:`StartupState`, :class:`Automation`, :class:`FrameStats`: start-up progress,
  ``--screenshot`` and per-frame timing.

Only the UI thread writes any of it: worker jobs return results (or hand over a change,
:meth:`brdfedit.gui.worker.MaterialWorker.hand_over`), and the UI thread applies them
when it takes the snapshot. The exceptions are shared on purpose: :class:`StartProgress`
behind a lock, and :attr:`AppState.display_mode` (see there).

This module imports no panel and no action, so the panels, the actions and the window
can all name :class:`AppState` without an import cycle.
"""

from __future__ import annotations

import enum
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import backend, display
from .apps_state import AppsState
from .library import CollectionView, Thumbnails
from .settings import Autosave, Settings
from .viewport import Viewport
from .worker import MaterialWorker, Snapshot

__all__ = [
    "ABMode",
    "AppState",
    "AutoStage",
    "Automation",
    "BSide",
    "DialogKind",
    "DialogState",
    "DocumentState",
    "FileDialog",
    "FrameStats",
    "GamutKeep",
    "LatencyProbe",
    "Preferences",
    "Prompt",
    "StartProgress",
    "StartupState",
    "ViewState",
]


class ABMode(enum.Enum):
    """How the viewport compares the material with the original (or the reference)."""

    OFF = 0
    TOGGLE = 1
    SPLIT = 2


class BSide(enum.Enum):
    """What the B side of the A/B view shows (see ``app._upload_b``, which decides it)."""

    ORIGINAL = "original"  # the material as opened
    REFERENCE = "reference"  # the Compare panel's second material
    FIT = "fit"  # the fitted model, or its analytic edit (brdfedit.gui.fitted)


class AutoStage(enum.Enum):
    """Where ``--screenshot`` is: waiting for the material, counting frames, written
    (or failed: nothing written, :attr:`Automation.error` says why)."""

    WAITING = "waiting"
    COUNTING = "counting"
    WRITTEN = "written"
    FAILED = "failed"


class DialogKind(enum.Enum):
    """What a file dialog asks for."""

    OPEN = "open"
    SAVE = "save"
    MESH = "mesh"
    ENVIRONMENT = "environment"
    EXPORT = "export"


class Prompt(enum.Enum):
    """The modal prompts of the window; the value is the popup's title."""

    CANNOT_START = "Cannot start"
    REPLACE = "Replace file?"
    UNSAVED = "Unsaved changes"
    RECOVER = "Recover edits?"
    REPLACE_EXPORT = "Replace exported file?"


class GamutKeep(enum.Enum):
    """What bringing a material into the MERL gamut keeps (the gamut panel's choice)."""

    NEAREST = "nearest point"
    ALL = "all attributes"
    CHOSEN = "chosen attributes"


@dataclass
class FileDialog:
    """An open file dialog: a native one (``native``) or the in-app path prompt.

    Attributes
    ----------
    kind
        What the path is for.
    export
        With :attr:`DialogKind.EXPORT`: the export's key (``brdfedit.gui.fitted``).
    native
        The portable-file-dialogs object, ``None`` for the in-app prompt.
    path
        The in-app prompt's text.
    """

    kind: DialogKind
    native: Any = None
    path: str = ""
    export: str = ""


@dataclass
class LatencyProbe:
    """Slider-to-pixels timing: from a value change to the first frame showing it.

    Attributes
    ----------
    start
        ``perf_counter`` at the slider change.
    seq
        The worker job submitted for it.
    results_ms
        Measured latencies.
    """

    start: float = 0.0
    seq: int = 0
    armed: bool = False
    pending_frame: bool = False
    results_ms: list[float] = field(default_factory=list)
    #: The frame parts (see ``FrameStats.parts``) of each measured frame.
    parts_ms: list[dict[str, float]] = field(default_factory=list)


@dataclass
class ViewState:
    """How the material is shown: drags in progress, the A/B view, drawn views' caches."""

    slider_values: dict[str, float] = field(default_factory=dict)
    #: Per attribute, the uncertainty band last drawn on its slider: the interval
    #: (low, high, normalised) and its screen x (left, right).
    interval_bands: dict[str, tuple[float, float, float, float]] = field(default_factory=dict)
    active_attr: str | None = None
    colour_active: str | None = None
    colour_value: float = 0.0
    ab_mode: ABMode = ABMode.OFF
    show_original: bool = False
    split: float = 0.5
    #: ``(BSide, version)`` of the table the viewport has as its B picture.
    b_key: tuple[BSide, Any] | None = None
    fit_view: Any = None  # fitted.FitView: the fitted-model view and exports
    uploaded_table_seq: int = 0
    last_pixels_change: float = 0.0
    space_cache: dict[str, Any] = field(default_factory=dict)
    library_filter: str = ""
    #: The Library's "My materials" search, and the panel's screen rectangle
    #: (x0, y0, x1, y1) last frame: a drop inside it adds to the collection.
    collection_filter: str = ""
    #: The Library's list: 0 presets, 1 "My materials".
    library_tab: int = 0
    library_rect: tuple[float, float, float, float] | None = None
    #: An edit was submitted this frame: wait briefly for its table before rendering.
    awaiting_edit: bool = False
    #: Scripts and tests ask for the viewport's picture; the UI thread reads it.
    picture_request: bool = False
    picture: NDArray[np.uint8] | None = None


@dataclass
class DocumentState:
    """The open document beyond the material the worker owns."""

    locks: set[str] = field(default_factory=set)
    #: How a slider edit moves the other attributes: "free" or "still" (keep the others).
    others: str = "free"
    #: Whether an attribute edit keeps the albedo's a*, b* (else the colour follows L).
    keep_colour: bool = True
    gesture: int = 0
    new_gesture: bool = True
    last_targets: dict[str, float] = field(default_factory=dict)
    #: The value of the attribute being edited when its gesture began.
    edit_start: dict[str, float] = field(default_factory=dict)
    gamut_keep_mode: GamutKeep | None = None
    gamut_keep: set[str] = field(default_factory=set)
    #: The last "Bring into the MERL gamut": (history index it made, its full report).
    gamut_report: tuple[int, str] | None = None


@dataclass
class DialogState:
    """File dialogs and modal prompts (each prompt is open while its field is set)."""

    dialog: FileDialog | None = None
    confirm_overwrite: str | None = None
    #: ``(export key, path)`` of an export waiting for leave to replace a file
    #: (``brdfedit.gui.fitted``).
    confirm_export: tuple[str, str] | None = None
    quit_prompt: bool = False
    after_save: str | None = None  # actions.QUIT, or a source to open once saved
    pending_open: str | None = None
    recover: Autosave | None = None
    dropped: list[str] = field(default_factory=list)


@dataclass
class Preferences:
    """Remembered settings and this session's options."""

    settings: Settings = field(default_factory=Settings.load)
    native_dialogs: bool = True
    autosave_enabled: bool = True
    remember: bool = True


class StartProgress:
    """How far start-up is: reported by the start job, read by the loading screen.

    The one value both threads share, so it sits behind a lock of its own.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._stage = "starting"
        self._fraction = 0.0

    def report(self, stage: str, fraction: float | None = None) -> None:
        """Set the stage (any thread); ``fraction`` in [0, 1] of it, if known."""
        with self._lock:
            self._stage = stage
            if fraction is not None:
                self._fraction = float(fraction)

    def read(self) -> tuple[str, float]:
        """``(stage, fraction)``."""
        with self._lock:
            return self._stage, self._fraction


@dataclass
class StartupState:
    """Start-up (the loading screen); ``loading`` ends when the start job's result is
    applied."""

    loading: bool = True
    error: str | None = None
    progress: StartProgress = field(default_factory=StartProgress)


@dataclass
class Automation:
    """``--screenshot`` and queued screenshots."""

    screenshot_requests: list[tuple[str, str]] = field(default_factory=list)
    screenshot: str | None = None
    #: ``--force``: the screenshot may replace an existing file.
    force: bool = False
    #: Files the command reads (its material), which the screenshot never replaces.
    inputs: tuple[str, ...] = ()
    frames: int = 0
    frames_left: int = 0
    stage: AutoStage = AutoStage.WAITING
    deadline: float = 0.0
    timeout_s: float = 0.0
    #: The frame's pixels are to be written after this frame is rendered.
    shot_due: bool = False
    #: Why the screenshot was not written (one line), for the command's stderr.
    error: str | None = None
    #: The error is the material not loading within :attr:`timeout_s`.
    timed_out: bool = False


@dataclass
class FrameStats:
    """Per-frame timing."""

    ms: float = 0.0
    last: float = field(default_factory=time.perf_counter)
    count: int = 0
    #: Milliseconds of the last frame spent per part (panels by title, "viewport
    #: update", "late update"); the rest of :attr:`ms` is ImGui and GL.
    parts: dict[str, float] = field(default_factory=dict)
    render_start: float = 0.0
    swap_end: float = 0.0
    latency: LatencyProbe = field(default_factory=LatencyProbe)


@dataclass
class AppState:
    """Everything the editor window shows and remembers (see the module docstring).

    The material itself is owned by :attr:`worker`; :attr:`snap` is the newest view of it.
    """

    view: ViewState = field(default_factory=ViewState)
    doc: DocumentState = field(default_factory=DocumentState)
    dialogs: DialogState = field(default_factory=DialogState)
    prefs: Preferences = field(default_factory=Preferences)
    startup: StartupState = field(default_factory=StartupState)
    auto: Automation = field(default_factory=Automation)
    frame: FrameStats = field(default_factory=FrameStats)
    # the paper's applications (contours, compare, sweep, similar, analysis)
    apps: AppsState = field(default_factory=AppsState)
    # app-wide: the worker, the GL objects, the status bar
    initial_source: str | None = None
    worker: MaterialWorker | None = None
    snap: Snapshot | None = None
    core: backend.CoreModels | None = None
    ctx: Any = None
    viewport: Viewport | None = None
    thumbnails: Thumbnails | None = None
    #: The Library's view of the user's collection (made on first show).
    collection: CollectionView | None = None
    #: The display reconstruction path, shared with the worker: the UI thread decides it
    #: once (``display.choose``) and the worker's table function reuses its buffers.
    display_mode: display.DisplayMode = field(default_factory=display.DisplayMode)
    keep_alive: list[Any] = field(default_factory=list)
    status: str = ""
    status_time: float = 0.0
    error: str | None = None
    last_error_seq: int = 0
    exit_code: int = 0
    panel_errors: list[str] = field(default_factory=list)
    gl_renderer: str = ""

    # ------------------------------------------------------------------ helpers

    @property
    def settings(self) -> Settings:
        """The remembered settings (``prefs.settings``)."""
        return self.prefs.settings

    def say(self, message: str) -> None:
        """Show ``message`` in the status bar."""
        self.status = message
        self.status_time = time.perf_counter()

    @property
    def ready(self) -> bool:
        """Whether a material is open and shown."""
        return self.snap is not None and not self.startup.loading and self.snap.generation > 0

    @property
    def saved_path(self) -> str | None:
        """The file the shown material was last saved to (the material's own record,
        :attr:`Snapshot.saved_path`), if any."""
        return self.snap.saved_path if self.snap is not None else None

    def source_file(self) -> str | None:
        """What the shown material was opened from (a path or a preset name), if any:
        an input that no save or export may replace."""
        source = getattr(self.snap, "source", None) if self.snap is not None else None
        return source if isinstance(source, str) else None

    def prompts(self) -> list[Prompt]:
        """The modal prompts the state asks for, in the order they are drawn."""
        dialogs = self.dialogs
        wanted = {
            Prompt.CANNOT_START: self.startup.error is not None,
            Prompt.REPLACE: dialogs.confirm_overwrite is not None,
            Prompt.UNSAVED: dialogs.quit_prompt or dialogs.pending_open is not None,
            Prompt.RECOVER: dialogs.recover is not None and self.ready,
            Prompt.REPLACE_EXPORT: dialogs.confirm_export is not None,
        }
        return [prompt for prompt, shown in wanted.items() if shown]

    def edit_halfspaces(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(A, b)`` of the hull edits move in (``A·x ≤ b``): the material's edit hull
        (:attr:`Snapshot.edit_hull`, the MERL hull plus its own point when it lies
        outside), else the MERL hull.

        Raises
        ------
        RuntimeError
            Before the control space is loaded.
        """
        hull = self.snap.edit_hull if self.snap is not None else None
        if hull is not None:
            return hull.A, hull.b
        if self.core is None:
            raise RuntimeError("the control space is not loaded")
        return self.core.A, self.core.b

    def value(self, key: str) -> float:
        """The displayed value of an attribute (the dragged value while dragging)."""
        view = self.view
        if view.active_attr == key and key in view.slider_values:
            return view.slider_values[key]
        if self.snap is not None and key in self.snap.attributes:
            return self.snap.attributes[key]
        return 0.0
