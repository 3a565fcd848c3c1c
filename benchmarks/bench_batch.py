"""Speed-up of ``brdfedit batch`` with more workers, and the per-task overhead on Dask.

Run: ``.venv/bin/python benchmarks/bench_batch.py [--n 40] [--command gamut] [--keep-outputs]``

The inputs are the first N neural-BRDF files of the datasets (``merl_nbrdf/*.h5``, by
path, so each task decodes its file as a user's would be). The same batch
(``gamut --keep all`` by default) runs as a subprocess with ``--workers 1`` and with
``--workers 2`` into fresh folders; the wall times give the ratio, and the outputs are
compared byte for byte. Then the same tasks go to a local Dask cluster (2 worker
processes, 1 thread each, on 127.0.0.1) through ``--scheduler``, and the per-task
overhead is printed as (wall × workers − Σ task seconds) / N, the time a task costs
beyond its own work (scheduling, transfer, a worker's first imports), next to the same
figure for the process pool. The issue's goal: ratio ≥ 1.8 on a 2-core machine.
"""

from __future__ import annotations

import argparse
import filecmp
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from brdfedit import config


def run_batch(argv: list[str]) -> tuple[float, dict[str, object]]:
    """Wall seconds of ``brdfedit batch ARGV`` and its report."""
    out = Path(argv[argv.index("-o") + 1])
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "brdfedit.cli", "batch", *argv], capture_output=True, text=True
    )
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"batch failed ({proc.returncode}): {proc.stderr.strip()[-500:]}")
    return wall, json.loads((out / "batch-report.json").read_text())


def overhead(wall: float, workers: int, report: dict[str, object]) -> float:
    files = report["files"]
    assert isinstance(files, list)
    busy = sum(float(f["seconds"]) for f in files)
    return (wall * workers - busy) / len(files)


def same_outputs(a: Path, b: Path) -> bool:
    names = sorted(p.name for p in a.iterdir() if p.name != "batch-report.json")
    return names == sorted(p.name for p in b.iterdir() if p.name != "batch-report.json") and all(
        filecmp.cmp(a / n, b / n, shallow=False) for n in names
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=40, help="number of materials")
    parser.add_argument("--command", default="gamut", help="batch command (default gamut)")
    parser.add_argument("--no-dask", action="store_true", help="skip the Dask part")
    parser.add_argument("--keep-outputs", action="store_true", help="keep the output folders")
    args = parser.parse_args()
    options = ["--keep", "all"] if args.command == "gamut" else []
    inputs = [str(p) for p in sorted(config.merl_nbrdf_dir().glob("*.h5"))[: args.n]]
    root = Path(tempfile.mkdtemp(prefix="bench-batch-"))
    try:
        # A first, untimed call: the space and models are cached before anything is timed.
        run_batch([args.command, *options, inputs[0], "-o", str(root / "warm"), "--workers", "1"])
        walls: dict[int, float] = {}
        reports: dict[int, dict[str, object]] = {}
        for workers in (1, 2):
            out = root / f"w{workers}"
            walls[workers], reports[workers] = run_batch(
                [args.command, *options, *inputs, "-o", str(out), "--workers", str(workers)]
            )
            print(f"--workers {workers}: {walls[workers]:.1f} s for {len(inputs)} files")
        identical = same_outputs(root / "w1", root / "w2")
        print(f"speed-up --workers 2 / --workers 1: {walls[1] / walls[2]:.2f}x (goal >= 1.8)")
        print(f"outputs identical byte for byte: {identical}")
        print(f"per-task overhead, process pool: {overhead(walls[2], 2, reports[2]):.3f} s")
        if not args.no_dask:
            from dask.distributed import LocalCluster

            with LocalCluster(
                n_workers=2,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
            ) as cluster:
                wall, report = run_batch(
                    [
                        args.command,
                        *options,
                        *inputs,
                        "-o",
                        str(root / "dask"),
                        "--scheduler",
                        cluster.scheduler_address,
                    ]
                )
            print(f"--scheduler (LocalCluster, 2 processes): {wall:.1f} s")
            print(f"per-task overhead, Dask: {overhead(wall, 2, report):.3f} s")
            print(f"Dask outputs identical: {same_outputs(root / 'w1', root / 'dask')}")
    finally:
        if args.keep_outputs:
            print(f"outputs kept in {root}")
        else:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
