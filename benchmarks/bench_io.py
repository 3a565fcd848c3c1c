"""Time MERL file IO against raw numpy IO of the same bytes, in the same run.

Usage::

    .venv/bin/python benchmarks/bench_io.py [--file PATH.binary] [--repeat N] [--dir DIR]

Without ``--file`` a random 35 MB table (with some unmeasured entries) is written to a
temporary folder. Reads are timed warm (the file is in the page cache after the first
read), so the ratio measures the reader's own overhead: header and size checks, the
finiteness check, the reshape (:func:`brdfedit.merl.read` reads blocks over two
threads, so it can beat one ``np.fromfile``). The two reads are timed alternately, so
both see the same load from other work on the machine; the load average is printed.
``merl.write`` is atomic and fsyncs; it is compared with a plain ``tofile`` and with
``tofile`` + fsync.

:func:`time_read` and :func:`time_fromfile` are meant for reuse by other benchmarks
(e.g. load + project).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from brdfedit import merl

__all__ = [
    "best_and_median",
    "interleaved",
    "time_fromfile",
    "time_read",
    "time_tofile",
    "time_write",
]


def best_and_median(fn: Callable[[], object], repeat: int = 7) -> tuple[float, float]:
    """Best and median wall time of ``fn()`` over ``repeat`` calls, in seconds."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times), statistics.median(times)


def interleaved(fns: list[Callable[[], object]], repeat: int = 7) -> list[tuple[float, float]]:
    """(best, median) seconds of each of ``fns``, called in turn ``repeat`` times."""
    for fn in fns:
        fn()
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeat):
        for fn, sink in zip(fns, times, strict=True):
            start = time.perf_counter()
            fn()
            sink.append(time.perf_counter() - start)
    return [(min(t), statistics.median(t)) for t in times]


def time_read(path: str | os.PathLike[str], repeat: int = 7) -> tuple[float, float]:
    """(best, median) seconds of :func:`brdfedit.merl.read` of ``path`` (warm cache)."""
    merl.read(path)  # warm the page cache
    return best_and_median(lambda: merl.read(path), repeat)


def time_fromfile(path: str | os.PathLike[str], repeat: int = 7) -> tuple[float, float]:
    """(best, median) seconds of a plain ``np.fromfile`` of the same file's doubles."""
    np.fromfile(path, dtype="<f8", offset=merl.HEADER_BYTES)
    return best_and_median(lambda: np.fromfile(path, dtype="<f8", offset=merl.HEADER_BYTES), repeat)


def time_write(folder: Path, brdf: merl.MerlBRDF, repeat: int = 7) -> tuple[float, float]:
    """(best, median) seconds of :func:`brdfedit.merl.write` into ``folder``."""
    out = folder / "bench_write.binary"
    return best_and_median(lambda: merl.write(out, brdf), repeat)


def time_tofile(
    folder: Path, data: np.ndarray, repeat: int = 7, *, fsync: bool = False
) -> tuple[float, float]:
    """(best, median) seconds of a raw ``tofile`` of ``data`` (optionally fsynced)."""
    out = folder / "bench_raw.bin"

    def write() -> None:
        with out.open("wb") as fh:
            data.tofile(fh)
            if fsync:
                fh.flush()
                os.fsync(fh.fileno())

    return best_and_median(write, repeat)


def _random_table(seed: int = 0) -> merl.MerlBRDF:
    rng = np.random.default_rng(seed)
    stored = rng.lognormal(0.0, 2.0, size=(3, *merl.SHAPE))
    stored[:, rng.random(merl.SHAPE) < 0.05] = -1.0
    return merl.MerlBRDF(stored=stored)


def _line(label: str, t: tuple[float, float]) -> str:
    return f"  {label:<28} best {t[0] * 1e3:8.2f} ms   median {t[1] * 1e3:8.2f} ms"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--file", type=Path, help="an existing MERL .binary to time")
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--dir", type=Path, help="folder for the temporary files")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="bench_io_", dir=args.dir) as tmp:
        folder = Path(tmp)
        if args.file is not None:
            path = args.file
            brdf = merl.read(path)
        else:
            brdf = _random_table()
            path = folder / "random.binary"
            merl.write(path, brdf)
        size_mb = path.stat().st_size / 1e6
        print(f"file: {'random table' if args.file is None else path} ({size_mb:.1f} MB)")

        read, raw = interleaved(
            [
                lambda: merl.read(path),
                lambda: np.fromfile(path, dtype="<f8", offset=merl.HEADER_BYTES),
            ],
            args.repeat,
        )
        one, five, fifteen = os.getloadavg()
        print(f"read (warm page cache; load average {one:.2f} {five:.2f} {fifteen:.2f}):")
        print(_line("merl.read", read))
        print(_line("np.fromfile", raw))
        print(
            f"  ratio merl.read / np.fromfile: best {read[0] / raw[0]:.2f}x, "
            f"median {read[1] / raw[1]:.2f}x"
        )

        data = np.ascontiguousarray(brdf.stored, dtype="<f8")
        write = time_write(folder, brdf, args.repeat)
        plain = time_tofile(folder, data, args.repeat)
        synced = time_tofile(folder, data, args.repeat, fsync=True)
        print("write:")
        print(_line("merl.write (atomic, fsync)", write))
        print(_line("tofile", plain))
        print(_line("tofile + fsync", synced))
        print(
            f"  ratio merl.write / tofile: best {write[0] / plain[0]:.2f}x, "
            f"median {write[1] / plain[1]:.2f}x"
        )
        print(
            f"  ratio merl.write / (tofile + fsync): best {write[0] / synced[0]:.2f}x, "
            f"median {write[1] / synced[1]:.2f}x"
        )


if __name__ == "__main__":
    main()
