"""Time the control space against raw memory and file IO of the same bytes, in one run.

Usage::

    .venv/bin/python benchmarks/bench_space.py [--recon] [--load] [--build]
        [--repeat N] [--file PATH.binary] [--preset NAME] [--dir DIR]

With no section flag, ``--recon`` and ``--load`` run (``--build`` takes a minute or
more and is opt-in). Sections and their goals (issue 2, point 7):

``--recon``
    Full-table reconstruction of an edited state: :meth:`Material.rgb_table` and
    :meth:`FastReconstructor.table` (float32, for display) and the float64
    :meth:`Space.reconstruct` used for saving, each against ``np.copyto`` between two
    preallocated arrays of the same dtype and size (a memory stream of the same number
    of bytes). Goal ≤ 3×.
``--load``
    :func:`merl.read` + :meth:`Space.project` of a 35 MB file against a plain
    ``np.fromfile`` of it (warm page cache). Goal ≤ 2×.
``--build``
    :func:`build_space` from the neural BRDFs into a temporary cache folder. Goal ≤ 60 s
    on 2 cores.

Every figure is the best (and median) of ``--repeat`` runs; the load average is printed
with each section, since other work on the machine slows everything down.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from bench_io import best_and_median, time_fromfile
from brdfedit import config, merl, nbrdf
from brdfedit.material import Material
from brdfedit.space import Space, build_space, load_space

__all__ = ["bench_build", "bench_load", "bench_recon", "main"]

Timing = tuple[float, float]


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} CPUs"


def _line(label: str, t: Timing) -> str:
    return f"  {label:<44} best {t[0] * 1e3:8.2f} ms   median {t[1] * 1e3:8.2f} ms"


def _ratio(label: str, t: Timing, base: Timing, goal: float) -> str:
    best, median = t[0] / base[0], t[1] / base[1]
    verdict = "meets" if best <= goal else "misses"
    return (
        f"  ratio {label:<38} best {best:6.2f}x   median {median:6.2f}x   ({verdict} <= {goal:g}x)"
    )


def _copy_timing(shape: tuple[int, ...], dtype: type, repeat: int) -> Timing:
    """np.copyto between two preallocated arrays (both touched first)."""
    src: np.ndarray = np.random.default_rng(0).random(shape).astype(dtype)
    dst = np.empty_like(src)
    np.copyto(dst, src)
    return best_and_median(lambda: np.copyto(dst, src), repeat)


def _source(args: argparse.Namespace) -> merl.MerlBRDF:
    if args.file is not None:
        return merl.read(args.file)
    return nbrdf.preset(args.preset)


def bench_recon(space: Space, source: merl.MerlBRDF, repeat: int) -> None:
    """Reconstruction of an edited state against a memory stream of the same bytes."""
    print(f"reconstruction ({_load()}):")
    material = Material(source=source, name="bench", space=space)
    result = material.edit({"glossy": 0.3})
    lab = material.lab
    weight = material.residual_weight
    print(
        f"  edited state: glossy -> {result.achieved.get('glossy', float('nan')):.3f}, "
        f"residual share kept {weight:.3f}"
    )
    table32 = material.rgb_table()
    fast = space.fast_reconstructor(material.projection)
    fast_plain = space.fast_reconstructor(None)
    out32 = np.zeros_like(table32)
    out32b = np.zeros_like(table32)

    def save_path() -> object:
        return space.reconstruct(lab, material.projection, weight, carry=source)

    # (label, short name for the ratio line, function, dtype of the result)
    runs: list[tuple[str, str, Callable[[], object], str]] = [
        (
            "Material.rgb_table (float32, display)",
            "rgb_table",
            lambda: material.rgb_table(out=out32),
            "f4",
        ),
        (
            "FastReconstructor.table, relative",
            "fast relative",
            lambda: fast.table(lab, weight, out=out32),
            "f4",
        ),
        (
            "FastReconstructor.table, 5 components",
            "fast 5 components",
            lambda: fast_plain.table(lab, out=out32b),
            "f4",
        ),
        ("Space.reconstruct (float64, save)", "reconstruct", save_path, "f8"),
        ("Material.to_merl (float64, save)", "to_merl", material.to_merl, "f8"),
    ]
    baselines = {
        "f4": _copy_timing(table32.shape, np.float32, repeat),
        "f8": _copy_timing(table32.shape, np.float64, repeat),
    }
    mb32 = table32.nbytes / 1e6
    print(_line(f"np.copyto float32 ({mb32:.1f} MB)", baselines["f4"]))
    print(_line(f"np.copyto float64 ({2 * mb32:.1f} MB)", baselines["f8"]))
    timings = []
    for label, short, fn, kind in runs:
        fn()  # warm: buffers, caches
        t = best_and_median(fn, repeat)
        timings.append((short, t, kind))
        print(_line(label, t))
    for short, t, kind in timings:
        print(_ratio(f"{short} / copyto {kind}", t, baselines[kind], 3.0))


def bench_load(space: Space, source: merl.MerlBRDF, folder: Path, repeat: int) -> None:
    """merl.read + Space.project of a file against np.fromfile of the same file."""
    print(f"load + project ({_load()}):")
    path = folder / "bench_space.binary"
    merl.write(path, source)
    size_mb = path.stat().st_size / 1e6

    def read_and_project() -> object:
        return space.project(merl.read(path))

    read_and_project()
    raw = time_fromfile(path, repeat)
    both = best_and_median(read_and_project, repeat)
    read = best_and_median(lambda: merl.read(path), repeat)
    table = merl.read(path)
    project = best_and_median(lambda: space.project(table), repeat)
    print(f"  file: {size_mb:.1f} MB, {table.n_valid:,} valid entries")
    print(_line("np.fromfile", raw))
    print(_line("merl.read", read))
    print(_line("Space.project", project))
    print(_line("merl.read + Space.project", both))
    print(_ratio("read + project / np.fromfile", both, raw, 2.0))


def bench_build(folder: Path) -> None:
    """The full build from the neural BRDFs, cached into a temporary folder."""
    print(f"build ({_load()}):")
    config.set_cache_dir(folder / "cache")
    try:
        start = time.perf_counter()
        built = build_space()
        took = time.perf_counter() - start
        start = time.perf_counter()
        built.save(config.cache_dir() / "space-bench.npz")
        saved = time.perf_counter() - start
    finally:
        config.set_cache_dir(None)
    tabulate = float(built.report.get("tabulate_seconds", float("nan")))
    pca = float(built.report.get("pca_seconds", float("nan")))
    print(
        f"  build_space: {took:.1f} s (tabulate {tabulate:.1f} s, PCA {pca:.1f} s)   "
        f"({'meets' if took <= 60 else 'misses'} <= 60 s)"
    )
    print(f"  saving it to the cache folder: {saved:.2f} s")
    print(f"  after the build: {_load()}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--recon", action="store_true", help="time full-table reconstruction")
    parser.add_argument("--load", action="store_true", help="time load + project of a file")
    parser.add_argument("--build", action="store_true", help="time the space build (slow)")
    parser.add_argument("--repeat", type=int, default=9, help="runs per figure (default 9)")
    parser.add_argument("--file", type=Path, help="a MERL .binary to use instead of a preset")
    parser.add_argument("--preset", default="blue-metallic-paint2", help="preset to use")
    parser.add_argument("--dir", type=Path, help="folder for the temporary files")
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")
    if not (args.recon or args.load or args.build):
        args.recon = args.load = True

    print(f"start: {_load()}")
    with tempfile.TemporaryDirectory(prefix="bench_space_", dir=args.dir) as tmp:
        folder = Path(tmp)
        if args.recon or args.load:
            start = time.perf_counter()
            space = load_space()
            print(
                f"space loaded in {time.perf_counter() - start:.2f} s ({space.n_entries:,} entries)"
            )
            source = _source(args)
            if args.recon:
                bench_recon(space, source, args.repeat)
            if args.load:
                bench_load(space, source, folder, args.repeat)
        if args.build:
            bench_build(folder)
    print(f"end: {_load()}")


if __name__ == "__main__":
    main()
