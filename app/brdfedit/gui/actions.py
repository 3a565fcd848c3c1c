"""What the editor does in answer to the user: edits, files, shortcuts, screenshots.

Panels, menus and shortcuts call these functions; every change of the material is a
job for the worker thread (:mod:`brdfedit.gui.worker`). All functions run on the UI
thread unless their name says otherwise.
"""

from __future__ import annotations

import logging
import os
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import platformdirs
from numpy.typing import NDArray

from .. import fileio
from ..errors import BrdfEditError, InputError
from . import backend, display, fitted, reach, settings
from .state import DialogKind, FileDialog
from .worker import Job, MaterialWorker

log = logging.getLogger(__name__)

if TYPE_CHECKING:
    from .state import AppState

__all__ = [
    "after_snapshot",
    "apply_ui_calls",
    "apply_view_settings",
    "begin_edit",
    "confirm_exit",
    "finish_path",
    "goto",
    "handle_drops",
    "handle_shortcuts",
    "install_drop_callback",
    "jump_to",
    "native_dialogs_available",
    "open_source",
    "poll_dialogs",
    "recent_source",
    "recover",
    "redo",
    "request_open",
    "request_save",
    "reset_colour",
    "save_to",
    "screenshot_folder",
    "set_colour",
    "shutdown",
    "start",
    "undo",
    "write_exr",
    "write_screenshot",
]

MERL_FILTERS = ["MERL BRDF (*.binary)", "*.binary", "All files", "*"]
#: What File ▸ Open (and a drop) reads: MERL files and neural BRDFs (.h5 + .json).
OPEN_FILTERS = [
    "Measured BRDFs (*.binary *.h5)",
    "*.binary *.h5 *.hdf5",
    "MERL BRDF (*.binary)",
    "*.binary",
    "Neural BRDF (*.h5, with its .json)",
    "*.h5 *.hdf5",
    "All files",
    "*",
]
#: File name endings a drop opens (any case).
OPEN_SUFFIXES = (".binary", ".h5", ".hdf5")
#: The viewport's options and the remembered settings they come from.
VIEW_OPTIONS: tuple[tuple[str, str], ...] = (
    ("mesh", "mesh"),
    ("environment", "environment"),
    ("env_rotation", "env_rotation"),
    ("exposure", "exposure"),
    ("tonemap", "tonemap"),
    ("background", "show_background"),
)
#: ``DialogState.after_save`` value meaning "quit once saved".
QUIT = "\0quit"


# ---------------------------------------------------------------------- start-up


def start(state: AppState) -> None:
    """Start the worker: load (or build) the space, then open the first material."""
    state.prefs.native_dialogs = native_dialogs_available()
    mode = state.display_mode
    worker = MaterialWorker(backend.describe, lambda m: display.display_table(m, mode))
    worker.after_job = lambda material: _autosave(state, material)
    # Every job carries the locks of when it was asked for (set.copy is atomic).
    worker.locks_source = lambda: frozenset(state.doc.locks.copy())
    state.worker = worker
    source = state.initial_source
    recovered = (
        settings.load_autosave() if (state.prefs.autosave_enabled and source is None) else None
    )
    if source is None:
        source = recent_source(state.settings.recent)
    if source is None:
        source = backend.default_material()

    progress = state.startup.progress  # shared behind its own lock

    def prepare(material: Any, w: MaterialWorker) -> str:
        try:
            progress.report("loading the control space")
            core = backend.load_core(progress.report)
            progress.report(f"opening {source}")
            message = _open_into(w, source)
        except Exception as exc:
            error = str(exc)
            w.hand_over(lambda: _start_failed(state, error))
            raise
        w.hand_over(lambda: _started(state, core, recovered))
        return message

    worker.submit(Job("start", prepare))


def _started(
    state: AppState, core: backend.CoreModels, recovered: settings.Autosave | None
) -> None:
    """The start job's result (UI thread): the models, and an autosave to offer back."""
    state.core = core
    state.startup.loading = False
    if recovered is not None:
        state.dialogs.recover = recovered


def _start_failed(state: AppState, error: str) -> None:
    """The start job failed (UI thread): the loading screen shows why."""
    state.startup.error = error
    state.startup.loading = False


def recent_source(recent: Sequence[str]) -> str | None:
    """The material the window opens without a FILE: the first of the ``recent`` files
    and presets still there (None: none is). Without the datasets no preset is there;
    the files still count (the start then reports the datasets)."""
    names: tuple[str, ...] | None = None
    for item in recent:
        if os.path.isfile(item):
            return item
        if names is None:
            try:
                names = tuple(backend.presets())
            except BrdfEditError as exc:
                log.info("recent presets skipped: %s", exc)
                names = ()
        if item in names:
            return item
    return None


def _open_into(worker: MaterialWorker, source: str) -> str:
    material = backend.open_material(source)
    worker.replace_material(material)
    return f"opened {source}"


def shutdown(state: AppState) -> None:
    """Stop the worker, save preferences, remove the autosave after a clean exit."""
    if state.worker is not None:
        state.worker.stop()
    # A --screenshot run leaves no file but its picture: not even the preferences.
    if state.prefs.remember and state.auto.screenshot is None:
        try:
            state.settings.save()
        except (OSError, BrdfEditError) as exc:
            log.warning("preferences not saved: %s", exc)
    if state.prefs.autosave_enabled and (state.snap is None or not state.snap.dirty):
        settings.clear_autosave()


def _autosave(state: AppState, material: Any) -> None:
    """Write the edit history for crash recovery (worker thread)."""
    if (
        not state.prefs.autosave_enabled
        or material is None
        or not getattr(material, "dirty", False)
    ):
        return
    try:
        record = settings.Autosave(
            backend.source_of(material),
            backend.history_record(material),
            backend.saved_path_of(material),
        )
        settings.write_autosave(record)
    except (OSError, TypeError, ValueError) as exc:  # InputError is a ValueError
        log.warning("autosave not written: %s", exc)


def recover(state: AppState, record: settings.Autosave) -> None:
    """Reopen the autosaved material and put its edit history back."""

    def job(material: Any, w: MaterialWorker) -> str:
        fresh = backend.open_material(record.source)
        original = backend.material_table(fresh)
        backend.restore_history(fresh, record.history)
        backend.set_saved_path(fresh, record.saved_path)
        w.replace_material(fresh)
        w.set_original(original)
        return f"recovered {record.n_states} history states of {record.source}"

    _submit(state, Job("recover", job))


def _submit(state: AppState, job: Job) -> int:
    if state.worker is None:
        raise RuntimeError("the editor has not started")
    return state.worker.submit(job)


def apply_ui_calls(state: AppState) -> None:
    """Apply what the jobs up to the taken snapshot handed over, in order (UI thread).

    See :meth:`brdfedit.gui.worker.MaterialWorker.hand_over`: a worker job never writes
    UI state itself.
    """
    if state.worker is None or state.snap is None:
        return
    for apply in state.worker.take_handovers(state.snap.seq):
        apply()


def after_snapshot(state: AppState) -> None:
    """Bring the UI values in line with a new snapshot."""
    apply_ui_calls(state)
    snap = state.snap
    if snap is None:
        return
    if state.view.active_attr is None:
        state.view.slider_values = dict(snap.attributes)


# ---------------------------------------------------------------------- editing


def begin_edit(state: AppState, key: str, value: float, *, new_gesture: bool) -> int:
    """Ask the worker to set attribute ``key`` to ``value`` holding the locked ones.

    Successive values of one slider drag (one gesture) replace each other while
    pending, so the worker always solves for the newest.
    """
    if new_gesture:
        state.doc.gesture += 1
    state.doc.last_targets = {key: float(value)}
    hold = tuple(sorted(k for k in state.doc.locks if k != key))
    # A material from outside the MERL gamut may reach values beyond [0, 1].
    low, high = reach.target_range(state.snap, key)
    targets = {key: float(np.clip(value, low, high))}
    gesture = f"edit-{state.doc.gesture}"
    others = state.doc.others
    colour = "keep" if state.doc.keep_colour else "follow"

    def job(material: Any, w: MaterialWorker) -> dict[str, Any]:
        if material is None:
            raise InputError("no material is open")
        w.begin_step(gesture)
        fields = backend.edit(material, targets, hold, others=others, colour=colour)
        w.invalidate_table()
        w.record_path(gesture)
        return fields

    seq = _submit(state, Job("edit", job, coalesce=gesture))
    state.view.awaiting_edit = True
    probe = state.frame.latency
    if not probe.armed:
        probe.start = time.perf_counter()
        probe.seq = seq
        probe.armed = True
    return seq


def bring_into_gamut(state: AppState, keep: Sequence[str] | str | None) -> int:
    """Ask the worker to map the material into the MERL hull, keeping ``keep``.

    ``None``: the nearest point; ``"all"``: nearest in attribute space; else the names
    of the attributes to keep (:meth:`brdfedit.material.Material.bring_into_gamut`).
    """
    chosen = keep if keep is None or isinstance(keep, str) else tuple(keep)

    def job(material: Any, w: MaterialWorker) -> str:
        if material is None:
            raise InputError("no material is open")
        message = backend.bring_into_gamut(material, chosen)
        w.invalidate_table()
        # Shown in full, wrapped, beside the gamut controls (the status bar cuts it).
        index = int(material.history_index)
        w.hand_over(lambda: setattr(state.doc, "gamut_report", (index, message)))
        return message

    return _submit(state, Job("gamut", job))


def set_colour(state: AppState, channel: str, value: float, *, new_gesture: bool) -> int:
    """Ask the worker to set the colour's a*, b* (``"a"``, ``"b"``) or chroma C*."""
    if new_gesture:
        state.doc.gesture += 1
    gesture = f"colour-{state.doc.gesture}"

    def job(material: Any, w: MaterialWorker) -> str:
        if material is None:
            raise InputError("no material is open")
        w.begin_step(gesture)
        backend.set_colour(material, channel, value)
        w.invalidate_table()
        name = {"a": "a*", "b": "b*", "chroma": "chroma C*"}[channel]
        return f"colour: {name} = {value:.1f}"

    return _submit(state, Job("colour", job, coalesce=gesture))


def reset_colour(state: AppState) -> int:
    """Give the material back the colour it was opened with (L kept)."""

    def job(material: Any, w: MaterialWorker) -> str:
        lab = material.lab
        lab[:, 1:] = material.projection.lab[:, 1:]
        material.set_lab(lab, "colour reset")
        w.invalidate_table()
        return "colour reset"

    return _submit(state, Job("colour-reset", job))


def undo(state: AppState) -> None:
    """Undo the last edit."""
    _history_step(state, "undo")


def redo(state: AppState) -> None:
    """Redo the last undone edit."""
    _history_step(state, "redo")


def _history_step(state: AppState, step: str) -> None:
    """One step back (``"undo"``) or forward (``"redo"``) in the history."""
    snap = state.snap
    if snap is None or not (snap.can_undo if step == "undo" else snap.can_redo):
        state.say(f"nothing to {step}")
        return

    def job(material: Any, w: MaterialWorker) -> str:
        getattr(material, step)()  # Material.undo / Material.redo
        w.invalidate_table()
        return step

    _submit(state, Job(step, job))


def goto(state: AppState, index: int) -> None:
    """Make history state ``index`` current (like several undos or redos)."""

    def job(material: Any, w: MaterialWorker) -> str:
        material.goto(index)
        w.invalidate_table()
        return f"history: state {index}"

    _submit(state, Job("history", job))


def jump_to(state: AppState, x: Sequence[float] | NDArray[np.float64]) -> int:
    """Move the material to the point ``x`` (5,) inside the hull (the nearest point that
    keeps the locked attributes: :meth:`brdfedit.material.Material.jump_to`)."""
    target = np.asarray(x, dtype=np.float64).copy()
    state.doc.gesture += 1
    gesture = f"jump-{state.doc.gesture}"

    def job(material: Any, w: MaterialWorker) -> str:
        material.jump_to(target, "pick in the space view")
        w.invalidate_table()
        w.record_path(gesture)
        locks = sorted(getattr(material, "locks", ()))
        return "moved to the picked point" + (
            f" (nearest point keeping {', '.join(locks)})" if locks else ""
        )

    return _submit(state, Job("jump", job))


# ------------------------------------------------------------------------ files


def native_dialogs_available() -> bool:
    """Whether portable-file-dialogs has a native back end here."""
    if os.environ.get("BRDFEDIT_NO_NATIVE_DIALOGS"):
        return False
    if sys.platform.startswith("linux"):
        return any(shutil.which(t) for t in ("zenity", "kdialog", "matedialog", "qarma"))
    return True


def request_open(state: AppState) -> None:
    """Show the open dialog (native if possible)."""
    start_dir = str(Path(state.saved_path).parent) if state.saved_path else ""
    if state.prefs.native_dialogs:
        from imgui_bundle import portable_file_dialogs as pfd

        native = pfd.open_file("Open a MERL BRDF or a neural BRDF", start_dir, OPEN_FILTERS)
        state.dialogs.dialog = FileDialog(DialogKind.OPEN, native)
    else:
        state.dialogs.dialog = FileDialog(DialogKind.OPEN, path=start_dir)


def request_save(state: AppState, save_as: bool) -> None:
    """Save to the current file (Ctrl+S) or ask where (Ctrl+Shift+S / first save)."""
    if state.snap is None:
        return
    if not save_as and state.saved_path:
        save_to(state, state.saved_path, overwrite=True)
        return
    suggestion = state.saved_path or str(Path.cwd() / f"{state.snap.name}-edited.binary")
    if state.prefs.native_dialogs:
        from imgui_bundle import portable_file_dialogs as pfd

        dialog = pfd.save_file(
            "Save the MERL BRDF", suggestion, MERL_FILTERS, pfd.opt.force_overwrite
        )
        state.dialogs.dialog = FileDialog(DialogKind.SAVE, dialog)
    else:
        state.dialogs.dialog = FileDialog(DialogKind.SAVE, path=suggestion)


def choose_save_path(state: AppState, path: str) -> None:
    """A path came back from a save dialog: confirm before replacing a file."""
    if not path:
        return
    if not path.endswith(".binary"):
        path += ".binary"
    try:
        fileio.check_target(path, force=False, inputs=[state.source_file()])
    except fileio.TargetExistsError:
        state.dialogs.confirm_overwrite = path  # never replace a file without asking
        return
    except BrdfEditError as exc:
        state.say(f"cannot save: {exc}")  # a folder, a device, the open file's source…
        return
    save_to(state, path, overwrite=False)


def save_to(state: AppState, path: str, overwrite: bool) -> int:
    """Ask the worker to write the material to ``path``."""
    target = os.fspath(path)

    def job(material: Any, w: MaterialWorker) -> str:
        material.save(target, overwrite=overwrite)
        backend.set_saved_path(material, target)
        w.hand_over(lambda: _saved(state, target))
        return backend.saved_message(material, target)

    return _submit(state, Job("save", job))


def _saved(state: AppState, target: str) -> None:
    """After a save (UI thread): a recent file, then quit or open what was asked (the
    material itself remembers where it was saved)."""
    state.settings.add_recent(target)
    follow, state.dialogs.after_save = state.dialogs.after_save, None
    if follow == QUIT:
        _exit_now()
    elif follow is not None:
        open_source(state, follow)


def _exit_now() -> None:
    from imgui_bundle import hello_imgui

    hello_imgui.get_runner_params().app_shall_exit = True


def request_open_source(state: AppState, source: str) -> None:
    """Open ``source`` after asking about unsaved changes."""
    if state.snap is not None and state.snap.dirty:
        state.dialogs.pending_open = source
        return
    open_source(state, source)


def open_source(state: AppState, source: str) -> int:
    """Ask the worker to open a file or preset (replacing the current material)."""
    return _submit(state, _open_job(state, source))


def _open_job(state: AppState, source: str) -> Job:
    def job(material: Any, w: MaterialWorker) -> str:
        message = _open_into(w, source)
        recent = os.path.abspath(source) if os.path.isfile(source) else source
        w.hand_over(lambda: _opened(state, recent))
        return message

    return Job("open", job)


def _opened(state: AppState, recent: str) -> None:
    """After an open (UI thread): a new document, no locks, first in the recent list."""
    state.doc.locks.clear()
    state.settings.add_recent(recent)


def poll_dialogs(state: AppState) -> None:
    """Collect answers of native dialogs (non-blocking)."""
    dialog = state.dialogs.dialog
    if dialog is None or dialog.native is None:
        return
    native = dialog.native
    if not native.ready(0):
        return
    state.dialogs.dialog = None
    result = native.result()
    if isinstance(result, list):
        result = result[0] if result else ""
    if not result and dialog.kind is DialogKind.SAVE:
        state.dialogs.after_save = None
    finish_path(state, dialog, result)


def finish_path(state: AppState, dialog: FileDialog, path: str) -> None:
    """``dialog`` (open, save, mesh, environment, export) answered ``path``."""
    kind = dialog.kind
    if not path:
        return
    if kind is DialogKind.OPEN:
        request_open_source(state, path)
    elif kind is DialogKind.SAVE:
        choose_save_path(state, path)
    elif kind is DialogKind.MESH:
        state.settings.mesh = path
        apply_view_settings(state)
    elif kind is DialogKind.ENVIRONMENT:
        state.settings.environment = path
        apply_view_settings(state)
    elif kind is DialogKind.EXPORT:
        fitted.finish_export_path(state, dialog.export, path)


def confirm_exit(state: AppState) -> bool:
    """hello_imgui's quit hook: ask first when there are unsaved changes."""
    if state.snap is not None and state.snap.dirty and state.auto.screenshot is None:
        state.dialogs.quit_prompt = True
        return False
    return True


# --------------------------------------------------------------- drag and drop


def install_drop_callback(state: AppState) -> None:
    """Accept files dropped onto the window (GLFW back end)."""
    try:
        import glfw
        from imgui_bundle import glfw_utils

        window = glfw_utils.glfw_window_hello_imgui()

        def on_drop(_window: Any, paths: list[str]) -> None:
            state.dialogs.dropped.extend(paths)

        state.keep_alive.append(on_drop)  # glfw keeps only a weak hold on callbacks
        glfw.set_drop_callback(window, on_drop)  # type: ignore[arg-type]
    except Exception as exc:  # another platform back end, or no glfw module
        state.say(f"drag and drop unavailable: {exc}")


def _over_library(state: AppState) -> bool:
    """Whether the mouse (where a drop lands) is over the Library panel."""
    rect = state.view.library_rect
    if rect is None:
        return False
    try:
        from imgui_bundle import imgui

        pos = imgui.get_mouse_pos()
    except Exception as exc:  # no ImGui frame (tests of the logic)
        log.debug("no mouse position for a drop: %s", exc)
        return False
    return rect[0] <= pos.x <= rect[2] and rect[1] <= pos.y <= rect[3]


def handle_drops(state: AppState) -> None:
    """Open a dropped ``.binary`` or neural-BRDF ``.h5`` (the first one)."""
    if not state.dialogs.dropped:
        return
    paths, state.dialogs.dropped = state.dialogs.dropped, []
    if _over_library(state):
        # Dropped onto the Library: the files (or folders) join "My materials".
        from .library import CollectionView

        if state.collection is None:
            state.collection = CollectionView()
        state.collection.add(paths)
        state.say(state.collection.message)
        return
    binaries = [p for p in paths if p.lower().endswith(OPEN_SUFFIXES)]
    if not binaries:
        state.say("drop a MERL .binary or a neural-BRDF .h5 file to open it")
        return
    request_open_source(state, binaries[0])


# ------------------------------------------------------------------- shortcuts


def handle_shortcuts(state: AppState) -> None:
    """Ctrl+O/S/Shift+S/Z/Y (and Ctrl+Shift+Z), F12."""
    from imgui_bundle import imgui

    io = imgui.get_io()
    if io.want_text_input or state.startup.loading:
        return
    ctrl, shift, key = imgui.Key.mod_ctrl, imgui.Key.mod_shift, imgui.Key

    def pressed(chord: int) -> bool:
        return bool(imgui.is_key_chord_pressed(chord))

    if pressed(ctrl | key.o):
        request_open(state)
    elif pressed(ctrl | shift | key.s):
        request_save(state, save_as=True)
    elif pressed(ctrl | key.s):
        request_save(state, save_as=False)
    elif pressed(ctrl | shift | key.z) or pressed(ctrl | key.y):
        redo(state)
    elif pressed(ctrl | key.z):
        undo(state)
    if imgui.is_key_pressed(key.f12, False):
        take_screenshot(state)


# ------------------------------------------------------------------ screenshots


def screenshot_folder() -> Path:
    """Where F12 and the screenshot buttons write (``BRDFEDIT_PICTURES`` overrides)."""
    override = os.environ.get("BRDFEDIT_PICTURES")
    folder = Path(override) if override else Path(platformdirs.user_pictures_dir()) / "brdfedit"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _stamp(state: AppState) -> str:
    name = state.snap.name if state.snap is not None else "brdfedit"
    return f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"


def take_screenshot(state: AppState, kind: str = "window") -> str:
    """Queue a PNG of the window (``"window"``) or of the render (``"viewport"``), or an
    EXR of the linear render (``"exr"``); returns the path it will have."""
    suffix = ".exr" if kind == "exr" else ".png"
    path = str(screenshot_folder() / f"{_stamp(state)}-{kind}{suffix}")
    state.auto.screenshot_requests.append((path, kind))
    return path


def _window_pixels(state: AppState) -> NDArray[np.uint8]:
    from imgui_bundle import imgui

    io = imgui.get_io()
    scale = io.display_framebuffer_scale
    width = round(io.display_size.x * scale.x)
    height = round(io.display_size.y * scale.y)
    fbo = state.ctx.detect_framebuffer(0)
    data = fbo.read(viewport=(0, 0, width, height), components=3, alignment=1)
    return np.frombuffer(data, dtype=np.uint8).reshape(height, width, 3)[::-1].copy()


def write_screenshot(state: AppState, path: str, kind: str) -> None:
    """Write a queued screenshot (called after the frame is rendered, before the swap)."""
    from PIL import Image

    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fmt = _screenshot_format(path)
        if kind == "window":
            pixels = _window_pixels(state)
            fileio.write_file(path, lambda tmp: Image.fromarray(pixels).save(tmp, fmt), True)
        elif kind == "viewport" and state.viewport is not None:
            shown = state.viewport.read_display()
            fileio.write_file(path, lambda tmp: Image.fromarray(shown).save(tmp, fmt), True)
        elif kind == "exr" and state.viewport is not None:
            linear = state.viewport.read_linear()
            if linear is None:
                raise InputError("this renderer gives no linear image")
            write_exr(path, linear)
        state.say(f"wrote {path}")
    except (OSError, BrdfEditError) as exc:
        state.say(f"screenshot failed: {exc}")
        state.exit_code = state.exit_code or 1


def _screenshot_format(path: str) -> str:
    from PIL import Image

    Image.init()
    return Image.EXTENSION.get(Path(path).suffix.lower(), "PNG")


def write_exr(path: str | os.PathLike[str], image: NDArray[np.float32]) -> None:
    """Write an ``(h, w, 3)`` float32 linear image as an OpenEXR file."""
    from ..render.environments import write_exr as write

    write(path, np.asarray(image, dtype=np.float32)[..., :3])


# ----------------------------------------------------------------- view options


def apply_view_settings(state: AppState) -> None:
    """Send the remembered view options to the viewport."""
    if state.viewport is None:
        return
    s = state.settings
    state.viewport.set_options(**{option: getattr(s, name) for option, name in VIEW_OPTIONS})
