"""Renderer speed: progressive frames per second, time to a converged still, re-upload.

Run: ``.venv/bin/python benchmarks/bench_render.py [--quick]``

Prints, for the GL renderer at hand (Mesa llvmpipe on a CPU-only machine):

1. progressive image-based-lighting passes per second at 1280×720 (teapot and sphere
   in the studio, a glossy table; one environment + one BRDF-lobe sample per pixel
   per pass, plus one variant with 4 sample pairs per pass);
2. time to a converged 1024×1024 still of a glossy sphere in the studio, where
   *converged* means the picture at N samples differs from the one at N/2 by less
   than 1 level of 255 (RMS over the sphere's pixels, display space);
3. material re-upload time (``Renderer.set_material``) for a float64 MERL table, a
   float32 table (what the editor sends), and a table with unmeasured entries (first
   time: nearest-neighbour fill indices are computed; then: cached);
4. the first pass after a material change (the editor's slider case: the unjittered
   pass keeps its geometry buffer, so it only shades) against a jittered pass that
   rasterises the mesh again, at the editor's quick sizes, with their ratio.

Every number is wall-clock time in this one run; the machine's load average is
printed alongside, since a shared machine slows a software rasteriser down.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from brdfedit import merl
from brdfedit.render import Camera, Renderer, create_headless_context
from brdfedit.render.context import describe
from render_reference import ggx_table


def _glossy() -> np.ndarray:
    return ggx_table(0.15, (0.95, 0.7, 0.35), (0.03, 0.03, 0.03))


def progressive_fps(ctx: object, mesh: str, passes: int, spp_per_pass: int = 1) -> float:
    r = Renderer(ctx, (1280, 720), samples_per_pass=spp_per_pass)
    r.set_material(_glossy())
    r.set_mesh(mesh)
    r.set_environment("studio")
    r.set_camera(Camera(azimuth=25, elevation=20))
    r.render_samples(spp_per_pass)  # compile and warm up
    r.texture  # noqa: B018 - resolve once
    ctx.finish()  # type: ignore[attr-defined]
    r.reset()
    start = time.perf_counter()
    for _ in range(passes):
        r.render_samples(spp_per_pass)
        r.resolve()  # what an interactive view does every frame
    ctx.finish()  # type: ignore[attr-defined]
    elapsed = time.perf_counter() - start
    r.release()
    return passes / elapsed


def converged_still(ctx: object, max_spp: int) -> tuple[int, float, float]:
    r = Renderer(ctx, (1024, 1024))
    r.set_material(_glossy())
    r.set_mesh("sphere")
    r.set_environment("studio")
    r.set_camera(Camera(azimuth=25, elevation=20))
    r.render_samples(1)
    ctx.finish()  # type: ignore[attr-defined]
    r.reset()
    start = time.perf_counter()
    previous = None
    n = 8
    r.render_samples(n)
    rms = float("inf")
    while True:
        img = r.read_display()[..., :3].astype(np.float64)
        mask = r.read_alpha() > 0.999
        if previous is not None:
            rms = float(np.sqrt(np.mean((img[mask] - previous[mask]) ** 2)))
            print(f"    {n:5d} spp  {time.perf_counter() - start:7.1f} s  RMS change {rms:.2f}")
            if rms < 1.0 or n >= max_spp:
                break
        previous = img
        r.render_samples(n)
        n *= 2
    elapsed = time.perf_counter() - start
    r.release()
    return n, elapsed, rms


def upload_times(ctx: object, repeats: int) -> dict[str, float]:
    r = Renderer(ctx, (64, 64))
    table64 = _glossy()
    brdf = merl.MerlBRDF.from_rgb(table64)
    table32 = table64.astype(np.float32)
    holed = table64.copy()
    holed[:, :, 85:, :] = -1.0  # unmeasured grazing entries
    holed[:, 40, 10:20, 30:60] = -1.0

    def median_ms(fn: object, n: int) -> float:
        times = []
        for _ in range(n):
            t0 = time.perf_counter()
            fn()  # type: ignore[operator]
            ctx.finish()  # type: ignore[attr-defined]
            times.append(time.perf_counter() - t0)
        return 1000 * float(np.median(times))

    out = {
        "MerlBRDF (float64, valid mask)": median_ms(lambda: r.set_material(brdf), repeats),
        "float32 table": median_ms(lambda: r.set_material(table32), repeats),
        "table with holes, first time": median_ms(lambda: r.set_material(holed), 1),
        "table with holes, cached fill": median_ms(lambda: r.set_material(holed), repeats),
    }
    r.release()
    return out


def first_pass_after_edit(ctx: object, side: int, repeats: int) -> tuple[float, float]:
    """Median ms of (a pass after a material change, a jittered pass) at ``side``²."""
    r = Renderer(ctx, (side, side))
    r.set_mesh("sphere")
    r.set_environment("studio")
    r.set_camera(Camera(azimuth=25, elevation=20))
    tables = [_glossy().astype(np.float32), ggx_table(0.4, (0.2, 0.3, 0.8), (0.04,) * 3)]
    r.render_samples(2)  # compile, and draw the kept geometry once
    ctx.finish()  # type: ignore[attr-defined]
    after_edit, jittered = [], []
    for i in range(repeats):
        r.set_material(tables[i % 2])
        ctx.finish()  # type: ignore[attr-defined]
        t0 = time.perf_counter()
        r.render_samples(1)
        ctx.finish()  # type: ignore[attr-defined]
        t1 = time.perf_counter()
        r.render_samples(1)
        ctx.finish()  # type: ignore[attr-defined]
        after_edit.append(t1 - t0)
        jittered.append(time.perf_counter() - t1)
    r.release()
    return 1000 * float(np.median(after_edit)), 1000 * float(np.median(jittered))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer passes, max 128 spp")
    args = parser.parse_args()
    ctx = create_headless_context()
    print(f"GL: {describe(ctx)}   CPUs: {os.cpu_count()}   load: {os.getloadavg()[0]:.1f}")
    passes = 4 if args.quick else 12
    print("1. progressive IBL at 1280x720 (studio, glossy table):")
    for mesh in ("teapot", "sphere"):
        fps = progressive_fps(ctx, mesh, passes)
        print(f"   {mesh:7s} 1 sample pair/pass : {fps:6.2f} passes/s = {fps:6.2f} spp/s")
    fps4 = progressive_fps(ctx, "sphere", max(2, passes // 4), 4)
    print(f"   sphere  4 sample pairs/pass: {fps4:6.2f} passes/s = {4 * fps4:6.2f} spp/s")
    print("2. converged 1024x1024 still (glossy sphere, studio):")
    n, elapsed, rms = converged_still(ctx, 128 if args.quick else 1024)
    print(f"   {n} spp in {elapsed:.1f} s (RMS change to {n // 2} spp: {rms:.2f} levels)")
    print("3. material re-upload (set_material):")
    for label, ms in upload_times(ctx, 3 if args.quick else 10).items():
        print(f"   {label:32s} {ms:7.1f} ms")
    print("4. first pass after a material change vs a jittered pass (sphere, studio):")
    for side in (128, 224):
        edit_ms, full_ms = first_pass_after_edit(ctx, side, 5 if args.quick else 15)
        print(
            f"   {side}x{side}: {edit_ms:6.1f} ms vs {full_ms:6.1f} ms"
            f"  (ratio {edit_ms / full_ms:.2f})"
        )
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    ctx.release()
    return 0


if __name__ == "__main__":
    sys.exit(main())
