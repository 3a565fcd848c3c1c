"""Time the control space against raw memory and file IO of the same bytes, in one run.

Usage::

    .venv/bin/python benchmarks/bench_space.py [--recon] [--load] [--build]
        [--repeat N] [--file PATH.binary] [--preset NAME] [--dir DIR]

With no section flag, ``--recon`` and ``--load`` run (``--build`` takes a minute or
more and is opt-in).

The yardstick of each step is the memory traffic it cannot avoid: the bytes it must
read (its inputs, once) and write (its result, once). Next to each step the benchmark
times a *stream* of the same bytes, an ``np.copyto`` between two preallocated byte
buffers of half that total each (a copy reads and writes its size), and prints the
ratio. Step and stream are timed alternately, so both see the same load from other
work on the machine. Sections and their goals (issue 12, point 5):

``--recon``
    Full-table reconstruction of an edited state for display,
    :meth:`Material.rgb_table` / :meth:`FastReconstructor.table` (float32; reads the
    basis, the source's values and offsets, and its residual when part of it is
    dropped; writes the table), goal ≤ 1.5× the stream; and the float64 save paths
    :meth:`Space.reconstruct` / :meth:`Material.to_merl` (reported, no goal).
``--load``
    :func:`merl.read` + :meth:`Space.project` of a 35 MB file (reads the file, the
    table it wrote and the grid constants; writes the table, z − μ on the grid and the
    measured flags), and the same in one pass, :meth:`Space.read_project` (the table
    is written, not read back: :meth:`Space.project_streamed_bytes`); goal ≤ 2× the
    stream; also shown against a plain ``np.fromfile`` of the file (warm page cache),
    the yardstick the issue's table used.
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

from brdfedit import config, merl, nbrdf
from brdfedit.material import Material
from brdfedit.space import N_COMPONENTS, Space, build_space, load_space

__all__ = ["bench_build", "bench_load", "bench_recon", "main"]

Timing = tuple[float, float]


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} CPUs"


def _line(label: str, t: Timing) -> str:
    return f"  {label:<44} best {t[0] * 1e3:8.2f} ms   median {t[1] * 1e3:8.2f} ms"


def _interleaved(
    fn: Callable[[], object], base: Callable[[], object], repeat: int
) -> tuple[Timing, Timing]:
    """(best, median) of ``fn`` and of ``base``, run alternately ``repeat`` times each."""
    fn()
    base()
    t_fn, t_base = [], []
    for _ in range(repeat):
        for f, sink in ((fn, t_fn), (base, t_base)):
            start = time.perf_counter()
            f()
            sink.append(time.perf_counter() - start)
    return (min(t_fn), float(np.median(t_fn))), (min(t_base), float(np.median(t_base)))


def _stream(total_bytes: int) -> Callable[[], object]:
    """A copy that reads and writes ``total_bytes`` in all (both buffers touched first)."""
    half = max(total_bytes // 2, 1)
    src = np.random.default_rng(0).integers(0, 255, half, dtype=np.uint8)
    dst = np.empty_like(src)
    return lambda: np.copyto(dst, src)


def _report(label: str, t: Timing, base: Timing, nbytes: int, goal: float | None) -> None:
    print(_line(label, t))
    print(_line(f"  stream of the same {nbytes / 1e6:.1f} MB", base))
    best, median = t[0] / base[0], t[1] / base[1]
    verdict = "" if goal is None else f"   ({'meets' if best <= goal else 'misses'} <= {goal:g}x)"
    print(f"  {'  ratio to the stream':<44} best {best:6.2f}x   median {median:6.2f}x{verdict}")


def _source(args: argparse.Namespace) -> merl.MerlBRDF:
    if args.file is not None:
        return merl.read(args.file)
    return nbrdf.preset(args.preset)


def bench_recon(space: Space, source: merl.MerlBRDF, repeat: int) -> None:
    """Reconstruction of an edited state against a stream of the same bytes."""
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
    out_rgba = fast.table_rgba(lab, weight)
    proj = material.projection
    n, k = space.basis.shape
    grid = merl.N_ENTRIES
    # The save path reads the basis, the source's values, residual and weights and the
    # carried table; it writes the full float64 table.
    save_bytes = 8 * (n * k + 3 * n + 3 * n + n + 3 * grid) + 8 * 3 * grid
    _ = proj.residual  # derived once per material, not per save

    def save_path() -> object:
        return space.reconstruct(lab, proj, weight, carry=source)

    runs: list[tuple[str, Callable[[], object], int, float | None]] = [
        (
            "Material.rgb_table (float32, display)",
            lambda: material.rgb_table(out=out32),
            fast.streamed_bytes(weight),
            1.5,
        ),
        (
            "FastReconstructor.table, whole residual",
            lambda: fast.table(lab, 1.0, out=out32),
            fast.streamed_bytes(1.0),
            1.5,
        ),
        (
            "FastReconstructor.table_rgba (texture data)",
            lambda: fast.table_rgba(lab, weight, out=out_rgba),
            fast.streamed_bytes(weight, rgba=True),
            1.5,
        ),
        (
            f"FastReconstructor.table, {N_COMPONENTS} components",
            lambda: fast_plain.table(lab, out=out32),
            fast_plain.streamed_bytes(),
            1.5,
        ),
        ("Space.reconstruct (float64, save)", save_path, save_bytes, None),
        ("Material.to_merl (float64, save)", material.to_merl, save_bytes, None),
    ]
    for label, fn, nbytes, goal in runs:
        t, base = _interleaved(fn, _stream(nbytes), repeat)
        _report(label, t, base, nbytes, goal)


def bench_load(space: Space, source: merl.MerlBRDF, folder: Path, repeat: int) -> None:
    """merl.read + Space.project of a file against a stream of the same bytes."""
    print(f"load + project ({_load()}):")
    path = folder / "bench_space.binary"
    merl.write(path, source)
    size = path.stat().st_size

    def read_and_project() -> object:
        return space.project(merl.read(path))

    read_and_project()
    table = merl.read(path)
    print(f"  file: {size / 1e6:.1f} MB, {table.n_valid:,} valid entries")
    # Space.project reads the table and the grid constants (weights, offsets, basis)
    # and writes z − μ and the measured flags; merl.read reads the file and writes the
    # table. Read in one pass, the table is written but not read back.
    project_bytes = space.project_streamed_bytes()
    both_bytes = 2 * size + project_bytes
    fused_bytes = space.project_streamed_bytes(with_file=True)
    t, base = _interleaved(lambda: merl.read(path), _stream(2 * size), repeat)
    _report("merl.read", t, base, 2 * size, None)
    t, base = _interleaved(lambda: space.project(table), _stream(project_bytes), repeat)
    _report("Space.project", t, base, project_bytes, None)
    t, base = _interleaved(read_and_project, _stream(both_bytes), repeat)
    _report("merl.read + Space.project", t, base, both_bytes, 2.0)
    t_fused, base = _interleaved(lambda: space.read_project(path), _stream(fused_bytes), repeat)
    _report("Space.read_project (one pass)", t_fused, base, fused_bytes, 2.0)
    t, raw = _interleaved(
        read_and_project,
        lambda: np.fromfile(path, dtype="<f8", offset=merl.HEADER_BYTES),
        repeat,
    )
    print(_line("np.fromfile of the file (warm page cache)", raw))
    print(
        f"  {'  ratio read + project / np.fromfile':<44} best {t[0] / raw[0]:6.2f}x   "
        f"median {t[1] / raw[1]:6.2f}x"
    )
    proj = space.project(table)
    start = time.perf_counter()
    space.fast_reconstructor(proj, table)
    print(
        f"  then, once per material: residual and display arrays "
        f"{(time.perf_counter() - start) * 1e3:.1f} ms"
    )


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
