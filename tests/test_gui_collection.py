"""The Library's "My materials" in the running editor: a file dropped onto the panel joins
the collection (read back from the collection's list), and a click on its thumbnail
opens it."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import pytest

from brdfedit import collection, merl, nbrdf
from test_gui import _settled, _wait, gui, run_gui
from test_gui import user_dirs as user_dirs  # a fixture, re-exported for this module


@gui
def test_drop_onto_library_adds_and_click_opens(
    x_display: str, user_dirs: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(collection.COLLECTION_ENV, str(user_dirs / "collection"))
    path = user_dirs / "mine.binary"
    merl.write(path, nbrdf.preset("red-fabric"))
    seen: dict[str, Any] = {}

    def body(ctx: Any, state: Any) -> None:
        ctx.set_ref("//Library")
        ctx.mouse_move("My materials")  # a drop lands where the mouse is
        ctx.item_click("My materials")
        ctx.yield_(2)
        state.dialogs.dropped.append(str(path))
        _wait(
            ctx,
            lambda: (
                state.collection is not None
                and not state.collection.busy
                and bool(state.collection.collection().entries)
            ),
            300.0,
            "the drop to be added",
        )
        seen["message"] = state.collection.message
        seen["opened_by_drop"] = state.snap.source
        ctx.yield_(3)
        ident = hashlib.sha256(str(path).encode()).hexdigest()[:12]
        ctx.item_click(f"##mine-{ident}")
        _wait(ctx, lambda: _settled(state) and state.snap.source == str(path), 120.0, "the open")
        seen["name"] = state.snap.name

    run_gui(body)
    assert seen["message"] == "1 added, 0 refreshed, 0 already there"
    assert seen["opened_by_drop"] == "blue-fabric"  # the drop added, it did not open
    assert [e.path for e in collection.Collection.load().entries] == [str(path)]
    assert seen["name"] == "mine"
