"""The editor window: state, docking layout, callbacks and the run loop.

One :class:`~brdfedit.gui.state.AppState` holds everything the window shows; one function
per panel in :mod:`brdfedit.gui.panels` draws it. The docking layout is declared as data
(:data:`SPLITS`, :data:`PANELS`) and hello_imgui remembers the user's arrangement in the
config folder. The material lives on a worker thread (:mod:`brdfedit.gui.worker`);
the GL context is hello_imgui's, which moderngl attaches to after start-up.
"""

from __future__ import annotations

import logging
import os
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import fileio
from ..errors import BrdfEditError, InputError
from . import actions, apps_panels, backend, display, fitted, panels
from .glstate import egl_released
from .library import Thumbnails
from .settings import Settings, layout_ini_path
from .state import ABMode, AppState, AutoStage, BSide, Preferences
from .viewport import Viewport
from .worker import MaterialWorker

__all__ = [
    "PANELS",
    "SPLITS",
    "PanelSpec",
    "ScreenshotTimeoutError",
    "SplitSpec",
    "build_runner",
    "run",
]

log = logging.getLogger(__name__)

WINDOW_TITLE = "brdfedit"
#: Panel errors kept (and printed) per run: one bug repeats every frame.
MAX_PANEL_ERRORS = 20
#: Longest a frame waits for the worker's answer to an edit, seconds. An answer that
#: misses it shows a whole frame later (on llvmpipe a frame takes 100-200 ms), so the
#: wait covers a solve plus a CPU reconstruction on a busy two-core machine.
WAIT_FOR_EDIT_S = 0.1
DEFAULT_WINDOW_SIZE = (1600, 1000)


class ScreenshotTimeoutError(RuntimeError):
    """``--screenshot``: the material was not shown within the timeout (no file written).

    Not a :class:`~brdfedit.errors.BrdfEditError`: the input is not at fault, so the
    command gives its own exit status for it.
    """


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
        state.view.space_cache.clear()
    if snap.generation > 0:
        actions.after_snapshot(state)
    else:
        actions.apply_ui_calls(state)  # a failed start still hands its result over


def _upload_table(state: AppState) -> None:
    worker, viewport = state.worker, state.viewport
    if worker is None or viewport is None:
        return
    taken = worker.take_table(state.view.uploaded_table_seq)
    if taken is not None:
        seq, rgb = taken
        if isinstance(rgb, display.DisplayTable) and not state.display_mode.chosen:
            display.choose(state.ctx, rgb, state.display_mode)  # once, at start-up
        viewport.set_material(rgb, seq)
        state.view.uploaded_table_seq = seq


def _b_picture(state: AppState, worker: MaterialWorker) -> tuple[tuple[BSide, Any], Any] | None:
    """``((side, version), table)`` the A/B view's B shows: the fitted view's picture
    while it has one, else the Compare panel's material, else the material as opened."""
    fit = fitted.b_picture(state)
    if fit is not None:
        return (BSide.FIT, fit[0]), fit[1]
    reference = state.apps.reference_table()
    if reference is not None:
        return (BSide.REFERENCE, reference[0]), reference[1]
    original = worker.original
    if original is not None:
        return (BSide.ORIGINAL, original[0]), original[1]
    return None


def _upload_b(state: AppState) -> None:
    """The one place that gives the viewport its B picture, once each time it changes."""
    worker, viewport = state.worker, state.viewport
    if worker is None or viewport is None:
        return
    chosen = _b_picture(state, worker)
    if chosen is not None and chosen[0] != state.view.b_key:
        state.view.b_key = chosen[0]
        viewport.set_original(chosen[1])


def _pixels_changed(state: AppState) -> None:
    state.view.last_pixels_change = time.perf_counter()
    probe = state.frame.latency
    if probe.armed and state.viewport is not None:
        if state.viewport.displayed_version >= probe.seq:
            probe.pending_frame = True


def _frame(state: AppState) -> None:
    now = time.perf_counter()
    state.frame.ms = (now - state.frame.last) * 1000.0
    state.frame.last = now
    state.frame.count += 1
    _pick_up_snapshot(state)
    _upload_table(state)
    fitted.update(state)
    _upload_b(state)
    if state.viewport is not None and state.ready:
        start = time.perf_counter()
        if state.viewport.update(ab=state.view.ab_mode is not ABMode.OFF):
            _pixels_changed(state)
        state.frame.parts["viewport update"] = (time.perf_counter() - start) * 1000.0
    if state.view.picture_request and state.viewport is not None:
        # GL belongs to this thread: scripts and tests (whose code may run elsewhere)
        # ask for the picture here.
        state.view.picture = state.viewport.read_display()
        state.view.picture_request = False
    apps_panels.frame(state)
    actions.poll_dialogs(state)
    actions.handle_shortcuts(state)
    actions.handle_drops(state)
    panels.modals(state)
    _automation(state)


def _late_update(state: AppState) -> None:
    """After the panels, before ImGui renders: show an edit made in this very frame.

    The viewport's image was recorded by texture name, and its pixels are read when
    ImGui renders, so a table that arrives now still reaches this frame. The wait for
    the worker is bounded, so the window stays responsive.
    """
    worker, viewport = state.worker, state.viewport
    if not state.view.awaiting_edit or worker is None or viewport is None or not state.ready:
        state.frame.render_start = time.perf_counter()
        return
    state.view.awaiting_edit = False
    start = time.perf_counter()
    try:
        _show_edit_now(state, worker, viewport)
    finally:
        state.frame.render_start = time.perf_counter()
        state.frame.parts["late update"] = (state.frame.render_start - start) * 1000.0


def _show_edit_now(state: AppState, worker: MaterialWorker, viewport: Viewport) -> None:
    worker.wait_table(state.view.uploaded_table_seq, WAIT_FOR_EDIT_S)
    _pick_up_snapshot(state)
    _upload_table(state)
    if viewport.refresh_shown():
        _pixels_changed(state)


def _automation(state: AppState) -> None:
    """``--screenshot``: count frames once the material is shown, then write and exit.

    A start that fails (the material cannot be opened, the control space cannot be
    loaded) or a material not shown within the timeout ends the run with
    :attr:`~brdfedit.gui.state.Automation.error` set and no file written: a picture of
    a failed window is not the screenshot that was asked for.
    """
    from imgui_bundle import hello_imgui

    auto = state.auto
    if auto.screenshot is None:
        return
    if auto.stage is AutoStage.WAITING:
        snap = state.snap
        if snap is not None and snap.error is not None and state.startup.error is None:
            # The start opened the material but could not show it (its description
            # failed, e.g. colour-science missing): the window holds no material.
            _automation_failed(state, f"--screenshot {auto.screenshot}: not written: {snap.error}")
            return
        if state.ready and state.view.uploaded_table_seq > 0:
            auto.stage = AutoStage.COUNTING
            auto.frames_left = auto.frames
        elif state.startup.error is not None:
            _automation_failed(state, state.startup.error)
            return  # the window closes on the next frame
        elif time.perf_counter() > auto.deadline:
            auto.timed_out = True
            _automation_failed(
                state,
                f"--screenshot {auto.screenshot}: not written: the material did not finish "
                f"loading within --timeout {auto.timeout_s:g} s",
            )
            return
    if auto.stage is AutoStage.COUNTING:
        if auto.frames_left > 0:
            auto.frames_left -= 1
        else:
            auto.shot_due = True
            auto.stage = AutoStage.WRITTEN
    elif auto.stage in (AutoStage.WRITTEN, AutoStage.FAILED) and not auto.shot_due:
        hello_imgui.get_runner_params().app_shall_exit = True


def _automation_failed(state: AppState, error: str) -> None:
    # One line for stderr, whatever the worker's message held.
    state.auto.error = " ".join(error.split()) or "the editor could not start"
    state.auto.stage = AutoStage.FAILED
    log.info("--screenshot not written: %s", state.auto.error)


def _write_automation_shot(state: AppState) -> None:
    """Write ``--screenshot``'s PNG of the finished frame through the one file writer
    (atomic; the overwrite rule and the command's inputs checked again, in case
    something appeared there while the window ran)."""
    from PIL import Image

    auto = state.auto
    auto.shot_due = False
    if auto.screenshot is None:
        return
    pixels = actions._window_pixels(state)
    inputs = list(auto.inputs)
    opened = state.source_file()
    if opened is not None and os.path.isfile(opened):
        inputs.append(os.path.abspath(opened))  # whatever the start picked, never replaced

    def writer(tmp: Path) -> None:
        Image.fromarray(pixels).save(tmp, format="PNG")

    try:
        fileio.write_file(auto.screenshot, writer, auto.force, inputs=inputs, option="--screenshot")
    except (OSError, BrdfEditError) as exc:
        _automation_failed(state, str(exc))
        return
    state.say(f"wrote {auto.screenshot}")


def _after_render(state: AppState) -> None:
    """Read back the finished frame for screenshots and latency (before the swap)."""
    now = time.perf_counter()
    if state.frame.render_start:
        state.frame.parts["imgui render"] = (now - state.frame.render_start) * 1000.0
    if state.frame.swap_end:
        # From the previous frame's swap to this frame's first callback: swap, events,
        # ImGui's new frame and layout (hello_imgui's own work).
        state.frame.parts["swap and new frame"] = (state.frame.last - state.frame.swap_end) * 1000.0
    probe = state.frame.latency
    if probe.pending_frame:
        probe.results_ms.append((time.perf_counter() - probe.start) * 1000.0)
        probe.parts_ms.append(dict(state.frame.parts))
        probe.pending_frame = False
        probe.armed = False
    state.frame.parts = {}
    state.frame.swap_end = time.perf_counter()
    if state.auto.shot_due and state.ctx is not None:
        _write_automation_shot(state)
    if state.auto.screenshot_requests and state.ctx is not None:
        requests, state.auto.screenshot_requests = state.auto.screenshot_requests, []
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
    except BrdfEditError as exc:
        # Bad input met while drawing (e.g. a datasets folder without its files after a
        # failed start): the user's to fix, so a message, not a traceback.
        if len(state.panel_errors) < MAX_PANEL_ERRORS:
            log.info("%s panel: %s", title, exc)
            state.panel_errors.append(f"{title}: {exc}")
        state.say(f"{title}: {exc}")
    except Exception as exc:
        if len(state.panel_errors) < MAX_PANEL_ERRORS:
            traceback.print_exc()
            state.panel_errors.append(f"{title}: {exc!r}")
        state.say(f"internal error in the {title} panel: {exc}")
    finally:
        state.frame.parts[title] = (time.perf_counter() - start) * 1000.0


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
            if not state.startup.loading:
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
    force: bool = False,
    inputs: tuple[str, ...] = (),
) -> int:
    """Open the editor window; returns the exit status.

    Parameters
    ----------
    source
        A MERL file or preset name to open (default: the last one, or a default preset).
    screenshot
        Write a PNG of the whole window after ``frames`` frames with the material shown,
        then exit. The caller checks the path first (``brdfedit gui`` does, with
        :func:`brdfedit.fileio.check_target`); it is written through
        :func:`brdfedit.fileio.write_file`.
    frames
        Frames to render (after the material is shown) before the screenshot, ≥ 1.
    timeout_s
        With ``screenshot``: give up waiting for the material after this long, seconds.
    remember
        Use and update the saved layout, preferences and autosave.
    force
        With ``screenshot``: an existing file may be replaced.
    inputs
        Files the screenshot may never replace (the material opened).

    Raises
    ------
    InputError
        With ``screenshot``: the editor could not start (the message the window shows,
        naming the file) or the file could not be written; nothing was written.
    ScreenshotTimeoutError
        With ``screenshot``: the material was not shown within ``timeout_s``; nothing
        was written.
    """
    from imgui_bundle import immapp

    state = AppState(initial_source=source)
    if not remember:
        state.prefs = Preferences(settings=Settings())
        state.prefs.autosave_enabled = False
    if screenshot is not None:
        # Absolute: the path was checked relative to the folder the command ran in.
        state.auto.screenshot = os.path.abspath(os.fspath(screenshot))
        state.auto.force = force
        state.auto.inputs = tuple(os.path.abspath(item) for item in inputs)
        state.auto.frames = max(int(frames), 1)
        state.auto.timeout_s = timeout_s
        state.auto.deadline = time.perf_counter() + timeout_s
        state.prefs.autosave_enabled = False
    state.prefs.remember = remember
    params, addons = build_runner(state, ini=remember and screenshot is None)
    with egl_released():
        immapp.run(params, addons)
    if state.auto.error is not None:
        if state.auto.timed_out:
            raise ScreenshotTimeoutError(state.auto.error)
        raise InputError(state.auto.error)
    if screenshot is not None and state.auto.stage is not AutoStage.WRITTEN:
        # The window was closed before the picture was taken (e.g. by the user): not
        # bad input, the picture just was not ready (status 1, as for a timeout).
        raise ScreenshotTimeoutError(
            f"--screenshot {state.auto.screenshot}: not written (window closed)"
        )
    return state.exit_code
