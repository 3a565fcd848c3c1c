"""Locality of edits from materials outside the MERL gamut (issue 8, "Done when").

Usage::

    python benchmarks/bench_gamut.py [--presets 100] [--attributes all|glossy,metallic]
        [--materials all|lambert-white,...] [--trust 5.0|none]

For every out-of-gamut test material of :mod:`brdfedit.synthetic` and every attribute,
a single-attribute edit of ±0.05 and ±0.1 from the source, in its own edit hull
(``gamut="own"``, the default, with the trust region of
:data:`brdfedit.solver.TRUST_PER_UNIT`; ``--trust`` overrides it, ``none`` is the
behaviour before the trust region) and, for comparison, in the MERL hull
(``gamut="merl"``, the old behaviour: clamp first). Printed:

- for the in-hull presets, the move per unit of requested change ‖Δx‖/|Δy| (the
  figure :data:`~brdfedit.solver.TRUST_PER_UNIT` is chosen from) and the largest change
  of another (not held) attribute per (attribute, step): the locality bound;
- per material: edits whose other-attribute change exceeds that bound (reached edits,
  and all), the share of the source's residual kept after ±0.05
  (:func:`residual_weight_for`), the first/second step ratio (the change of all 14
  attributes on the first ±0.05 step from the source over that on the second, to
  ±0.1), the edits that stopped short to stay local, and the old clamp's worst change;
- both distributions of the largest other-attribute change, and the stopped edits
  with their messages.

Edits whose target lies outside the attribute's reachable range are counted as
refused (the API says why) and left out of the figures.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from brdfedit import hull, nbrdf, synthetic
from brdfedit.material import Material, residual_weight_for
from brdfedit.solver import TRUST_PER_UNIT, Solver, SolveResult, default_solver

STEPS = (0.05, -0.05, 0.1, -0.1)
#: A first/second step ratio above this fails the issue's continuity criterion.
RATIO_LIMIT = 1.5
#: Below this share of the residual kept at ±0.05 fails the issue's criterion.
KEPT_LIMIT = 0.5

#: A step that changes the attributes by less than this (Euclidean) did not move.
_STILL = 1e-9

#: Solve times (ms) of the edits, by kind: "in-hull", "own", "merl".
TIMES: dict[str, list[float]] = {"in-hull": [], "own": [], "merl": []}


def _edit(solver: Solver, x0: NDArray[np.float64], k: int, target: float, kind: str) -> SolveResult:
    result = solver.solve(x0, {k: target})
    TIMES[kind].append(result.solve_ms)
    return result


def _ratio(a0: NDArray[np.float64], a1: NDArray[np.float64], a2: NDArray[np.float64]) -> float:
    """Change of all attributes on the first step over that on the second (inf when
    the second step changes nothing: it stopped where it was)."""
    second = float(np.linalg.norm(a2 - a1))
    return float(np.linalg.norm(a1 - a0)) / second if second > _STILL else float("inf")


def _other(a1: NDArray[np.float64], a0: NDArray[np.float64], k: int) -> float:
    change = np.abs(a1 - a0)
    change[k] = 0.0
    return float(change.max())


@dataclass
class Figures:
    """What one set of edits measured."""

    changes: list[float] = field(default_factory=list)
    kept: list[float] = field(default_factory=list)
    ratios: list[float] = field(default_factory=list)
    ratios_reached: list[float] = field(default_factory=list)
    per_unit: dict[float, list[float]] = field(default_factory=dict)


def in_hull(
    attributes: list[int], n_presets: int
) -> tuple[dict[tuple[int, float], float], Figures]:
    """Largest other-attribute change per (attribute, step) over in-hull presets."""
    solver = default_solver()
    names, points = hull.merl_coordinates()
    pick = np.linspace(0, len(names) - 1, n_presets).round().astype(int)
    bound: dict[tuple[int, float], float] = {}
    fig = Figures(per_unit={abs(s): [] for s in STEPS})
    for i in pick:
        x0 = points[i]
        a0 = solver.values(x0)
        for k in attributes:
            for step in STEPS:
                target = a0[k] + step
                if not 0.0 <= target <= 1.0:
                    continue
                r1 = _edit(solver, x0, k, target, "in-hull")
                a1 = solver.values(r1.x)
                other = _other(a1, a0, k)
                bound[(k, step)] = max(bound.get((k, step), 0.0), other)
                fig.changes.append(other)
                fig.per_unit[abs(step)].append(float(np.linalg.norm(r1.x - x0)) / abs(step))
                if abs(step) == 0.05:
                    fig.kept.append(residual_weight_for(r1.x, x0))
                    if 0.0 <= a0[k] + 2 * step <= 1.0:
                        r2 = _edit(solver, r1.x, k, a0[k] + 2 * step, "in-hull")
                        fig.ratios.append(_ratio(a0, a1, solver.values(r2.x)))
    return bound, fig


def _q(values: list[float]) -> str:
    if not values:
        return "none"
    q = np.percentile(values, [50, 90, 95, 99, 100])
    return (
        f"median {q[0]:.3f}, p90 {q[1]:.3f}, p95 {q[2]:.3f}, p99 {q[3]:.3f}, max {q[4]:.3f} "
        f"({len(values)})"
    )


def _over(values: list[float], limit: float) -> int:
    return sum(v > limit for v in values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--presets", type=int, default=100, help="in-hull presets that set the bound (all 100)"
    )
    parser.add_argument("--attributes", default="all", help="attributes (comma list) or all")
    parser.add_argument("--materials", default="all", help="outside materials (comma list)")
    parser.add_argument(
        "--trust", default=str(TRUST_PER_UNIT), help="trust radius per unit change, or none"
    )
    args = parser.parse_args()
    solver = default_solver()
    names = list(solver.attributes)
    attrs = (
        list(range(len(names)))
        if args.attributes == "all"
        else [names.index(a) for a in args.attributes.split(",")]
    )
    materials = (
        list(synthetic.OUTSIDE_NAMES) if args.materials == "all" else args.materials.split(",")
    )
    trust = None if args.trust == "none" else float(args.trust)
    t0 = time.perf_counter()
    bound, fin = in_hull(attrs, args.presets)
    print(f"in-hull presets: {args.presets}; attributes: {len(attrs)}; trust per unit: {trust}")
    for size, moves in fin.per_unit.items():
        print(f"  in-hull move per unit change, steps ±{size:g}: {_q(moves)}")
    print(
        f"  residual kept at ±0.05: min {min(fin.kept):.3f}, "
        f"below {KEPT_LIMIT}: {_over([-v for v in fin.kept], -KEPT_LIMIT)} of {len(fin.kept)}; "
        f"step ratio max {max(fin.ratios):.2f}, above {RATIO_LIMIT}: "
        f"{_over(fin.ratios, RATIO_LIMIT)} of {len(fin.ratios)}"
    )
    per_step = ", ".join(
        f"{s:+.2f}: max {max(v for (_, st), v in bound.items() if st == s):.3f}" for s in STEPS
    )
    print(f"  in-hull bound per step (largest over attributes): {per_step}")
    print(
        f"{'material':<38} {'dist':>6} {'edits':>5} {'>bnd':>4} {'>bnd,r':>6} {'stop':>4} "
        f"{'res.05':>6} {'ratio':>6} {'ratio,r':>7} {'merl':>6} {'ref':>3}"
    )
    out = Figures()
    over_all: list[str] = []
    stopped_lines: list[str] = []
    flagged: list[str] = []
    n_edits = n_stopped = n_unreached = 0
    over_reached = 0
    for name, table in synthetic.iter_outside_materials(materials):
        m = Material(source=table, name=name)
        own: Solver = m.solver("own")
        if trust != own.trust_per_unit:
            own = Solver(
                own.hull,
                own.functionals,
                own.normalisation,
                own.tol,
                (own.target_lo, own.target_hi),
                trust,
            )
        merl_solver = m.solver("merl")
        x0 = m.x_source
        a0 = solver.values(x0)
        reach = m.reachable_ranges()
        fig = Figures()
        over = over_r = stopped = refused = edits = 0
        worst_merl = 0.0
        for k in attrs:
            lo, hi = reach[names[k]]
            for step in STEPS:
                target = a0[k] + step
                if not lo <= target <= hi:
                    refused += 1
                    continue
                edits += 1
                r1 = _edit(own, x0, k, target, "own")
                a1 = solver.values(r1.x)
                other = _other(a1, a0, k)
                fig.changes.append(other)
                b = bound.get((k, step), 0.0)
                moved = float(np.linalg.norm(r1.x - x0))
                reached = r1.reached[names[k]]
                n_unreached += not reached
                if r1.stopped_local:
                    stopped += 1
                    stopped_lines.append(
                        f"  {name} {names[k]} {step:+.2f}: moved {moved:.3f} "
                        f"(radius {r1.trust_radius:.3f}), other {other:.3f} "
                        f"(bound {b:.3f}): {r1.message}"
                    )
                if other > b:
                    over += 1
                    over_r += reached
                    over_all.append(
                        f"  {name} {names[k]} {step:+.2f}: other {other:.3f} > bound {b:.3f}; "
                        f"moved {moved:.3f} in x; {'reached' if reached else 'NOT reached'}"
                    )
                if 0.0 <= target <= 1.0:
                    rm = _edit(merl_solver, x0, k, target, "merl")
                    worst_merl = max(worst_merl, _other(solver.values(rm.x), a0, k))
                if abs(step) == 0.05:
                    kept = residual_weight_for(r1.x, x0)
                    fig.kept.append(kept)
                    if kept < KEPT_LIMIT:
                        flagged.append(
                            f"  {name} {names[k]} {step:+.2f}: residual kept {kept:.3f}; "
                            f"moved {moved:.3f}; {'reached' if reached else 'NOT reached'}"
                        )
                    two = a0[k] + 2 * step
                    if lo <= two <= hi:
                        r2 = _edit(own, r1.x, k, two, "own")
                        ratio = _ratio(a0, a1, solver.values(r2.x))
                        fig.ratios.append(ratio)
                        both = reached and r2.reached[names[k]]
                        if both:
                            fig.ratios_reached.append(ratio)
                        if ratio > RATIO_LIMIT:
                            flagged.append(
                                f"  {name} {names[k]} {step:+.2f}: step ratio {ratio:.2f}; "
                                f"first {'reached' if reached else 'NOT reached'}, second "
                                f"{'reached' if r2.reached[names[k]] else 'NOT reached'} "
                                f"(moved {np.linalg.norm(r2.x - r1.x):.3f}): {r2.message}"
                            )
        n_edits += edits
        n_stopped += stopped
        over_reached += over_r
        out.changes += fig.changes
        out.kept += fig.kept
        out.ratios += fig.ratios
        out.ratios_reached += fig.ratios_reached
        print(
            f"{name:<38} {m.gamut_distance:6.3f} {edits:5d} {over:4d} {over_r:6d} {stopped:4d} "
            f"{min(fig.kept, default=float('nan')):6.3f} "
            f"{max(fig.ratios, default=float('nan')):6.2f} "
            f"{max(fig.ratios_reached, default=float('nan')):7.2f} {worst_merl:6.3f} {refused:3d}"
        )
    print("edits above the in-hull bound:")
    print("\n".join(over_all) or "  none")
    print(
        f"±0.05 edits keeping under {KEPT_LIMIT} of the residual, step ratios over {RATIO_LIMIT}:"
    )
    print("\n".join(flagged) or "  none")
    print("edits stopped to stay local:")
    print("\n".join(stopped_lines) or "  none")
    for label, values in (("in-hull presets", fin.changes), ("out-of-gamut", out.changes)):
        print(f"largest other-attribute change per edit, {label}: {_q(values)}")
    print(
        f"out-of-gamut edits: {n_edits}; not reached: {n_unreached} (stopped to stay local: "
        f"{n_stopped}); other-attribute change above the in-hull bound: {len(over_all)} "
        f"({over_reached} of them reached)"
    )
    print(
        f"residual kept at ±0.05: min {min(out.kept):.3f}, below {KEPT_LIMIT}: "
        f"{_over([-v for v in out.kept], -KEPT_LIMIT)} of {len(out.kept)}; "
        f"step ratio: max {max(out.ratios):.2f}, above {RATIO_LIMIT}: "
        f"{_over(out.ratios, RATIO_LIMIT)} of {len(out.ratios)}; both steps reached: max "
        f"{max(out.ratios_reached, default=float('nan')):.2f}, above {RATIO_LIMIT}: "
        f"{_over(out.ratios_reached, RATIO_LIMIT)} of {len(out.ratios_reached)}"
    )
    times = ", ".join(
        f"{kind} {np.median(v):.1f} / {np.percentile(v, 90):.1f}" for kind, v in TIMES.items() if v
    )
    print(f"solve time, median / p90 (ms): {times}")
    print(f"took {time.perf_counter() - t0:.0f} s ({len(nbrdf.list_materials())} presets)")


if __name__ == "__main__":
    main()
