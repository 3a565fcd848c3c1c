"""``brdfedit batch``: one command over many inputs, resumable, on a pool or on Dask.

Each batch output is compared with what the single command writes for that input (run
here, directly), byte for byte; the report is read back as JSON; a killed run is
checked for whole outputs only and resumed.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from brdfedit import batch, config, fileio
from cli_helpers import brdfedit_command, one_line, run_main

pytestmark = pytest.mark.usefixtures("reset_overrides")

PRESETS = ["alum-bronze", "gold-paint"]


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of one neural-BRDF pair and one broken .h5 (no .json)."""
    root = tmp_path_factory.mktemp("inputs")
    source = config.merl_nbrdf_dir() / "blue-fabric"
    shutil.copyfile(source.with_suffix(".h5"), root / "fabric.h5")
    shutil.copyfile(source.with_suffix(".json"), root / "fabric.json")
    shutil.copyfile(source.with_suffix(".h5"), root / "broken.h5")
    return root


@pytest.fixture(scope="module")
def single_info(folder: Path) -> dict[str, str]:
    """What ``brdfedit info X --json`` prints for each input, keyed by output name."""
    out = {}
    for spec in [*PRESETS, str(folder / "fabric.h5")]:
        status, text, err = run_main("info", spec, "--json")
        assert status == 0, err
        out[f"{Path(spec).stem}.json"] = text
    return out


def test_batch_info_outputs_report_and_resume(
    tmp_path: Path, folder: Path, single_info: dict[str, str]
) -> None:
    out = tmp_path / "out"
    status, _, err = run_main("batch", "info", *PRESETS, str(folder), "-o", str(out))
    assert status == 1, err  # broken.h5 failed, the others did not stop
    report = json.loads((out / "batch-report.json").read_text())
    by_name = {Path(r["input"]).name: r for r in report["files"]}
    assert {k: r["status"] for k, r in by_name.items()} == {
        "alum-bronze": "done",
        "gold-paint": "done",
        "broken.h5": "failed",
        "fabric.h5": "done",
    }
    assert "broken.h5" in by_name["broken.h5"]["error"]
    assert "missing broken.json" in by_name["broken.h5"]["error"]
    assert (report["done"], report["failed"], report["skipped"]) == (3, 1, 0)
    for name, expected in single_info.items():
        assert (out / name).read_text() == expected
    assert not (out / "broken.json").exists()
    # A second run skips what is done (files untouched) and retries only the failure.
    stamps = {p.name: p.stat().st_mtime_ns for p in out.glob("*.json")}
    status, _, err = run_main("batch", "info", *PRESETS, str(folder), "-o", str(out))
    assert status == 1
    report = json.loads((out / "batch-report.json").read_text())
    assert (report["done"], report["failed"], report["skipped"]) == (0, 1, 3)
    for name in single_info:
        assert (out / name).stat().st_mtime_ns == stamps[name]


def test_pool_and_dask_give_the_same_bytes(tmp_path: Path, single_info: dict[str, str]) -> None:
    pooled = tmp_path / "pool"
    status, _, err = run_main("batch", "info", *PRESETS, "-o", str(pooled), "--workers", "2")
    assert status == 0, err
    for name in ("alum-bronze.json", "gold-paint.json"):
        assert (pooled / name).read_text() == single_info[name]

    from dask.distributed import Client, LocalCluster

    with (
        LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=False,
            host="127.0.0.1",
            protocol="tcp://",
            dashboard_address=None,
        ) as cluster,
        Client(cluster),
    ):
        dasked = tmp_path / "dask"
        status, _, err = run_main(
            "batch", "info", *PRESETS, "-o", str(dasked), "--scheduler", cluster.scheduler_address
        )
    assert status == 0, err
    report = json.loads((dasked / "batch-report.json").read_text())
    assert report["where"].startswith("tcp://127.0.0.1:")
    for name in ("alum-bronze.json", "gold-paint.json"):
        assert (dasked / name).read_text() == single_info[name]


def test_missing_cluster_extra_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # None in sys.modules makes `import dask.distributed` raise ImportError.
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    status, _, err = run_main(
        "batch", "info", PRESETS[0], "-o", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:1"
    )
    one_line(status, err, "--scheduler", "'cluster' extra", "brdfedit[cluster]")


def test_batch_edit_reports_each_file(tmp_path: Path) -> None:
    out = tmp_path / "edited"
    status, _, err = run_main(
        "batch", "edit", "--set", "glossy=+0.05", "--hold", "bright", PRESETS[0], "-o", str(out)
    )
    assert status == 0, err
    (record,) = json.loads((out / "batch-report.json").read_text())["files"]
    result = record["result"]
    assert record["status"] == "done" and result["output"] == str(out / "alum-bronze.binary")
    assert set(result["reached"]) == {"glossy"}
    assert 0.0 <= result["residual_weight"] <= 1.0
    assert result["outside_merl_gamut"] is False
    # The same edit run alone writes the same bytes.
    alone = tmp_path / "alone.binary"
    status, _, err = run_main(
        "edit", PRESETS[0], "--set", "glossy=+0.05", "--hold", "bright", "-o", str(alone)
    )
    assert status == 0, err
    assert alone.read_bytes() == (out / "alum-bronze.binary").read_bytes()


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["batch", "info", "alum-bronze"], ["-o DIR"]),
        (["batch", "info", "-o", "{tmp}/o"], ["give the inputs"]),
        (["batch", "edit", "--bogus", "alum-bronze", "-o", "{tmp}/o"], ["unknown option --bogus"]),
        (["batch", "info", "{tmp}/*.none", "-o", "{tmp}/o"], ["matches no file"]),
        (["batch", "info", "alum-bronze", "-o", "{tmp}/o", "--workers", "0"], ["--workers 0"]),
        (["batch", "export", "alum-bronze", "-o", "{tmp}/o"], ["--to"]),
        (
            ["batch", "info", "alum-bronze", "{tmp}/a/alum-bronze.binary", "-o", "{tmp}/o"],
            ["would both write"],
        ),
    ],
)
def test_bad_batch_is_one_line_and_writes_nothing(
    tmp_path: Path, argv: list[str], needles: list[str]
) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "alum-bronze.binary").write_bytes(b"")
    status, _, err = run_main(*[a.replace("{tmp}", str(tmp_path)) for a in argv])
    one_line(status, err, *needles)
    assert not (tmp_path / "o").exists()


def test_killed_run_leaves_whole_outputs_and_resumes(tmp_path: Path) -> None:
    names = ["alum-bronze", "gold-paint", "blue-fabric", "pink-felt"]
    out = tmp_path / "out"
    argv = [*brdfedit_command(), "batch", "info", *names, "-o", str(out), "--workers", "1"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and not any(out.glob("*-*.json")):
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
    finished = {p.name for p in out.glob("*.json")} - {"batch-report.json"}
    assert finished, "no output appeared before the kill"
    for path in out.iterdir():
        if path.name.startswith(fileio.TEMP_PREFIX) or path.name == "batch-report.json":
            continue
        json.loads(path.read_text())  # whole: parses
    stamps = {n: (out / n).stat().st_mtime_ns for n in finished}
    status, _, err = run_main("batch", "info", *names, "-o", str(out))
    assert status == 0, err
    report = json.loads((out / "batch-report.json").read_text())
    skipped = {Path(r["output"]).name for r in report["files"] if r["status"] == "skipped"}
    assert skipped == finished
    assert {n: (out / n).stat().st_mtime_ns for n in finished} == stamps
    assert report["done"] == len(names) - len(finished)


def test_expand_folders_and_globs(tmp_path: Path) -> None:
    (tmp_path / "d" / "e").mkdir(parents=True)
    for rel in ("d/a.binary", "d/e/b.h5", "d/e/b.json", "d/c.txt", "top.binary"):
        (tmp_path / rel).write_bytes(b"")
    got = batch.expand(
        [str(tmp_path / "d"), str(tmp_path / "*.binary"), "gold-paint"], (".binary", ".h5")
    )
    assert [os.path.relpath(p, tmp_path) if os.sep in p else p for p in got] == [
        "d/a.binary",
        "d/e/b.h5",
        "top.binary",
        "gold-paint",
    ]


def test_interrupt_inside_a_task_stops_the_batch(monkeypatch: pytest.MonkeyPatch) -> None:
    from brdfedit import cli

    task = batch.plan("info", [], ["alum-bronze"], "out").todo[0]
    for status, raised in ((130, KeyboardInterrupt), (143, cli.Terminated)):
        monkeypatch.setattr(cli, "main", lambda argv, s=status: s)
        with pytest.raises(raised):
            batch.run_task(task)
    # An ordinary failure is a record, not an exception.
    monkeypatch.setattr(cli, "main", lambda argv: 2)
    assert batch.run_task(task)["status"] == "failed"


def test_forked_worker_makes_its_own_block_pool() -> None:
    from brdfedit import _blas

    threads = _blas.N_THREADS
    inherited = _blas._pool()
    try:
        batch._init_worker(1)
        assert _blas.N_THREADS == 1
        assert _blas._pool() is not inherited
    finally:
        _blas.N_THREADS = threads
        _blas._pool().shutdown(wait=False)
        _blas._pool.cache_clear()
        inherited.shutdown(wait=False)
