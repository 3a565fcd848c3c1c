"""The editor state's typed parts (no window, no worker)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from brdfedit.constants import N_COMPONENTS
from brdfedit.gui.settings import Autosave, Settings
from brdfedit.gui.state import AppState, Preferences, Prompt
from brdfedit.gui.worker import Snapshot


def _state() -> AppState:
    return AppState(prefs=Preferences(settings=Settings()))


def _snapshot(source: str, attributes: dict[str, float]) -> Snapshot:
    """A shown material at the origin of the space (first job, nothing to undo)."""
    return Snapshot(
        seq=1,
        generation=1,
        name="m",
        source=source,
        x=np.zeros(N_COMPONENTS),
        lab=np.zeros((N_COMPONENTS, 3)),
        attributes=attributes,
        table_seq=1,
        rgb=None,
        can_undo=False,
        can_redo=False,
        dirty=False,
    )


def test_prompts_follow_the_dialog_state() -> None:
    state = _state()
    assert state.prompts() == []
    state.dialogs.confirm_overwrite = "/tmp/x.binary"
    state.dialogs.pending_open = "blue-fabric"
    assert state.prompts() == [Prompt.REPLACE, Prompt.UNSAVED]
    state.dialogs.confirm_overwrite = None
    state.dialogs.pending_open = None
    state.dialogs.quit_prompt = True
    assert state.prompts() == [Prompt.UNSAVED]
    state.dialogs.quit_prompt = False
    state.startup.error = "no space"
    assert state.prompts() == [Prompt.CANNOT_START]
    state.startup.error = None
    state.dialogs.confirm_export = ("gltf", "/tmp/x.gltf")
    assert state.prompts() == [Prompt.REPLACE_EXPORT]


def test_the_recovery_is_offered_only_once_a_material_is_shown() -> None:
    state = _state()
    state.dialogs.recover = Autosave("blue-fabric", {"entries": [{}]}, None)
    assert state.prompts() == []  # still loading
    state.startup.loading = False
    state.snap = _snapshot("blue-fabric", {})
    assert state.prompts() == [Prompt.RECOVER]


def test_the_shown_value_is_the_dragged_one_while_dragging() -> None:
    state = _state()
    state.snap = _snapshot("s", {"glossy": 0.25})
    assert state.value("glossy") == 0.25
    state.view.slider_values["glossy"] = 0.7
    assert state.value("glossy") == 0.25  # not dragging it
    state.view.active_attr = "glossy"
    assert state.value("glossy") == 0.7
    assert state.value("bright") == 0.0  # not among the snapshot's attributes


def test_an_export_never_offers_to_replace_the_source_a_folder_or_a_fifo(
    tmp_path: Path,
) -> None:
    from brdfedit.gui import fitted

    source = tmp_path / "measured.binary"
    source.write_bytes(b"a measured table")
    state = _state()
    state.snap = _snapshot(str(source), {})
    # A table scene writes its MERL file beside the scene: here, over the source.
    fitted.finish_export_path(state, "mitsuba-table", str(tmp_path / "measured.xml"))
    assert "cannot export" in state.status and "is also an input" in state.status
    assert state.dialogs.confirm_export is None
    assert source.read_bytes() == b"a measured table"
    (tmp_path / "folder.xml").mkdir()
    fitted.finish_export_path(state, "mitsuba", str(tmp_path / "folder.xml"))
    assert "cannot export" in state.status and "folder" in state.status
    assert state.dialogs.confirm_export is None
    os.mkfifo(tmp_path / "pipe.gltf")
    fitted.finish_export_path(state, "gltf", str(tmp_path / "pipe.gltf"))
    assert "cannot export" in state.status and "FIFO" in state.status
    # An existing regular file is a question, not an error.
    existing = tmp_path / "old.xml"
    existing.write_text("old")
    fitted.finish_export_path(state, "mitsuba", str(existing))
    assert state.dialogs.confirm_export == ("mitsuba", str(existing))


def test_an_edit_may_target_what_its_slider_spans() -> None:
    from brdfedit.gui import reach

    snap = dataclasses.replace(
        _snapshot("s", {}), reachable={"glossy": (-1e-12, 1.3), "bright": (-0.2, 0.8)}
    )
    # Round-off of the range search does not widen [0, 1]; a reach beyond it does.
    assert reach.target_range(snap, "glossy") == (0.0, 1.3)
    assert reach.target_range(snap, "bright") == (-0.2, 1.0)
    assert reach.target_range(snap, "metallic") == (0.0, 1.0)  # no range known
    assert reach.target_range(None, "glossy") == (0.0, 1.0)
    # The slider also shows an off-scale value; an on-scale one changes nothing.
    assert reach.slider_range(snap, "glossy", 1.5) == (0.0, 1.5)
    assert reach.slider_range(snap, "glossy", 0.5) == (0.0, 1.3)
