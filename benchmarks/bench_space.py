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
ratio. The stream runs as the kernels do, in blocks over the same two threads (so
both need the same cores; on an idle machine it is no slower than one copy, which is
printed too). Step and streams are timed alternately, so all see the same load from
other work on the machine. Sections and their goals (issue 12, point 5):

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

After the display reconstruction and after read + project, a lower bound is printed
for a kernel whose memory traffic, per-value math and fresh result pages do not
overlap: the stream, plus the same number of exp (display) or log (projection) values
computed in cache over the two threads, plus the cost of new pages for the arrays the
step returns (the display writes into reused buffers; a projection returns the table,
z − μ and the flags, about 71 MB the kernel has to zero first). It shows how much of a
step's distance to its goal is arithmetic and page zeroing rather than traffic.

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
from brdfedit._blas import for_blocks
from brdfedit.material import Material
from brdfedit.space import N_COMPONENTS, Space, build_space, load_space

__all__ = ["bench_build", "bench_load", "bench_recon", "main"]

Timing = tuple[float, float]
#: Bytes per block of the threaded stream (about a kernel block's traffic).
_STREAM_BLOCK = 1 << 19


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} CPUs"


def _line(label: str, t: Timing) -> str:
    return f"  {label:<44} best {t[0] * 1e3:8.2f} ms   median {t[1] * 1e3:8.2f} ms"


def _interleaved_all(fns: list[Callable[[], object]], repeat: int) -> list[Timing]:
    """(best, median) of each of ``fns``, run in turn ``repeat`` times."""
    for f in fns:
        f()
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeat):
        for f, sink in zip(fns, times, strict=True):
            start = time.perf_counter()
            f()
            sink.append(time.perf_counter() - start)
    return [(min(t), float(np.median(t))) for t in times]


def _interleaved(
    fn: Callable[[], object], base: Callable[[], object], repeat: int
) -> tuple[Timing, Timing]:
    """(best, median) of ``fn`` and of ``base``, run alternately ``repeat`` times each."""
    t_fn, t_base = _interleaved_all([fn, base], repeat)
    return t_fn, t_base


def _stream(total_bytes: int, threads: bool = True) -> Callable[[], object]:
    """A copy that reads and writes ``total_bytes`` in all (both buffers touched first).

    With ``threads``, the copy runs as the kernels do: blocks shared by the same two
    threads (:func:`brdfedit._blas.for_blocks`), so that the step and its yardstick
    need the same cores; else one ``np.copyto``.
    """
    half = max(total_bytes // 2, 1)
    src = np.random.default_rng(0).integers(0, 255, half, dtype=np.uint8)
    dst = np.empty_like(src)
    if not threads:
        return lambda: np.copyto(dst, src)

    def block(s: int, e: int) -> None:
        np.copyto(dst[s:e], src[s:e])

    return lambda: for_blocks(block, half, _STREAM_BLOCK)


def _compare(
    label: str, fn: Callable[[], object], nbytes: int, goal: float | None, repeat: int
) -> Timing:
    """Time ``fn`` against the two-thread and the one-thread stream of ``nbytes``,
    alternately; print all three and the ratios (the goal is judged on the first)."""
    t, two, one = _interleaved_all([fn, _stream(nbytes), _stream(nbytes, False)], repeat)
    print(_line(label, t))
    print(_line(f"  stream of the same {nbytes / 1e6:.1f} MB, 2 threads", two))
    print(_line("  the same, one np.copyto", one))
    best, median = t[0] / two[0], t[1] / two[1]
    verdict = "" if goal is None else f"   ({'meets' if best <= goal else 'misses'} <= {goal:g}x)"
    label_ratio = "  ratio to the stream (2 threads)"
    print(f"  {label_ratio:<44} best {best:6.2f}x   median {median:6.2f}x{verdict}")
    print(
        f"  {'  ratio to one np.copyto':<44} best {t[0] / one[0]:6.2f}x   "
        f"median {t[1] / one[1]:6.2f}x"
    )
    return t


def _fresh(nbytes: int) -> Callable[[], object]:
    """New memory of ``nbytes``, touched once per page over the two threads: what a
    step pays, beyond the stream, for the arrays it returns (the kernel must zero every
    new page; the stream's buffers are touched before it is timed)."""
    page = 4096

    def run() -> object:
        buf = np.empty(max(nbytes, 1), dtype=np.uint8)

        def block(s: int, e: int) -> None:
            buf[s:e:page] = 0

        for_blocks(block, buf.size, _STREAM_BLOCK)
        return buf

    return run


def _math(ufunc: np.ufunc, dtype: type[np.floating], count: int) -> Callable[[], object]:
    """``ufunc`` over ``count`` values in cache-sized blocks over the two threads: the
    per-value transcendental work of a step (a log per projected value, an exp per
    reconstructed one), with no memory traffic to speak of."""
    block = _STREAM_BLOCK // np.dtype(dtype).itemsize
    values = np.linspace(0.5, 1.5, block, dtype=dtype)
    outs = [np.empty_like(values) for _ in range(2)]

    def run() -> object:
        def one(s: int, e: int) -> None:
            ufunc(values[: e - s], out=outs[(s // block) % 2][: e - s])

        return for_blocks(one, count, block)

    return run


def _floor(
    label: str, nbytes: int, fresh_bytes: int, math: Callable[[], object], repeat: int
) -> None:
    """Print what a step costs at least if its memory traffic, its new pages and its
    per-value math do not overlap, next to the stream alone."""
    fns = [_stream(nbytes), math] + ([_fresh(fresh_bytes)] if fresh_bytes else [])
    stream, work, *fresh = _interleaved_all(fns, repeat)
    print(f"  {label}, at least:")
    print(_line("    its per-value math alone", work))
    floor = stream[0] + work[0]
    if fresh:
        print(_line(f"    new pages for its {fresh_bytes / 1e6:.1f} MB of results", fresh[0]))
        floor += fresh[0][0]
    print(
        f"  {'  stream + math' + (' + new pages' if fresh else ''):<44} best "
        f"{floor * 1e3:8.2f} ms = {floor / stream[0]:.2f}x the stream (the goal's scale)"
    )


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
        _compare(label, fn, nbytes, goal, repeat)
    # The display tables are written into reused buffers: no new pages, one e^x each.
    _floor("display", fast.streamed_bytes(weight), 0, _math(np.expm1, np.float32, 3 * grid), repeat)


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
    _compare("merl.read", lambda: merl.read(path), 2 * size, None, repeat)
    _compare("Space.project", lambda: space.project(table), project_bytes, None, repeat)
    _compare("merl.read + Space.project", read_and_project, both_bytes, 2.0, repeat)
    _compare(
        "Space.read_project (one pass)", lambda: space.read_project(path), fused_bytes, 2.0, repeat
    )
    # New pages: the table, z − μ (float64 each) and the flags; one log per value.
    _floor(
        "read + project",
        both_bytes,
        2 * 3 * merl.N_ENTRIES * 8 + merl.N_ENTRIES,
        _math(np.log, np.float64, 3 * merl.N_ENTRIES),
        repeat,
    )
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
