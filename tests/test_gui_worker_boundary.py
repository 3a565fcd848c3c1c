"""Worker jobs return results; only the UI thread writes the editor's state (issue 11).

Every write of a field of :class:`~brdfedit.gui.state.AppState`, of its typed parts and
of the remembered settings is recorded with the thread that made it, while the real
jobs run on the real worker thread: start-up (with an autosave to offer back), an
edit, a recovery, a save and an open. No write may come from the worker, and each
job's result shows only once the UI thread takes the job's snapshot. Attribute writes
are not the only way to change state: a job could change a list, dict, set or array
of it in place (``state.view.slider_values[key] = …``). So the whole UI state is also
copied, deeply, while the UI thread waits for each job, and compared after it: a job
changes nothing (issue 17). Runs the state and its worker without a window (no display
needed).
"""

from __future__ import annotations

import dataclasses
import enum
import threading
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from brdfedit import merl
from brdfedit.gui import actions, apps_state, backend, settings
from brdfedit.gui import state as gui_state
from brdfedit.gui.settings import Settings
from brdfedit.gui.state import AppState, Preferences
from brdfedit.gui.worker import Job
from brdfedit.material import Material
from brdfedit.render import lambertian_table

#: Classes whose attribute writes are UI state.
RECORDED = (
    gui_state.AppState,
    gui_state.ViewState,
    gui_state.DocumentState,
    gui_state.DialogState,
    gui_state.Preferences,
    gui_state.StartupState,
    gui_state.Automation,
    gui_state.FrameStats,
    Settings,
)
#: Longest wait for one job on a busy machine, seconds.
JOB_TIMEOUT_S = 300.0
#: Modules whose dataclasses are UI state, walked field by field (anything else the
#: state holds, e.g. the worker, a snapshot or the start-up progress, which both threads
#: share behind its own lock, counts by identity only).
UI_MODULES = (gui_state.__name__, settings.__name__, apps_state.__name__)


def _flatten(value: Any, path: str, out: dict[str, Any], seen: set[int]) -> None:
    """Add ``path → leaf`` for everything reachable from ``value`` (a deep copy)."""
    if value is None or isinstance(value, (bool, int, float, str, bytes, enum.Enum)):
        out[path] = repr(value)  # repr: a NaN equals itself
        return
    if isinstance(value, np.ndarray):
        out[path] = (value.dtype.str, value.shape, value.tobytes())
        return
    if id(value) in seen:
        out[path] = ("seen", id(value))
        return
    seen.add(id(value))
    if isinstance(value, dict):
        out[path] = ("dict", len(value))
        for key, item in value.items():
            _flatten(item, f"{path}[{key!r}]", out, seen)
    elif isinstance(value, (list, tuple, deque)):
        out[path] = (type(value).__name__, len(value))
        for k, item in enumerate(value):
            _flatten(item, f"{path}[{k}]", out, seen)
    elif isinstance(value, (set, frozenset)):
        out[path] = ("set", tuple(sorted(repr(v) for v in value)))
    elif dataclasses.is_dataclass(value) and type(value).__module__ in UI_MODULES:
        out[path] = ("object", type(value).__name__)
        for name, item in vars(value).items():
            _flatten(item, f"{path}.{name}", out, seen)
    else:
        out[path] = ("identity", type(value).__name__, id(value))


def ui_state(state: AppState) -> dict[str, Any]:
    """Every value of the UI state, by path (``state.view.slider_values['glossy']``)."""
    out: dict[str, Any] = {}
    _flatten(state, "state", out, set())
    return out


def changes(before: dict[str, Any], after: dict[str, Any]) -> list[str]:
    """The paths whose value differs (or that appear or vanish)."""
    return sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))


def assert_job_leaves_ui_state_alone(state: AppState, submit: Callable[[], object]) -> None:
    """Run what ``submit`` queues while the UI thread waits: the state stays as it was.

    A gate job holds the worker until the state is copied, so the job cannot start
    before the copy is taken.
    """
    assert state.worker is not None
    gate = threading.Event()
    state.worker.submit(Job("gate", lambda material, w: gate.wait(JOB_TIMEOUT_S) and None))
    try:
        submit()
        before = ui_state(state)
    finally:
        gate.set()
    _idle(state)
    changed = changes(before, ui_state(state))
    assert not changed, f"the worker changed UI state in place: {changed}"


def _take_snapshot(state: AppState) -> None:
    """What the UI thread does each frame: take the newest snapshot, apply its results."""
    assert state.worker is not None
    state.snap = state.worker.latest()
    actions.apply_ui_calls(state)


def _idle(state: AppState) -> None:
    assert state.worker is not None and state.worker.wait_idle(JOB_TIMEOUT_S)


def test_jobs_never_write_ui_state_off_the_ui_thread(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("BRDFEDIT_CONFIG", str(tmp_path / "config"))
    monkeypatch.setenv("BRDFEDIT_DATA", str(tmp_path / "data"))
    monkeypatch.setenv("BRDFEDIT_NO_NATIVE_DIALOGS", "1")
    good = tmp_path / "good.binary"
    merl.write(good, merl.MerlBRDF.from_rgb(lambertian_table((0.5, 0.4, 0.3))))
    # An autosave left by a killed session: one edit of the same file.
    edited = Material.open(str(good))
    backend.edit(edited, {"metallic": 0.4}, ())
    record = settings.Autosave(
        str(good), backend.history_record(edited), str(tmp_path / "saved-before.binary")
    )
    settings.write_autosave(record)

    writes: list[tuple[str, str, str]] = []
    for cls in RECORDED:
        original = cls.__setattr__

        def recording(self: object, name: str, value: object, _original=original) -> None:
            writes.append((threading.current_thread().name, type(self).__name__, name))
            _original(self, name, value)

        monkeypatch.setattr(cls, "__setattr__", recording)

    state = AppState(prefs=Preferences(settings=Settings(recent=[str(good)])))
    ui_thread = threading.current_thread().name
    try:
        before_start = ui_state(state)
        actions.start(state)
        _idle(state)
        # start() itself (UI thread) makes the worker and reads the dialogs back end.
        allowed = {"state.worker", "state.prefs.native_dialogs"}
        assert set(changes(before_start, ui_state(state))) <= allowed
        # The start job finished, but its result waits for the UI thread.
        assert state.startup.loading and state.core is None and state.dialogs.recover is None
        _take_snapshot(state)
        assert not state.startup.loading and state.core is not None
        assert state.dialogs.recover == record  # offered back
        assert state.snap is not None and state.snap.source == str(good)

        assert_job_leaves_ui_state_alone(
            state, lambda: actions.begin_edit(state, "metallic", 0.3, new_gesture=True)
        )
        _take_snapshot(state)
        # A drag: the UI thread shows the dragged value while the edit is solved.
        state.view.active_attr = "glossy"
        state.view.slider_values = dict(state.snap.attributes)
        state.view.slider_values["glossy"] = 0.6
        assert_job_leaves_ui_state_alone(
            state, lambda: actions.begin_edit(state, "glossy", 0.6, new_gesture=True)
        )
        state.view.active_attr = None
        _take_snapshot(state)

        assert_job_leaves_ui_state_alone(state, lambda: actions.recover(state, record))
        assert state.saved_path is None  # not yet: the UI has not taken the snapshot
        _take_snapshot(state)
        assert state.saved_path == record.saved_path
        assert state.snap is not None and state.snap.dirty
        np.testing.assert_allclose(
            state.snap.attributes["metallic"], edited.attributes()["metallic"], atol=1e-6
        )
        assert state.worker is not None and state.worker.original is not None
        # The autosave (worker thread) knows the saved path without reading the UI's.
        rewritten = settings.load_autosave()
        assert rewritten is not None and rewritten.saved_path == record.saved_path

        out = tmp_path / "saved.binary"
        assert_job_leaves_ui_state_alone(
            state, lambda: actions.save_to(state, str(out), overwrite=False)
        )
        assert out.is_file() and state.saved_path == record.saved_path
        _take_snapshot(state)
        assert state.saved_path == str(out) and state.settings.recent[0] == str(out)

        state.doc.locks.add("bright")
        assert_job_leaves_ui_state_alone(state, lambda: actions.open_source(state, str(good)))
        assert "bright" in state.doc.locks and state.saved_path == str(out)
        _take_snapshot(state)
        assert not state.doc.locks and state.saved_path is None
    finally:
        if state.worker is not None:
            state.worker.stop()
    off_thread = [w for w in writes if w[0] != ui_thread]
    assert not off_thread, off_thread
    assert any(w[2] == "recent" for w in writes)  # the recorder saw the writes


def test_a_failed_start_reaches_the_loading_screen_through_the_ui_thread(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("BRDFEDIT_CONFIG", str(tmp_path / "config"))
    monkeypatch.setenv("BRDFEDIT_DATA", str(tmp_path / "data"))
    missing = tmp_path / "gone.binary"
    state = AppState(prefs=Preferences(settings=Settings()), initial_source=str(missing))
    state.prefs.autosave_enabled = False
    try:
        actions.start(state)
        _idle(state)
        assert state.startup.loading and state.startup.error is None
        from brdfedit.gui.app import _pick_up_snapshot

        _pick_up_snapshot(state)
        assert not state.startup.loading
        assert state.startup.error is not None and str(missing) in state.startup.error
    finally:
        if state.worker is not None:
            state.worker.stop()
