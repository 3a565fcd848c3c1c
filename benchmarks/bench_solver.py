"""Time one-attribute solves (brdfedit.solver) against the 5 ms goal of issue 3.

Usage::

    python benchmarks/bench_solver.py [--edits 200] [--seed 0]

Each edit starts from a MERL material (every other edit) or a random convex combination
of the hull's vertices, picks a random attribute and sets it to a random target in
[0, 1] (always reachable for one attribute). Set-up (loading the networks, the hull and
the cached normalisation ranges) is excluded; a few warm-up solves run first. Also
reports, for information, one attribute with one other attribute held. Wall-clock
and process CPU times are both printed: on a shared machine the CPU time is the steadier.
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--edits", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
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


if __name__ == "__main__":
    main()
