"""Time one-attribute solves (brdfedit.solver) against the 5 ms goal of issue 3.

Usage::

    python benchmarks/bench_solver.py [--edits 200] [--seed 0] [--others 20] [--outside 4]

Each edit starts from a MERL material (every other edit) or a random convex combination
of the hull's vertices, picks a random attribute and sets it to a random target in
[0, 1] (always reachable for one attribute). Set-up (loading the networks, the hull and
the cached normalisation ranges) is excluded; a few warm-up solves run first. Also
reports, for information, one attribute with one other attribute held. Wall-clock
and process CPU times are both printed: on a shared machine the CPU time is the steadier.

Free against still (issue 20): ±0.05 and ±0.1 edits of every attribute from ``--others``
MERL presets (nudged 5 % inside) and from ``--outside`` generated materials from
outside the MERL gamut (:mod:`brdfedit.synthetic`, in each one's own edit hull), in
both modes: how often each reaches a target the free edit reaches, the median (and p90)
of the largest other-attribute change, their ratio (goal ≤ 1/3), and the solve times
(goal ≤ 5 ms median).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from brdfedit.solver import default_solver

GOAL_MS = 5.0


def _edits(n: int, seed: int, hold: bool) -> tuple[list[float], list[float]]:
    solver = default_solver()
    hull = solver.hull
    rng = np.random.default_rng(seed)
    times: list[float] = []
    cpu: list[float] = []
    for i in range(n):
        if i % 2:
            x0 = hull.points[rng.integers(len(hull.points))]
        else:
            x0 = hull.random_points(1, rng)[0]
        k = int(rng.integers(len(solver.attributes)))
        y = float(rng.random())
        held = ((k + 1 + int(rng.integers(13))) % 14,) if hold else ()
        t0 = time.perf_counter()
        c0 = time.process_time()
        solver.solve(x0, {k: y}, held)
        cpu.append((time.process_time() - c0) * 1000.0)
        times.append((time.perf_counter() - t0) * 1000.0)
    return times, cpu


def _modes(solver: object, starts: list[np.ndarray]) -> dict[str, dict[str, list[float]]]:
    """Per mode: the largest other-attribute change, solve ms and reach of each edit."""
    out: dict[str, dict[str, list[float]]] = {
        m: {"others": [], "ms": [], "cpu": [], "reached": []} for m in ("free", "still")
    }
    for x0 in starts:
        y0 = solver.values(x0)  # type: ignore[attr-defined]
        for k, name in enumerate(solver.attributes):  # type: ignore[attr-defined]
            for delta in (-0.1, -0.05, 0.05, 0.1):
                target = y0[k] + delta
                if not 0.0 <= target <= 1.0:
                    continue
                for mode in ("free", "still"):
                    c0 = time.process_time()
                    r = solver.solve(x0, {name: target}, others=mode)  # type: ignore[attr-defined]
                    out[mode]["cpu"].append((time.process_time() - c0) * 1000.0)
                    out[mode]["others"].append(r.others_max)
                    out[mode]["ms"].append(r.solve_ms)
                    out[mode]["reached"].append(float(r.reached[name]))
    return out


def _print_modes(label: str, result: dict[str, dict[str, list[float]]]) -> None:
    free, still = ({k: np.asarray(v) for k, v in result[m].items()} for m in ("free", "still"))
    both = free["reached"] > 0
    print(f"{label}: {len(free['ms'])} edits")
    for mode, r in (("free", free), ("still", still)):
        print(
            f"  {mode:<5} reached {int(r['reached'].sum())}/{len(r['reached'])}; largest other "
            f"change median {np.median(r['others']):.3f}, "
            f"p90 {np.percentile(r['others'], 90):.3f}; "
            f"solve wall median {np.median(r['ms']):.2f} ms, p95 {np.percentile(r['ms'], 95):.1f}"
            f" ms; CPU median {np.median(r['cpu']):.2f} ms"
        )
    missed = int(np.sum(both & (still["reached"] == 0)))
    ratio = float(np.median(still["others"]) / np.median(free["others"]))
    print(
        f"  still misses {missed} targets free reaches; median largest other change "
        f"still / free = {ratio:.2f} (goal <= 0.33); still solve median / 5 ms goal = "
        f"{np.median(still['ms']) / GOAL_MS:.2f} (wall), "
        f"{np.median(still['cpu']) / GOAL_MS:.2f} (CPU)"
    )


def _others_benchmark(n_presets: int, n_outside: int) -> None:
    from brdfedit import synthetic
    from brdfedit.material import Material

    solver = default_solver()
    hull = solver.hull
    rng = np.random.default_rng(20)
    picks = rng.choice(len(hull.points), min(n_presets, len(hull.points)), replace=False)
    _print_modes(
        f"free vs still, {len(picks)} MERL presets",
        _modes(solver, list(hull.nudge(hull.points[picks]))),
    )
    for name in synthetic.OUTSIDE_NAMES[:n_outside]:
        material = Material(source=synthetic.outside_material(name), name=name)
        own = material.solver()
        _print_modes(
            f"free vs still, {name} (outside the MERL gamut by {material.gamut_distance:.3f})",
            _modes(own, [material.x]),
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--edits", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--others", type=int, default=20, help="presets of the free/still table")
    parser.add_argument("--outside", type=int, default=4, help="generated outside materials")
    args = parser.parse_args()
    t0 = time.perf_counter()
    solver = default_solver()
    print(f"set-up (networks, hull, ranges): {(time.perf_counter() - t0) * 1000:.0f} ms")
    _edits(10, args.seed + 1, hold=False)  # warm-up
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"cpus: {os.cpu_count()}, load average (1 min) before timing: {load:.2f}")
    print(f"hull: {len(solver.hull.vertices)} vertices, {solver.hull.n_facets} facets")
    for label, hold in (("one attribute", False), ("one attribute + one held", True)):
        wall, cpu = (np.asarray(t) for t in _edits(args.edits, args.seed, hold))
        median = float(np.median(wall))
        print(
            f"{label}: {len(wall)} edits, wall median {median:.2f} ms, "
            f"p95 {np.percentile(wall, 95):.2f} ms, max {wall.max():.1f} ms; "
            f"CPU median {np.median(cpu):.2f} ms, p95 {np.percentile(cpu, 95):.2f} ms; "
            f"wall median / {GOAL_MS:g} ms goal = {median / GOAL_MS:.2f}"
        )
    if args.others > 0 or args.outside > 0:
        _others_benchmark(args.others, args.outside)


if __name__ == "__main__":
    main()
