"""Timings of the functionals' evaluation paths (the solver's inner loop uses the fast ones).

Run: ``.venv/bin/python benchmarks/bench_functionals.py``. Prints microseconds per call
and the ratio of the single-network fast path to the vectorised path on one point.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from brdfedit import functionals


def per_call_us(fn: Callable[[], object], repeat: int = 2000) -> float:
    """Median over 5 runs of the mean time of ``repeat`` calls, in microseconds."""
    fn()
    runs = []
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(repeat):
            fn()
        runs.append((time.perf_counter() - start) / repeat * 1e6)
    return float(np.median(runs))


def main() -> None:
    nets = functionals.load_released()
    rng = np.random.default_rng(0)
    x = rng.uniform(-1.0, 0.4, size=5)
    batch = rng.uniform(-1.0, 0.4, size=(100_000, 5))
    one = per_call_us(lambda: nets.value_and_gradient_one(x, 8))
    eval_one = per_call_us(lambda: nets.evaluate_one(x, 8))
    all_point = per_call_us(lambda: nets.value_and_gradient(x))
    eval_point = per_call_us(lambda: nets.evaluate(x))
    start = time.perf_counter()
    nets.evaluate(batch)
    batch_eval = (time.perf_counter() - start) / len(batch) * 1e6
    start = time.perf_counter()
    nets.gradient(batch)
    batch_grad = (time.perf_counter() - start) / len(batch) * 1e6
    print(f"evaluate_one (1 network, 1 point):           {eval_one:8.2f} us")
    print(f"value_and_gradient_one (1 network, 1 point): {one:8.2f} us")
    print(f"evaluate (14 networks, 1 point):             {eval_point:8.2f} us")
    print(f"value_and_gradient (14 networks, 1 point):   {all_point:8.2f} us")
    print(f"evaluate, batch of 1e5 (per point):          {batch_eval:8.3f} us")
    print(f"gradient, batch of 1e5 (per point):          {batch_grad:8.3f} us")
    print(f"ratio value_and_gradient / _one:             {all_point / one:8.2f}")


if __name__ == "__main__":
    main()
