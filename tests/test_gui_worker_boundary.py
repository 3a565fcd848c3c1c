"""Worker jobs return results; only the UI thread writes the editor's state (issue 11).

Every write of a field of :class:`~brdfedit.gui.state.AppState`, of its typed parts and
of the remembered settings is recorded with the thread that made it, while the real
jobs run on the real worker thread: start-up (with an autosave to offer back), an
edit, a recovery, a save and an open. No write may come from the worker, and each
job's result shows only once the UI thread takes the job's snapshot. Runs the state
and its worker without a window (no display needed).
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from brdfedit import merl
from brdfedit.gui import actions, backend, settings
from brdfedit.gui import state as gui_state
from brdfedit.gui.settings import Settings
from brdfedit.gui.state import AppState, Preferences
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
        actions.start(state)
        _idle(state)
        # The start job finished, but its result waits for the UI thread.
        assert state.startup.loading and state.core is None and state.dialogs.recover is None
        _take_snapshot(state)
        assert not state.startup.loading and state.core is not None
        assert state.dialogs.recover == record  # offered back
        assert state.snap is not None and state.snap.source == str(good)

        actions.begin_edit(state, "metallic", 0.3, new_gesture=True)
        _idle(state)
        _take_snapshot(state)

        actions.recover(state, record)
        _idle(state)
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
        actions.save_to(state, str(out), overwrite=False)
        _idle(state)
        assert out.is_file() and state.saved_path == record.saved_path
        _take_snapshot(state)
        assert state.saved_path == str(out) and state.settings.recent[0] == str(out)

        state.doc.locks.add("bright")
        actions.open_source(state, str(good))
        _idle(state)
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
