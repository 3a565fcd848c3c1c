"""The Mitsuba 3 ``merl`` plugin: agreement with the numpy reference, and its cost.

Run: ``.venv/bin/python benchmarks/bench_mitsuba_plugin.py [--preset NAME] [--size N]``

Prints, in one run:

1. the median (and 95th percentile) relative error over lit pixels of Mitsuba's render
   of the plugin's sphere under one directional light against
   ``tests/render_reference.render_sphere_reference`` (the issue's bar: ≤ 2 %), for an
   analytic GGX table, the index-math probe table and a preset;
2. the cost of one ``eval`` call (from Python, and inside a Mitsuba render) and the
   render time of the same scene with the plugin against Mitsuba's own ``diffuse``
   BSDF (C++), as a ratio.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from brdfedit import merl, nbrdf
from render_reference import ggx_table, probe_table, render_sphere_reference

LIGHT = np.array([0.4, 0.5, 1.0]) / np.linalg.norm([0.4, 0.5, 1.0])


def main() -> int:
    """Measure and print (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="gold-metallic-paint")
    parser.add_argument("--size", type=int, default=128, help="image side (pixels)")
    args = parser.parse_args()
    import brdfedit.mitsuba as bm

    mi = bm.mi
    tables = {
        "ggx α=0.2": merl.MerlBRDF.from_rgb(ggx_table(0.2, (0.9, 0.6, 0.3), (0.05,) * 3)),
        "probe": merl.MerlBRDF.from_rgb(probe_table()),
        args.preset: nbrdf.preset(args.preset),
    }
    print(f"sphere under one directional light, {args.size}×{args.size}, pixel centres")
    with tempfile.TemporaryDirectory() as tmp:
        times = {}
        for name, table in tables.items():
            path = Path(tmp) / f"{len(times)}.binary"
            merl.write(path, table)
            scene = bm.sphere_scene(
                {"type": "merl", "filename": str(path)}, args.size, light=LIGHT, irradiance=1.5
            )
            start = time.perf_counter()
            img = np.array(mi.render(scene), dtype=np.float64)
            times[name] = time.perf_counter() - start
            ref, inside, radius = render_sphere_reference(table.rgb, args.size, LIGHT, 1.5)
            lit = inside & (radius < 0.97) & (ref.mean(axis=-1) > 1e-4)
            rel = np.abs(img[lit] - ref[lit]) / np.maximum(ref[lit], 1e-6)
            print(
                f"  {name:<22} median relative error {np.median(rel):.2e}, "
                f"p95 {np.percentile(rel, 95):.2e} over {int(lit.sum())} lit pixels"
            )
        evaluator, _ = bm.load_table(path)
        wi, wo = (0.3, 0.2, 0.93), (-0.2, 0.1, 0.97)
        n = 20000
        start = time.perf_counter()
        for _ in range(n):
            evaluator(wi, wo)
        per_call_us = (time.perf_counter() - start) / n * 1e6
        diffuse = bm.sphere_scene({"type": "diffuse"}, args.size, light=LIGHT, irradiance=1.5)
        start = time.perf_counter()
        mi.render(diffuse)
        builtin = time.perf_counter() - start
        plugin = times[args.preset]
        pixels = args.size * args.size
        print(f"eval from Python: {per_call_us:.1f} µs per call")
        print(
            f"render with the plugin {plugin:.3f} s ({plugin / pixels * 1e6:.1f} µs per pixel) "
            f"vs Mitsuba's C++ diffuse {builtin:.3f} s: ratio {plugin / builtin:.1f}×"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
