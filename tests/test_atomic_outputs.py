"""Atomic writes of every output other than MERL tables (issue 11, point 6, "untested").

Each writer is made to fail at the rename (the last step): the old file must stay as
it was, no temporary file may remain, and the error is one line. Then the write runs
for real and the file must be complete and read back.
"""

from __future__ import annotations

import errno
import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from brdfedit import fileio
from brdfedit.errors import InputError


def _fail_rename(*args: object, **kwargs: object) -> None:
    raise OSError(errno.EIO, "simulated failure at the rename")


def _no_temps(folder: Path) -> None:
    left = [p.name for p in folder.iterdir() if p.name.startswith(fileio.TEMP_PREFIX)]
    assert left == []


def _check_atomic(
    monkeypatch: pytest.MonkeyPatch, target: Path, write: Callable[[], object]
) -> None:
    """``write()`` writes ``target``: failing, it keeps the old content; then it works."""
    target.write_bytes(b"old content")
    with monkeypatch.context() as patch:
        patch.setattr(os, "replace", _fail_rename)
        patch.setattr(os, "link", _fail_rename)
        with pytest.raises(InputError, match="cannot write") as info:
            write()
    assert "\n" not in str(info.value)
    assert target.read_bytes() == b"old content"
    _no_temps(target.parent)
    write()
    assert target.read_bytes() != b"old content"
    _no_temps(target.parent)


def test_settings(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from brdfedit.gui import settings

    monkeypatch.setenv("BRDFEDIT_CONFIG", str(tmp_path))
    prefs = settings.Settings(exposure=1.5, recent=["a.binary"])
    _check_atomic(monkeypatch, settings.Settings.path(), prefs.save)
    loaded = settings.Settings.load()
    assert loaded.exposure == 1.5 and loaded.recent == ["a.binary"]


def test_autosave(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from brdfedit.gui import settings

    monkeypatch.setenv("BRDFEDIT_DATA", str(tmp_path))
    record = settings.Autosave(
        source="gray-plastic",
        history={"name": "g", "path": None, "index": 0,
                 "entries": [{"label": "open", "lab": [[0.0] * 3] * 5}]},
    )  # fmt: skip
    _check_atomic(monkeypatch, settings.autosave_path(), lambda: settings.write_autosave(record))
    back = settings.load_autosave()
    assert back is not None and back.source == "gray-plastic" and back.n_states == 1


def test_hull_ranges_cache(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from brdfedit import hull

    target = tmp_path / "hull-ranges-x.json"
    payload = json.dumps({"lo": [0.0], "hi": [1.0]})
    _check_atomic(monkeypatch, target, lambda: hull._atomic_write_text(target, payload))
    assert json.loads(target.read_text()) == {"lo": [0.0], "hi": [1.0]}


def test_space_cache(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from brdfedit import space

    built = space.load_space()
    target = tmp_path / "space-x.npz"
    _check_atomic(monkeypatch, target, lambda: built.save(target))
    again = space.Space.load(target)
    np.testing.assert_array_equal(again.median, built.median)


def test_thumbnail_cache(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from PIL import Image

    from brdfedit.gui import library

    target = tmp_path / "thumb.png"
    image = np.zeros((8, 8, 4), np.uint8)
    image[..., 0] = 200
    _check_atomic(monkeypatch, target, lambda: library._write_png(target, image))
    with Image.open(target) as picture:
        assert np.array_equal(np.asarray(picture), image)


def test_hdr_and_exr(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from brdfedit.render import environments as envs

    img = np.full((4, 8, 3), 0.5, np.float32)
    _check_atomic(monkeypatch, tmp_path / "e.hdr", lambda: envs.write_hdr(tmp_path / "e.hdr", img))
    assert np.allclose(envs.read_hdr(tmp_path / "e.hdr"), 0.5, rtol=0.01)
    _check_atomic(monkeypatch, tmp_path / "e.exr", lambda: envs.write_exr(tmp_path / "e.exr", img))
    assert np.array_equal(envs.read_exr(tmp_path / "e.exr"), img)


def test_render_outputs_all_or_nothing(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    # The picture and the linear image of one render: the second rename fails, so the
    # first is not left in place without its partner.
    png, lin = tmp_path / "r.png", tmp_path / "r.npy"
    real_replace = os.replace
    calls: list[str] = []

    def second_fails(src: str, dst: str) -> None:
        calls.append(os.fspath(dst))
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        real_replace(src, dst)

    def write_png(tmp: Path) -> None:
        tmp.write_bytes(b"png")

    def write_npy(tmp: Path) -> None:
        with tmp.open("wb") as fh:
            np.save(fh, np.zeros(3))

    monkeypatch.setattr(os, "replace", second_fails)
    with pytest.raises(InputError, match=r"r\.npy: cannot write: No space left"):
        fileio.write_files([(png, write_png), (lin, write_npy)], overwrite=True)
    _no_temps(tmp_path)
    assert [Path(c).name for c in calls] == ["r.png", "r.npy"]
    assert not png.exists() and not lin.exists()  # the first was taken back
    # With files there before, both keep their old content.
    png.write_bytes(b"old png")
    lin.write_bytes(b"old npy")
    calls.clear()
    with pytest.raises(InputError):
        fileio.write_files([(png, write_png), (lin, write_npy)], overwrite=True)
    assert png.read_bytes() == b"old png" and lin.read_bytes() == b"old npy"
    _no_temps(tmp_path)
