"""Autosave recovery after a real kill (issue 11, point 6).

A window process of its own (the editor driven by the ImGui test engine) makes an edit,
waits until the autosave holds it, and is killed with SIGKILL: no exit hook runs. The
editor, opened again on the same settings and data folders, offers the edits back;
recovering them gives the attribute values that were set.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import pytest

from test_gui import _settled, _wait, gui, run_gui, user_dirs

__all__ = ["user_dirs"]  # a fixture used from test_gui

#: The edit the killed window makes: attribute → normalised value.
EDITS = {"glossy": 0.8, "bright": 0.6}
#: How close a recovered attribute must come to the value that was set.
ATTRIBUTE_TOL = 0.01
#: Longest wait for the killed window to open, edit and autosave, seconds.
EDIT_TIMEOUT_S = 900.0

#: The window process: edit (locking each edited attribute, so later edits hold it), wait
#: for the autosave, say so, then keep running.
CHILD = textwrap.dedent(
    """
    import json, os, sys
    from test_gui import _settled, _slider, _wait, run_gui
    from brdfedit.gui import settings

    edits = json.loads(sys.argv[1])
    marker = sys.argv[2]

    def body(ctx, state):
        for n, (key, value) in enumerate(edits.items()):
            ctx.item_input_value(_slider(key), value)
            _wait(ctx, lambda: _settled(state) and len(state.snap.history) == n + 2,
                  120.0, "the edit")
            ctx.item_check(f"//Attributes/##lock-{key}")  # held by the next edits
        states = len(state.snap.history)
        def saved():
            record = settings.load_autosave()
            return record is not None and record.n_states == states
        _wait(ctx, saved, 60.0, "the autosave")
        tmp = marker + ".tmp"
        with open(tmp, "w") as f:
            json.dump({"attributes": state.snap.attributes, "pid": os.getpid()}, f)
        os.replace(tmp, marker)
        while True:  # until killed
            ctx.yield_()

    run_gui(body, autosave=True)
    """
)


@gui
def test_edits_are_offered_back_after_sigkill(x_display: str, user_dirs: Path) -> None:
    from brdfedit.gui import settings as gui_settings

    marker = user_dirs / "edited.json"
    env = dict(os.environ)
    tests = str(Path(__file__).resolve().parent)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (tests, env.get("PYTHONPATH")) if p)
    log = user_dirs / "window.log"
    with open(log, "wb") as out:
        child = subprocess.Popen(
            [sys.executable, "-c", CHILD, json.dumps(EDITS), str(marker)],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    try:
        deadline = time.monotonic() + EDIT_TIMEOUT_S
        while not marker.exists():
            if child.poll() is not None:
                raise AssertionError(f"the window exited early: {log.read_text()[-2000:]}")
            if time.monotonic() > deadline:
                raise AssertionError("the window did not edit and autosave in time")
            time.sleep(0.2)
        edited = json.loads(marker.read_text())
        os.kill(child.pid, signal.SIGKILL)
        assert child.wait(timeout=30) == -signal.SIGKILL
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(timeout=30)
    for key, value in EDITS.items():
        assert edited["attributes"][key] == pytest.approx(value, abs=ATTRIBUTE_TOL), key
    record = gui_settings.load_autosave()
    assert record is not None and record.source == "blue-fabric"
    assert record.n_states == len(EDITS) + 1

    seen: dict[str, Any] = {}

    def restore(ctx: Any, state: Any) -> None:
        _wait(ctx, lambda: state.dialogs.recover is not None, 60.0, "the recovery question")
        seen["offered"] = state.dialogs.recover
        ctx.yield_(3)
        ctx.set_ref("//Recover edits?")
        ctx.item_click("Recover")
        _wait(
            ctx,
            lambda: _settled(state) and len(state.snap.history) == len(EDITS) + 1,
            120.0,
            "the recovery",
        )
        seen["attributes"] = dict(state.snap.attributes)
        seen["dirty"] = state.snap.dirty

    run_gui(restore, source=None, autosave=True)
    assert seen["offered"].n_states == len(EDITS) + 1
    assert seen["dirty"]
    for key, value in EDITS.items():
        assert seen["attributes"][key] == pytest.approx(value, abs=ATTRIBUTE_TOL), key
        assert seen["attributes"][key] == pytest.approx(edited["attributes"][key], abs=1e-6)
