"""The editor window: state, docking layout, callbacks and the run loop.

One :class:`AppState` holds everything the window shows; one function per panel in
:mod:`brdfedit.gui.panels` draws it. The docking layout is declared as data
(:data:`SPLITS`, :data:`PANELS`) and hello_imgui remembers the user's arrangement in the
config folder. The material lives on a worker thread (:mod:`brdfedit.gui.worker`);
the GL context is hello_imgui's, which moderngl attaches to after start-up.
"""

from __future__ import annotations

import os
import queue
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import actions, apps_panels, backend, display, fitted, panels
from .glstate import egl_released
from .library import Thumbnails
from .settings import Settings, layout_ini_path
from .viewport import Viewport
from .worker import MaterialWorker, Snapshot

__all__ = [
    "PANELS",
    "SPLITS",
    "AppState",
    "LatencyProbe",
    "PanelSpec",
    "SplitSpec",
    "build_runner",
    "run",
]

WINDOW_TITLE = "brdfedit"
#: Longest a frame waits for the worker's answer to an edit, seconds. An answer that
#: misses it shows a whole frame later (on llvmpipe a frame takes 100-200 ms), so the
#: wait covers a solve plus a CPU reconstruction on a busy two-core machine.
WAIT_FOR_EDIT_S = 0.1
DEFAULT_WINDOW_SIZE = (1600, 1000)


@dataclass(frozen=True)
class SplitSpec:
    """One split of the docking layout: ``new`` is carved out of ``parent``."""

    parent: str
    new: str
    direction: str  # "left", "right", "up", "down"
    ratio: float


@dataclass(frozen=True)
class PanelSpec:
    """One dockable panel: its title, where it docks and the function drawing it."""

    title: str
    dock: str
    draw: Callable[[AppState], None]
    visible: bool = True  # shown at the first start (the View menu shows the others)


#: The default arrangement of the dock spaces (hello_imgui's main space is ``MainDockSpace``).
SPLITS: tuple[SplitSpec, ...] = (
    SplitSpec("MainDockSpace", "LeftSpace", "left", 0.24),
    SplitSpec("LeftSpace", "LeftBottomSpace", "down", 0.28),
    SplitSpec("MainDockSpace", "RightSpace", "right", 0.36),
    SplitSpec("RightSpace", "RightBottomSpace", "down", 0.22),
    SplitSpec("MainDockSpace", "BottomSpace", "down", 0.30),
)

#: The panels, in the order they appear in the View menu.
PANELS: tuple[PanelSpec, ...] = (
    PanelSpec("Viewport", "MainDockSpace", panels.viewport_panel),
    PanelSpec("Attributes", "LeftSpace", panels.attributes_panel),
    PanelSpec("Colour", "LeftBottomSpace", panels.colour_panel),
    PanelSpec("Analytic model", "LeftBottomSpace", fitted.analytic_panel),
    PanelSpec("Space", "RightSpace", panels.space_panel),
    PanelSpec("History", "RightBottomSpace", panels.history_panel),
    PanelSpec("Library", "BottomSpace", panels.library_panel),
    PanelSpec("Compare", "BottomSpace", apps_panels.compare_panel),
    PanelSpec("Sweep", "BottomSpace", apps_panels.sweep_panel),
    PanelSpec("Similar", "RightBottomSpace", apps_panels.similar_panel),
    PanelSpec("Analysis", "MainDockSpace", apps_panels.analysis_panel, visible=False),
)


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
    #: The frame parts (see ``AppState.frame_parts``) of each measured frame.
    parts_ms: list[dict[str, float]] = field(default_factory=list)


@dataclass
class AppState:
    """Everything the editor window shows and remembers.

    The material itself is owned by :attr:`worker`; :attr:`snap` is the newest view of it.
    """

    settings: Settings = field(default_factory=Settings.load)
    initial_source: str | None = None
    worker: MaterialWorker | None = None
    snap: Snapshot | None = None
    core: backend.CoreModels | None = None
    ctx: Any = None
    viewport: Viewport | None = None
    thumbnails: Thumbnails | None = None
    # start-up
    loading: bool = True
    load_stage: str = "starting"
    load_fraction: float = 0.0
    load_error: str | None = None
    # attribute editing
    slider_values: dict[str, float] = field(default_factory=dict)
    active_attr: str | None = None
    gesture: int = 0
    last_targets: dict[str, float] = field(default_factory=dict)
    locks: set[str] = field(default_factory=set)
    new_gesture: bool = True
    # bringing a material into the MERL gamut (gamut_ui)
    gamut_keep_mode: str = ""
    gamut_keep: set[str] = field(default_factory=set)
    # colour
    colour_active: str | None = None
    colour_value: float = 0.0
    # viewport
    ab_mode: int = 0  # 0 off, 1 toggle, 2 split
    show_original: bool = False
    split: float = 0.5
    original_generation: int = -1
    fit_view: Any = None  # fitted.FitView: the fitted-model view and exports
    uploaded_table_seq: int = 0
    last_pixels_change: float = 0.0
    # space view
    space_cache: dict[str, Any] = field(default_factory=dict)
    # library
    library_filter: str = ""
    # files and dialogs
    saved_path: str | None = None
    dialog: dict[str, Any] | None = None
    confirm_overwrite: str | None = None
    quit_prompt: bool = False
    after_save: str | None = None  # actions.QUIT, or a source to open once saved
    pending_open: str | None = None
    recover: Any = None
    dropped: list[str] = field(default_factory=list)
    #: What worker jobs leave for the UI thread to apply (see ``actions.apply_ui_calls``).
    ui_calls: queue.SimpleQueue[Callable[[], None]] = field(default_factory=queue.SimpleQueue)
    keep_alive: list[Any] = field(default_factory=list)
    # frame, status and automation
    frame_ms: float = 0.0
    last_frame: float = field(default_factory=time.perf_counter)
    frame_count: int = 0
    status: str = ""
    status_time: float = 0.0
    error: str | None = None
    last_error_seq: int = 0
    screenshot_requests: list[tuple[str, str]] = field(default_factory=list)
    auto_screenshot: str | None = None
    auto_frames: int = 0
    auto_frames_left: int = 0
    auto_stage: str = "waiting"  # waiting → counting → written
    auto_deadline: float = 0.0
    exit_code: int = 0
    latency: LatencyProbe = field(default_factory=LatencyProbe)
    panel_errors: list[str] = field(default_factory=list)
    gl_renderer: str = ""
    display_mode: display.DisplayMode = field(default_factory=display.DisplayMode)
    #: Milliseconds of the last frame spent per part (panels by title, "viewport
    #: update", "late update"); the rest of :attr:`frame_ms` is ImGui and GL.
    frame_parts: dict[str, float] = field(default_factory=dict)
    render_start: float = 0.0
    swap_end: float = 0.0
    awaiting_edit: bool = False
    picture_request: bool = False
    picture: NDArray[np.uint8] | None = None
    native_dialogs: bool = True
    autosave_enabled: bool = True
    remember: bool = True
    # the paper's applications (contours, compare, sweep, similar, analysis)
    apps: apps_panels.AppsState = field(default_factory=apps_panels.AppsState)

    # ------------------------------------------------------------------ helpers

    def say(self, message: str) -> None:
        """Show ``message`` in the status bar."""
        self.status = message
        self.status_time = time.perf_counter()

    @property
    def ready(self) -> bool:
        """Whether a material is open and shown."""
        return self.snap is not None and not self.loading and self.snap.generation > 0

    def value(self, key: str) -> float:
        """The displayed value of an attribute (the dragged value while dragging)."""
        if self.active_attr == key and key in self.slider_values:
            return self.slider_values[key]
        if self.snap is not None and key in self.snap.attributes:
            return self.snap.attributes[key]
        return 0.0


# ---------------------------------------------------------------------- per frame


def _pick_up_snapshot(state: AppState) -> None:
    worker = state.worker
    if worker is None:
        return
    snap = worker.latest()
    if snap is None or snap is state.snap:
        return
    if snap.error and snap.seq > state.last_error_seq:
        state.last_error_seq = snap.seq
        state.error = snap.error
        state.say(snap.error)
    elif snap.message and (state.snap is None or snap.seq != state.snap.seq):
        state.say(snap.message)
    first = state.snap is None or state.snap.generation != snap.generation
    state.snap = snap
    if first and snap.generation > 0:
        state.space_cache.clear()
    if snap.generation > 0:
        actions.after_snapshot(state)


def _upload_table(state: AppState) -> None:
    worker, viewport = state.worker, state.viewport
    if worker is None or viewport is None:
        return
    taken = worker.take_table(state.uploaded_table_seq)
    if taken is not None:
        seq, rgb = taken
        if isinstance(rgb, display.DisplayTable) and not state.display_mode.chosen:
            display.choose(state.ctx, rgb, state.display_mode)  # once, at start-up
        viewport.set_material(rgb, seq)
        state.uploaded_table_seq = seq
    original = state.apps.reference_table() or worker.original  # the A/B view's B
    if original is not None and original[0] != state.original_generation:
        state.original_generation = original[0]
        viewport.set_original(original[1])


def _pixels_changed(state: AppState) -> None:
    state.last_pixels_change = time.perf_counter()
    probe = state.latency
    if probe.armed and state.viewport is not None:
        if state.viewport.displayed_version >= probe.seq:
            probe.pending_frame = True


def _frame(state: AppState) -> None:
    now = time.perf_counter()
    state.frame_ms = (now - state.last_frame) * 1000.0
    state.last_frame = now
    state.frame_count += 1
    _pick_up_snapshot(state)
    _upload_table(state)
    fitted.update(state)
    if state.viewport is not None and state.ready:
        start = time.perf_counter()
        if state.viewport.update(ab=state.ab_mode != 0):
            _pixels_changed(state)
        state.frame_parts["viewport update"] = (time.perf_counter() - start) * 1000.0
    if state.picture_request and state.viewport is not None:
        # GL belongs to this thread: scripts and tests (whose code may run elsewhere)
        # ask for the picture here.
        state.picture = state.viewport.read_display()
        state.picture_request = False
    apps_panels.frame(state)
    actions.poll_dialogs(state)
    actions.handle_shortcuts(state)
    actions.handle_drops(state)
    panels.modals(state)
    fitted.modals(state)
    _automation(state)


def _late_update(state: AppState) -> None:
    """After the panels, before ImGui renders: show an edit made in this very frame.

    The viewport's image was recorded by texture name, and its pixels are read when
    ImGui renders, so a table that arrives now still reaches this frame. The wait for
    the worker is bounded, so the window stays responsive.
    """
    worker, viewport = state.worker, state.viewport
    if not state.awaiting_edit or worker is None or viewport is None or not state.ready:
        state.render_start = time.perf_counter()
        return
    state.awaiting_edit = False
    start = time.perf_counter()
    try:
        _show_edit_now(state, worker, viewport)
    finally:
        state.render_start = time.perf_counter()
        state.frame_parts["late update"] = (state.render_start - start) * 1000.0


def _show_edit_now(state: AppState, worker: MaterialWorker, viewport: Viewport) -> None:
    worker.wait_table(state.uploaded_table_seq, WAIT_FOR_EDIT_S)
    _pick_up_snapshot(state)
    _upload_table(state)
    if viewport.refresh_shown():
        _pixels_changed(state)


def _automation(state: AppState) -> None:
    """``--screenshot``: count frames once the material is shown, then write and exit."""
    from imgui_bundle import hello_imgui

    if state.auto_screenshot is None:
        return
    if state.auto_stage == "waiting":
        if state.ready and state.uploaded_table_seq > 0:
            state.auto_stage = "counting"
            state.auto_frames_left = state.auto_frames
        elif state.load_error is not None or time.perf_counter() > state.auto_deadline:
            # Not ready in time (or failed): still write what the window shows.
            state.exit_code = 1
            state.auto_frames_left = 0
            state.auto_stage = "counting"
    if state.auto_stage == "counting":
        if state.auto_frames_left > 0:
            state.auto_frames_left -= 1
        else:
            state.screenshot_requests.append((state.auto_screenshot, "window"))
            state.auto_stage = "written"
    elif state.auto_stage == "written" and not state.screenshot_requests:
        hello_imgui.get_runner_params().app_shall_exit = True


def _after_render(state: AppState) -> None:
    """Read back the finished frame for screenshots and latency (before the swap)."""
    now = time.perf_counter()
    if state.render_start:
        state.frame_parts["imgui render"] = (now - state.render_start) * 1000.0
    if state.swap_end:
        # From the previous frame's swap to this frame's first callback: swap, events,
        # ImGui's new frame and layout (hello_imgui's own work).
        state.frame_parts["swap and new frame"] = (state.last_frame - state.swap_end) * 1000.0
    probe = state.latency
    if probe.pending_frame:
        probe.results_ms.append((time.perf_counter() - probe.start) * 1000.0)
        probe.parts_ms.append(dict(state.frame_parts))
        probe.pending_frame = False
        probe.armed = False
    state.frame_parts = {}
    state.swap_end = time.perf_counter()
    if state.screenshot_requests and state.ctx is not None:
        requests, state.screenshot_requests = state.screenshot_requests, []
        for path, kind in requests:
            actions.write_screenshot(state, path, kind)


# ---------------------------------------------------------------------- runner


def _post_init(state: AppState) -> None:
    state.ctx = backend.attach_context()
    state.gl_renderer = backend.describe_context(state.ctx)
    state.viewport = Viewport(state.ctx, (640, 640))
    if state.viewport.error:
        state.say(state.viewport.error)
    state.thumbnails = Thumbnails(state.ctx)
    actions.apply_view_settings(state)
    actions.install_drop_callback(state)
    actions.start(state)


def _before_exit(state: AppState) -> None:
    actions.shutdown(state)
    if state.apps.tasks is not None:
        state.apps.tasks.stop()
    if state.thumbnails is not None:
        state.thumbnails.stop()


def _guarded(state: AppState, title: str, draw: Callable[[AppState], None]) -> None:
    """Draw a panel; a bug in one panel is reported, not fatal (ImGui recovers its stacks)."""
    start = time.perf_counter()
    try:
        draw(state)
    except Exception as exc:
        if len(state.panel_errors) < 20:
            traceback.print_exc()
            state.panel_errors.append(f"{title}: {exc!r}")
        state.say(f"internal error in the {title} panel: {exc}")
    finally:
        state.frame_parts[title] = (time.perf_counter() - start) * 1000.0


def _direction(name: str) -> Any:
    from imgui_bundle import imgui

    return {
        "left": imgui.Dir.left,
        "right": imgui.Dir.right,
        "up": imgui.Dir.up,
        "down": imgui.Dir.down,
    }[name]


def build_runner(state: AppState, *, ini: bool = True) -> tuple[Any, Any]:
    """The hello_imgui runner parameters and immapp add-ons of the editor.

    Parameters
    ----------
    state
        The state the callbacks draw.
    ini
        Remember layout and window geometry in the config folder (off for tests).
    """
    from imgui_bundle import hello_imgui, immapp

    params = hello_imgui.RunnerParams()
    params.app_window_params.window_title = WINDOW_TITLE
    params.app_window_params.window_geometry.size = DEFAULT_WINDOW_SIZE
    params.app_window_params.restore_previous_geometry = ini
    params.imgui_window_params.default_imgui_window_type = (
        hello_imgui.DefaultImGuiWindowType.provide_full_screen_dock_space
    )
    params.imgui_window_params.enable_viewports = False
    params.imgui_window_params.show_menu_bar = True
    params.imgui_window_params.show_menu_app = False
    params.imgui_window_params.show_menu_view = False  # drawn after File and Edit
    params.imgui_window_params.show_status_bar = True
    params.imgui_window_params.show_status_fps = False
    params.imgui_window_params.remember_status_bar_settings = False
    params.fps_idling.enable_idling = False  # progressive refinement needs frames
    if ini:
        params.ini_folder_type = hello_imgui.IniFolderType.absolute_path
        params.ini_filename = str(layout_ini_path())
    else:
        params.ini_disable = True

    splits = []
    for spec in SPLITS:
        split = hello_imgui.DockingSplit(spec.parent, spec.new, _direction(spec.direction))
        split.ratio = spec.ratio
        splits.append(split)
    params.docking_params.docking_splits = splits
    windows = []
    for panel in PANELS:

        def draw(panel: PanelSpec = panel) -> None:
            if not state.loading:
                _guarded(state, panel.title, panel.draw)

        window = hello_imgui.DockableWindow(panel.title, panel.dock, draw)
        window.can_be_closed = panel.title != "Viewport"
        window.is_visible = panel.visible
        windows.append(window)
    params.docking_params.dockable_windows = windows

    callbacks = params.callbacks
    callbacks.post_init = lambda: _post_init(state)
    callbacks.show_gui = lambda: _frame(state)
    callbacks.show_menus = lambda: panels.menus(state)
    callbacks.show_status = lambda: panels.status_bar(state)
    callbacks.before_imgui_render = lambda: _late_update(state)
    callbacks.before_swap = lambda: _after_render(state)
    callbacks.before_exit = lambda: _before_exit(state)
    callbacks.confirm_exit = lambda: actions.confirm_exit(state)
    callbacks.setup_imgui_style = panels.setup_style

    addons = immapp.AddOnsParams()
    addons.with_implot = True
    return params, addons


def run(
    source: str | None = None,
    *,
    screenshot: str | os.PathLike[str] | None = None,
    frames: int = 3,
    timeout_s: float = 600.0,
    remember: bool = True,
) -> int:
    """Open the editor window; returns the exit status.

    Parameters
    ----------
    source
        A MERL file or preset name to open (default: the last one, or a default preset).
    screenshot
        Write a PNG of the whole window after ``frames`` frames with the material shown,
        then exit.
    frames
        Frames to render (after the material is shown) before the screenshot.
    timeout_s
        With ``screenshot``: give up waiting for the material after this long.
    remember
        Use and update the saved layout, preferences and autosave.
    """
    from imgui_bundle import immapp

    state = AppState(initial_source=source)
    if not remember:
        state.settings = Settings()
        state.autosave_enabled = False
    if screenshot is not None:
        state.auto_screenshot = os.fspath(Path(screenshot).resolve())
        state.auto_frames = max(int(frames), 1)
        state.auto_deadline = time.perf_counter() + timeout_s
        state.autosave_enabled = False
    state.remember = remember
    params, addons = build_runner(state, ini=remember and screenshot is None)
    with egl_released():
        immapp.run(params, addons)
    return state.exit_code
