"""Which interpolation row is the more even, by CIE 2000 and by ꟻLIP (issue 19 part 6).

Usage::

    python benchmarks/bench_interpolate.py [--pairs 20] [--seed 19] [--steps 8]
        [--size 128] [--spp 32]

For the README's example (blue-fabric → chrome) and for ``--pairs`` random pairs of
MERL presets (drawn with ``--seed``, without repeats), the two rows of ``brdfedit
interpolate`` (linear in x = L/100, and perceptual: equal attribute steps) are made and
rendered exactly as the command makes and renders them (default scene: sphere, studio
environment, 128 px, 32 spp). Each row's evenness is the coefficient of variation of
its per-step differences between successive frames, by two metrics: the mean per-pixel
ΔE2000, and the mean ꟻLIP (NVIDIA, LDR, 67 pixels per degree). Printed: per pair both
CVs of both rows and which row is the more even by each; then the share of pairs where
the perceptual row is the more even, by each metric, and the median CVs.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from brdfedit import nbrdf
from brdfedit.commands import _apps
from brdfedit.material import Material
from brdfedit.space import load_space
from brdfedit.sweep import (
    flip_differences,
    frame_differences,
    interpolate,
    plain_tables,
    uniformity_of,
)

EXAMPLE = ("blue-fabric", "chrome")


def measure(a: str, b: str, steps: int, scene: dict[str, object]) -> dict[str, dict[str, float]]:
    """CV per metric per row for the pair ``a`` → ``b``."""
    space = load_space()
    ma, mb = Material.open(a, space), Material.open(b, space)
    result = interpolate(ma, mb, steps)
    named = result.rows()
    labs = [s.lab for row in named.values() for s in row]
    frames = _apps.render_frames(plain_tables(space, labs), scene)
    n = steps + 1
    rows = {k: frames[i * n : (i + 1) * n] for i, k in enumerate(named)}
    return {
        "delta_e2000": {k: uniformity_of(frame_differences(v)) for k, v in rows.items()},
        "flip": {k: uniformity_of(flip_differences(v)) for k, v in rows.items()},
        "attributes": dict(result.to_dict()["attribute_step_cv"]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=20)
    parser.add_argument("--seed", type=int, default=19)
    parser.add_argument("--steps", type=int, default=8)
    parser.add_argument("--size", default=_apps.DEFAULT_SIZE)
    parser.add_argument("--spp", type=int, default=_apps.DEFAULT_SPP)
    args = parser.parse_args()
    from brdfedit.commands.render import parse_size
    from brdfedit.render import environment_from_spec, mesh_from_spec

    scene: dict[str, object] = {
        "mesh": mesh_from_spec("sphere"),
        "env": environment_from_spec("studio"),
        "size": parse_size(args.size),
        "spp": args.spp,
        "quiet": True,
    }
    names = nbrdf.list_materials()
    rng = np.random.default_rng(args.seed)
    pairs: list[tuple[str, str]] = []
    while len(pairs) < args.pairs:
        i, j = rng.choice(len(names), size=2, replace=False)
        pair = (names[int(i)], names[int(j)])
        if pair not in pairs and pair != EXAMPLE:
            pairs.append(pair)
    header = (
        f"{'A -> B':<48} {'dE lin':>7} {'dE perc':>7} {'FLIP lin':>8} {'FLIP perc':>9}"
        f" {'attr lin':>8} {'attr perc':>9}  more even (dE, FLIP)"
    )
    print(f"steps {args.steps}, frames {args.size} px, {args.spp} spp, seed {args.seed}")
    print(header)
    wins = {"delta_e2000": 0, "flip": 0}
    cvs: dict[str, dict[str, list[float]]] = {
        m: {"linear": [], "perceptual": []} for m in ("delta_e2000", "flip")
    }
    start = time.perf_counter()
    for k, (a, b) in enumerate([EXAMPLE, *pairs]):
        got = measure(a, b, args.steps, scene)
        verdict = []
        for metric in ("delta_e2000", "flip"):
            row = got[metric]
            better = "perceptual" if row["perceptual"] < row["linear"] else "linear"
            verdict.append(better)
            if k > 0:  # the example is reported on its own
                wins[metric] += better == "perceptual"
                for name in ("linear", "perceptual"):
                    cvs[metric][name].append(row[name])
        de, fl, at = got["delta_e2000"], got["flip"], got["attributes"]
        label = f"{a} -> {b}" + (" (README)" if k == 0 else "")
        print(
            f"{label:<48} {de['linear']:7.3f} {de['perceptual']:7.3f} {fl['linear']:8.3f} "
            f"{fl['perceptual']:9.3f} {at['linear']:8.3f} {at['perceptual']:9.3f}  "
            f"{verdict[0]}, {verdict[1]}",
            flush=True,
        )
    n = len(pairs)
    print(f"\nover {n} random pairs ({time.perf_counter() - start:.0f} s):")
    for metric, title in (("delta_e2000", "CIE 2000"), ("flip", "FLIP")):
        med = {k: float(np.median(v)) for k, v in cvs[metric].items()}
        print(
            f"  {title:<9} perceptual row more even in {wins[metric]}/{n} "
            f"({100.0 * wins[metric] / n:.0f} %); median CV linear {med['linear']:.3f}, "
            f"perceptual {med['perceptual']:.3f}"
        )


if __name__ == "__main__":
    main()
