"""The user's collection: references (not copies) with cached coordinates, marked when
their file disappears or changes, and never used then.

Expectations are independent of the collection code: the coordinates are those the
space's own projection gives the file (``space.project(merl.read(f)).lab``), the statuses
follow from what the test did to the files, the list is read back as JSON.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from brdfedit import collection, config, merl, nbrdf
from brdfedit.collection import Collection, feasible_points
from brdfedit.space import load_space
from cli_helpers import one_line, run_main

pytestmark = pytest.mark.usefixtures("reset_overrides")

NAME = "alum-bronze"


@pytest.fixture(scope="module")
def materials(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of a .binary, an .h5 pair, an .h5 without its .json and a text file."""
    folder = tmp_path_factory.mktemp("mine")
    source = config.merl_nbrdf_dir() / NAME
    (folder / "sub").mkdir()
    shutil.copyfile(source.with_suffix(".h5"), folder / "sub" / "bronze.h5")
    shutil.copyfile(source.with_suffix(".json"), folder / "sub" / "bronze.json")
    shutil.copyfile(source.with_suffix(".h5"), folder / "orphan.h5")  # no .json beside it
    table = nbrdf.decode(source.with_suffix(".h5"))
    # A second, different material: the red channel halved (a real table, not a copy).
    rgb = table.rgb.copy()
    rgb[0] *= 0.5
    merl.write(folder / "redless.binary", merl.MerlBRDF.from_rgb(rgb))
    (folder / "notes.txt").write_text("not a material")
    return folder


@pytest.fixture
def coll_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "collection"
    monkeypatch.setenv(collection.COLLECTION_ENV, str(folder))
    return folder


def test_add_folder_references_with_coordinates(materials: Path, coll_dir: Path) -> None:
    status, out, err = run_main("collection", "add", str(materials), "--json")
    assert status == 0, err
    report = json.loads(out)
    added = sorted(Path(p).name for p in report["added"])
    assert added == ["bronze.h5", "redless.binary"]
    assert [Path(s["path"]).name for s in report["skipped"]] == ["orphan.h5"]
    assert "missing orphan.json" in report["skipped"][0]["reason"]
    # References, not copies: the collection folder holds its list only.
    assert sorted(p.name for p in coll_dir.iterdir()) == ["collection.json"]
    data = json.loads((coll_dir / "collection.json").read_text())
    space = load_space()
    for item in data["materials"]:
        assert item["path"] == os.path.abspath(item["path"])
        path = Path(item["path"])
        table = nbrdf.decode(path) if path.suffix == ".h5" else merl.read(path)
        assert np.allclose(item["lab"], space.project(table).lab, rtol=0, atol=1e-12)
        assert item["space"] == space.key
    # The collection's points are those coordinates, x = L / 100.
    paths, x = feasible_points()
    assert sorted(Path(p).name for p in paths) == added
    by_path = {m["path"]: np.array(m["lab"])[:, 0] / 100 for m in data["materials"]}
    for p, row in zip(paths, x, strict=True):
        assert np.array_equal(row, by_path[p])


def test_changed_and_missing_files_are_marked_and_unused(
    materials: Path, coll_dir: Path, tmp_path: Path
) -> None:
    mine = tmp_path / "copy"
    shutil.copytree(materials, mine)
    assert run_main("collection", "add", str(mine), "-q")[0] == 0
    assert len(feasible_points()[0]) == 2
    binary = mine / "redless.binary"
    st = binary.stat()
    os.utime(binary, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # "changed"
    (mine / "sub" / "bronze.json").unlink()  # its .h5 cannot be opened: "missing"
    status, out, err = run_main("collection", "list", "--json")
    assert status == 0, err
    statuses = {Path(m["path"]).name: m["status"] for m in json.loads(out)["materials"]}
    assert statuses == {"bronze.h5": "missing", "redless.binary": "changed"}
    assert feasible_points() == ((), pytest.approx(np.zeros((0, 5))))
    # refresh reads the changed one again; --prune forgets the missing one.
    status, out, err = run_main("collection", "refresh", "--prune", "--json")
    assert status == 0, err
    assert [Path(p).name for p in json.loads(out)["refreshed"]] == ["redless.binary"]
    entries = Collection.load().entries
    assert [Path(e.path).name for e in entries] == ["redless.binary"]
    assert entries[0].status(load_space().key) == "ok"
    assert [Path(p).name for p in feasible_points()[0]] == ["redless.binary"]


def test_search_remove_and_readd(materials: Path, coll_dir: Path) -> None:
    assert run_main("collection", "add", str(materials), "-q")[0] == 0
    status, out, _ = run_main("collection", "list", "--search", "red", "--json")
    assert [m["name"] for m in json.loads(out)["materials"]] == ["redless"]
    status, out, err = run_main("collection", "add", str(materials / "redless.binary"))
    assert status == 0 and "0 added" in out and "1 already there" in out, (out, err)
    status, out, err = run_main("collection", "remove", "redless")
    assert status == 0, err
    assert [e.name for e in Collection.load().entries] == ["bronze"]
    assert (materials / "redless.binary").is_file()  # the file itself is left alone
    status, _, err = run_main("collection", "remove", "redless")
    one_line(status, err, "redless", "not in the collection")


def test_bad_named_file_adds_nothing(materials: Path, coll_dir: Path) -> None:
    status, _, err = run_main(
        "collection", "add", str(materials / "redless.binary"), str(materials / "orphan.h5")
    )
    one_line(status, err, "orphan.h5", "missing orphan.json")
    assert not (coll_dir / "collection.json").exists()


def test_unreadable_list_is_one_line(coll_dir: Path) -> None:
    coll_dir.mkdir()
    (coll_dir / "collection.json").write_text("{broken")
    status, _, err = run_main("collection", "list")
    one_line(status, err, str(coll_dir / "collection.json"), "not a readable collection")
    # Edits do not fail on it: the collection is left out (and logged).
    assert feasible_points()[0] == ()
