"""The Library's "My materials": the collection as the panel sees it, and its thumbnails
cached in the collection folder (no window needed: ``ctx=None`` gives CPU previews).

The expectations: the entries and statuses follow from the files the test made and
changed; a thumbnail is the preview of that very file's table
(:func:`brdfedit.gui.backend.lookup_preview` of it, computed here), read back from the
PNG the collection caches.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

from brdfedit import config, merl, nbrdf
from brdfedit.collection import Collection
from brdfedit.gui import backend, library


@pytest.fixture(scope="module")
def material(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("mine") / "bronze.binary"
    merl.write(path, nbrdf.decode(config.merl_nbrdf_dir() / "alum-bronze.h5"))
    return path


def test_collection_view_adds_in_background_and_marks_changes(
    material: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(library, "_STATUS_EVERY", 0.0)
    view = library.CollectionView(tmp_path / "coll")
    assert view.items() == []
    assert view.add([str(material)])
    view.wait(300)
    assert view.message == "1 added, 0 refreshed, 0 already there"
    ((entry, status),) = view.items("bronze")
    assert (entry.path, status) == (str(material), "ok")
    assert view.items("felt") == []
    st = material.stat()
    os.utime(material, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    try:
        assert [s for _, s in view.items()] == ["changed"]
    finally:
        os.utime(material, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert [s for _, s in view.items()] == ["ok"]


def test_collection_thumbnail_is_cached_in_the_collection(material: Path, tmp_path: Path) -> None:
    coll = Collection(tmp_path / "coll")
    coll.add([material])
    (entry,) = coll.entries
    thumbs = library.Thumbnails(None, folder=tmp_path / "cache")
    try:
        key = thumbs.add_entry(entry, coll)
        assert thumbs.texture_id(key) is None  # requested: made in the background
        deadline = time.monotonic() + 300
        while thumbs.step(50.0) == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        thumbs.stop()
    png = coll.thumbnail_path(entry)
    assert png.is_file() and png.parent == tmp_path / "coll" / "thumbnails"
    expected = backend.lookup_preview(
        np.asarray(merl.read(material).rgb, dtype=np.float32), library.THUMBNAIL_SIZE
    )
    assert np.array_equal(library._read_png(png), expected)
    # Another window finds it at once.
    again = library.Thumbnails(None, folder=tmp_path / "cache")
    assert again.texture_id(again.add_entry(entry, coll)) is not None
    assert not any((tmp_path / "cache").iterdir())  # presets' cache untouched
