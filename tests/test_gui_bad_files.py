"""The editor with the same bad files as the command line (issue 11, "Done when").

Opening (the dialog, a drop and a recent entry all go through
:func:`brdfedit.gui.actions.request_open_source`) a damaged file shows a one-line
message and keeps the current material and its edits; saving onto a folder, a FIFO or
the material's own source is refused with a message. Runs the editor's state and its
worker thread without a window (no display needed).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from brdfedit import merl
from brdfedit.gui import actions, backend
from brdfedit.gui.settings import Settings
from brdfedit.gui.state import AppState, Preferences
from brdfedit.gui.worker import MaterialWorker
from brdfedit.render import lambertian_table


@pytest.fixture()
def state(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[AppState]:
    monkeypatch.setenv("BRDFEDIT_CONFIG", str(tmp_path / "config"))
    monkeypatch.setenv("BRDFEDIT_DATA", str(tmp_path / "data"))
    good = tmp_path / "good.binary"
    merl.write(good, merl.MerlBRDF.from_rgb(lambertian_table((0.5, 0.4, 0.3))))
    app = AppState(prefs=Preferences(settings=Settings()))
    app.prefs.autosave_enabled = False
    app.worker = MaterialWorker(backend.describe, backend.material_table)
    try:
        actions.open_source(app, str(good))
        assert app.worker.wait_idle(120.0)
        app.snap = app.worker.latest()
        assert app.snap is not None and app.snap.error is None, app.snap
        yield app
    finally:
        app.worker.stop()


def _bad_files(folder: Path) -> dict[str, Path]:
    files = {
        "empty": folder / "empty.binary",
        "truncated": folder / "truncated.binary",
        "nan": folder / "nan.binary",
        "folder": folder / "dir.binary",
        "long": folder / ("z" * 300 + ".binary"),
    }
    files["empty"].write_bytes(b"")
    good = (folder / "good.binary").read_bytes()
    files["truncated"].write_bytes(good[: len(good) // 2])
    stored = np.full((3, *merl.SHAPE), 0.1)
    stored[0, 0, 0, 0] = np.nan
    header = np.array(merl.SHAPE, "<i4").tobytes()
    files["nan"].write_bytes(header + stored.astype("<f8").tobytes())
    files["folder"].mkdir()
    return files


@pytest.mark.parametrize("kind", ["empty", "truncated", "nan", "folder", "long"])
def test_bad_file_opened_keeps_the_material(state: AppState, tmp_path: Path, kind: str) -> None:
    worker = state.worker
    assert worker is not None
    material = worker.material
    before = np.array(material.lab)
    bad = _bad_files(tmp_path)[kind]
    recent_before = list(state.settings.recent)
    actions.request_open_source(state, str(bad))
    assert worker.wait_idle(60.0)
    snap = worker.latest()
    assert snap is not None and snap.error is not None
    assert "\n" not in snap.error and "Traceback" not in snap.error
    assert bad.name[:40] in snap.error
    assert worker.material is material  # the same material, untouched
    np.testing.assert_array_equal(material.lab, before)
    assert state.settings.recent == recent_before  # a bad file is not "recent"


def test_saving_onto_bad_targets_is_refused(state: AppState, tmp_path: Path) -> None:
    messages: list[str] = []
    state.say = messages.append  # type: ignore[method-assign]
    fifo = tmp_path / "pipe.binary"
    os.mkfifo(fifo)
    (tmp_path / "dir.binary").mkdir()
    for target in (fifo, tmp_path / "dir.binary", tmp_path / "good.binary"):
        messages.clear()
        actions.choose_save_path(state, str(target))
        assert state.dialogs.confirm_overwrite is None or state.dialogs.confirm_overwrite != str(
            target
        )
        assert len(messages) == 1 and "cannot save" in messages[0], messages
    assert os.path.isdir(tmp_path / "dir.binary")
    # An ordinary existing file asks first (never replaced without asking).
    other = tmp_path / "other.binary"
    other.write_bytes(b"x")
    actions.choose_save_path(state, str(other))
    assert state.dialogs.confirm_overwrite == str(other)
    assert other.read_bytes() == b"x"


def _take_snapshot(state: AppState) -> None:
    """What the UI thread does each frame: take the newest snapshot, apply its results."""
    assert state.worker is not None
    state.snap = state.worker.latest()
    actions.apply_ui_calls(state)


def test_jobs_leave_ui_state_to_the_ui_thread(state: AppState, tmp_path: Path) -> None:
    # Worker jobs do not write UI state; the UI thread applies what they return when it
    # takes their snapshot (issue 11, the worker-thread boundary).
    worker = state.worker
    assert worker is not None
    _take_snapshot(state)  # what the opening of the fixture left
    recent = list(state.settings.recent)
    out = tmp_path / "saved.binary"
    actions.save_to(state, str(out), overwrite=False)
    assert worker.wait_idle(120.0)
    assert out.is_file()
    assert state.saved_path is None and state.settings.recent == recent  # not yet
    _take_snapshot(state)
    assert state.saved_path == str(out)
    assert state.settings.recent[0] == str(out)
    other = tmp_path / "other.binary"
    other.write_bytes((tmp_path / "good.binary").read_bytes())
    state.doc.locks.add("bright")
    actions.open_source(state, str(other))
    assert worker.wait_idle(120.0)
    assert state.saved_path == str(out) and "bright" in state.doc.locks  # still the UI's
    _take_snapshot(state)
    assert state.saved_path is None and not state.doc.locks
    assert state.settings.recent[0] == str(other)
