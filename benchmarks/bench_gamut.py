"""Locality of edits from materials outside the MERL gamut (issue 8, "Done when").

Usage::

    python benchmarks/bench_gamut.py [--presets 100] [--attributes all|glossy,metallic]

For every out-of-gamut test material of :mod:`brdfedit.synthetic` and every attribute,
a single-attribute edit of ±0.05 and ±0.1 from the source, in its own edit hull
(``gamut="own"``, the default) and, for comparison, in the MERL hull (``gamut="merl"``,
the old behaviour: clamp first). Printed per material:

- the largest change of another (not held) attribute, against the largest change the
  same edit (attribute, step) causes on a sample of in-hull MERL presets;
- the share of the source's residual kept after ±0.05 (:func:`residual_weight_for`);
- the first/second step ratio: the change of all 14 attributes (Euclidean, normalised)
  on the first +0.05 (or −0.05) step from the source over that on the second.

Edits whose target lies outside the attribute's reachable range are counted as
refused (the API says why) and left out of the figures.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numpy.typing import NDArray

from brdfedit import hull, nbrdf, synthetic
from brdfedit.material import Material, residual_weight_for
from brdfedit.solver import Solver, default_solver

STEPS = (0.05, -0.05, 0.1, -0.1)


#: Solve times (ms) of the edits, by kind: "in-hull", "own", "merl".
TIMES: dict[str, list[float]] = {"in-hull": [], "own": [], "merl": []}


def _edit(
    solver: Solver, x0: NDArray[np.float64], k: int, target: float, kind: str = "in-hull"
) -> NDArray[np.float64]:
    result = solver.solve(x0, {k: target})
    TIMES[kind].append(result.solve_ms)
    return np.asarray(result.x, dtype=np.float64)


def in_hull_bounds(
    attributes: list[int], n_presets: int
) -> tuple[dict[tuple[int, float], float], list[float], list[float], list[float]]:
    """Largest other-attribute change per (attribute, step) over in-hull presets."""
    solver = default_solver()
    names, points = hull.merl_coordinates()
    pick = np.linspace(0, len(names) - 1, n_presets).round().astype(int)
    bound: dict[tuple[int, float], float] = {}
    kept: list[float] = []
    changes: list[float] = []
    ratios: list[float] = []
    for i in pick:
        x0 = points[i]
        a0 = solver.values(x0)
        for k in attributes:
            for step in STEPS:
                target = a0[k] + step
                if not 0.0 <= target <= 1.0:
                    continue
                x1 = _edit(solver, x0, k, target)
                change = np.abs(solver.values(x1) - a0)
                change[k] = 0.0
                key = (k, step)
                bound[key] = max(bound.get(key, 0.0), float(change.max()))
                changes.append(float(change.max()))
                if abs(step) == 0.05:
                    kept.append(residual_weight_for(x1, x0))
                    if 0.0 <= a0[k] + 2 * step <= 1.0:
                        x2 = _edit(solver, x1, k, a0[k] + 2 * step)
                        a1, a2 = solver.values(x1), solver.values(x2)
                        ratios.append(_ratio(a0, a1, a2))
    return bound, kept, changes, ratios


def _ratio(a0: NDArray[np.float64], a1: NDArray[np.float64], a2: NDArray[np.float64]) -> float:
    """Change of all attributes on the first step over that on the second."""
    return float(np.linalg.norm(a1 - a0) / max(float(np.linalg.norm(a2 - a1)), 1e-12))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--presets", type=int, default=100, help="in-hull presets that set the bound (all 100)"
    )
    parser.add_argument("--attributes", default="all", help="attributes (comma list) or all")
    args = parser.parse_args()
    solver = default_solver()
    names = list(solver.attributes)
    attrs = (
        list(range(len(names)))
        if args.attributes == "all"
        else [names.index(a) for a in args.attributes.split(",")]
    )
    t0 = time.perf_counter()
    bound, kept_in, changes_in, ratios_in = in_hull_bounds(attrs, args.presets)
    print(
        f"in-hull presets: {args.presets}, edits {len(bound)} (attribute, step) pairs; "
        f"residual kept at ±0.05: min {min(kept_in):.3f}, median {np.median(kept_in):.3f}, "
        f"share >= 0.5: {np.mean(np.asarray(kept_in) >= 0.5):.3f}; step ratio: max "
        f"{max(ratios_in):.2f}, > 1.5: {sum(r > 1.5 for r in ratios_in)} of {len(ratios_in)}"
    )
    per_step = ", ".join(
        f"{s:+.2f}: max {max(v for (_, st), v in bound.items() if st == s):.3f}" for s in STEPS
    )
    print(f"in-hull bound per step: {per_step}")
    header = (
        f"{'material':<40} {'dist':>6} {'own>bnd':>8} {'worst':>6} {'merl worst':>10} "
        f"{'res.05 min':>10} {'ratio max':>9} {'refused':>7}"
    )
    print(header)
    totals = {"over": 0, "edits": 0, "ratio_over": 0}
    all_ratio: list[float] = []
    all_kept: list[float] = []
    changes_out: list[float] = []
    details: list[str] = []
    for name, table in synthetic.iter_outside_materials():
        m = Material(source=table, name=name)
        own = m.solver("own")
        merl_solver = m.solver("merl")
        x0 = m.x_source
        a0 = solver.values(x0)
        reach = m.reachable_ranges()
        worst_excess = -np.inf
        worst_merl = 0.0
        over = 0
        refused = 0
        kept: list[float] = []
        ratios: list[float] = []
        for k in attrs:
            lo, hi = reach[names[k]]
            for step in STEPS:
                target = a0[k] + step
                if not lo <= target <= hi:
                    refused += 1
                    continue
                x1 = _edit(own, x0, k, target, "own")
                change = np.abs(solver.values(x1) - a0)
                change[k] = 0.0
                b = bound.get((k, step), 0.0)
                worst_excess = max(worst_excess, float(change.max()) - b)
                changes_out.append(float(change.max()))
                over += int(change.max() > b)
                if change.max() > b:
                    details.append(
                        f"  {name} {names[k]} {step:+.2f}: other {change.max():.3f} > bound "
                        f"{b:.3f}; moved {np.linalg.norm(x1 - x0):.3f} in x"
                    )
                totals["edits"] += 1
                if 0.0 <= target <= 1.0:
                    xm = _edit(merl_solver, x0, k, target, "merl")
                    cm = np.abs(solver.values(xm) - a0)
                    cm[k] = 0.0
                    worst_merl = max(worst_merl, float(cm.max()))
                if abs(step) == 0.05:
                    kept.append(residual_weight_for(x1, x0))
                    two = a0[k] + 2 * step
                    if lo <= two <= hi:
                        x2 = _edit(own, x1, k, two, "own")
                        a1, a2 = solver.values(x1), solver.values(x2)
                        ratios.append(_ratio(a0, a1, a2))
        totals["over"] += over
        totals["ratio_over"] += sum(r > 1.5 for r in ratios)
        all_ratio += ratios
        all_kept += kept
        print(
            f"{name:<40} {m.gamut_distance:6.3f} {over:8d} {worst_excess:+6.3f} "
            f"{worst_merl:10.3f} {min(kept) if kept else float('nan'):10.3f} "
            f"{max(ratios) if ratios else float('nan'):9.2f} {refused:7d}"
        )
    print("edits above the in-hull bound:")
    print("\n".join(details) or "  none")
    for label, values in (("in-hull presets", changes_in), ("out-of-gamut", changes_out)):
        q = np.percentile(values, [50, 90, 99, 100])
        print(
            f"largest other-attribute change per edit, {label}: median {q[0]:.3f}, "
            f"p90 {q[1]:.3f}, p99 {q[2]:.3f}, max {q[3]:.3f} ({len(values)} edits)"
        )
    print(
        f"out-of-gamut edits: {totals['edits']}, other-attribute change above the in-hull "
        f"bound: {totals['over']}; residual kept at ±0.05: min {min(all_kept):.3f}, "
        f"share >= 0.5: {np.mean(np.asarray(all_kept) >= 0.5):.3f}; "
        f"step ratio: max {max(all_ratio):.2f}, > 1.5: {totals['ratio_over']} of {len(all_ratio)}"
    )
    times = ", ".join(
        f"{kind} {np.median(v):.1f} / {np.percentile(v, 90):.1f}" for kind, v in TIMES.items()
    )
    print(f"solve time, median / p90 (ms): {times}")
    print(f"took {time.perf_counter() - t0:.0f} s ({len(nbrdf.list_materials())} presets)")


if __name__ == "__main__":
    main()
