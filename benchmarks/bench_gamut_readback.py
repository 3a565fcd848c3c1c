"""``gamut`` on every generated out-of-gamut material, keeping one and two attributes
(issue 19, "Done when").

Usage::

    python benchmarks/bench_gamut_readback.py [--materials all|name,...] [--every]

For each material of :mod:`brdfedit.synthetic` (and an all-zero table), and for two
attributes kept alone and two pairs (varied over the materials; ``--every``: each of the
14 attributes alone and the 14 pairs (k, k + 5) of the attribute list), the material is
mapped into the MERL gamut (:meth:`Material.bring_into_gamut`), saved, and re-opened
from the file. Printed per material: mappings that failed (an exception), the largest
distance outside the MERL gamut a saved file re-opened at (0 = inside; reported inside
up to 1e-4), the largest difference between the reported and the re-opened attributes
and L, and how many kept attributes the file holds within 0.01.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from brdfedit import merl, synthetic
from brdfedit.functionals import ATTRIBUTES
from brdfedit.gamut import OUTSIDE_TOL
from brdfedit.material import Material
from brdfedit.space import load_space


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--materials", default="all")
    parser.add_argument("--every", action="store_true", help="all 28 keeps per material")
    args = parser.parse_args()
    names = list(synthetic.OUTSIDE_NAMES) if args.materials == "all" else args.materials.split(",")
    space = load_space()
    n = len(ATTRIBUTES)
    pairs = [(ATTRIBUTES[i], ATTRIBUTES[(i + 5) % n]) for i in range(n)]
    every: list[tuple[str, ...]] = [(k,) for k in ATTRIBUTES] + pairs
    print(f"{'material':<40} {'failed':>6} {'outside':>9} {'attr diff':>9} {'L diff':>9} kept")
    worst = {"failed": 0, "outside": 0.0, "attr": 0.0, "L": 0.0}
    start = time.perf_counter()
    tables = [(name, synthetic.outside_material(name)) for name in names]
    if args.materials == "all":
        tables.append(("zeros", merl.MerlBRDF(stored=np.zeros((3, *merl.SHAPE)))))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "mapped.binary"
        for m, (name, table) in enumerate(tables):
            picks = (m % n, (m + 7) % n, n + m % n, n + (m + 7) % n)
            keeps = every if args.every else [every[i] for i in picks]
            failed, outside, d_attr, d_l, held, asked = 0, 0.0, 0.0, 0.0, 0, 0
            for keep in keeps:
                material = Material(source=table, name=name, space=space)
                try:
                    result = material.bring_into_gamut(keep)
                    material.save(path, overwrite=True)
                except Exception as exc:  # counted and shown: the benchmark's finding
                    failed += 1
                    print(f"  {name} keep {','.join(keep)}: {type(exc).__name__}: {exc}")
                    continue
                back = Material.open(path, space=space)
                outside = max(outside, back.gamut_distance)
                got = back.attributes()
                d_attr = max(d_attr, max(abs(got[k] - result.after[k]) for k in ATTRIBUTES))
                d_l = max(d_l, float(np.max(np.abs(100.0 * result.x - back.lab[:, 0]))))
                held += sum(result.kept.values())
                asked += len(result.kept)
            print(
                f"{name:<40} {failed:>6} {outside:>9.2e} {d_attr:>9.1e} {d_l:>9.1e} {held}/{asked}",
                flush=True,
            )
            worst["failed"] += failed
            worst["outside"] = max(worst["outside"], outside)
            worst["attr"] = max(worst["attr"], d_attr)
            worst["L"] = max(worst["L"], d_l)
    print(
        f"\nall ({time.perf_counter() - start:.0f} s): {worst['failed']} failed; re-opened at "
        f"most {worst['outside']:.2e} outside (inside up to {OUTSIDE_TOL:g}); report vs file: "
        f"attributes {worst['attr']:.1e}, L {worst['L']:.1e}"
    )


if __name__ == "__main__":
    main()
