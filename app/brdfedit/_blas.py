"""Keep BLAS single-threaded around skinny matrix products; split streaming work over threads.

The tables here are multiplied by very thin matrices (n × 5, n × 21): BLAS threads then
spend more time synchronising than computing; with OpenBLAS on two cores such a
product ran six times slower threaded than on one thread. Code that wants both cores
splits the work into chunks over Python threads instead (:func:`for_blocks`): numpy
and BLAS release the GIL in their loops, and a chunk small enough to stay in a core's
cache lets a chain of numpy operations read its inputs from memory once.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor, wait
from contextlib import contextmanager
from typing import Any, ParamSpec, TypeVar

from threadpoolctl import ThreadpoolController

__all__ = [
    "BLOCK_ENTRIES",
    "N_THREADS",
    "for_blocks",
    "single_threaded_blas",
    "with_single_threaded_blas",
]

_P = ParamSpec("_P")
_R = TypeVar("_R")

#: Threads of the streaming kernels (the machines this targets have two cores).
N_THREADS = 2
#: Entries per block of the streaming kernels: a block's working set (a few arrays of
#: 3–8 rows, 4–8 bytes per value) fits in a core's L2 cache.
BLOCK_ENTRIES = 1 << 14


@functools.lru_cache(maxsize=1)
def _controller() -> ThreadpoolController:
    return ThreadpoolController()


@functools.lru_cache(maxsize=1)
def _pool() -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=N_THREADS, thread_name_prefix="brdfedit-blocks")


@contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Limit BLAS to one thread inside the block."""
    with _controller().limit(limits=1, user_api="blas"):
        yield


def with_single_threaded_blas(func: Callable[_P, _R]) -> Callable[_P, _R]:
    """Decorator form of :func:`single_threaded_blas`."""

    @functools.wraps(func)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        with single_threaded_blas():
            return func(*args, **kwargs)

    return wrapper


def for_blocks(fn: Callable[[int, int], Any], total: int, block: int = BLOCK_ENTRIES) -> list[Any]:
    """``fn(start, stop)`` for consecutive blocks of ``range(total)``, over threads.

    Each of the :data:`N_THREADS` threads takes every ``N_THREADS``-th block, so both
    stream through memory side by side; BLAS is single-threaded meanwhile. The results
    come back in block order, so that sums over them are deterministic. An exception
    raised by ``fn`` is raised here (after the other thread finished its blocks).

    Parameters
    ----------
    fn
        Called with the block's first and one-past-last index.
    total
        Length of the range, ≥ 0.
    block
        Block length, ≥ 1.
    """
    starts = range(0, total, block)

    def run(k: int) -> list[Any]:
        return [fn(s, min(s + block, total)) for s in starts[k::N_THREADS]]

    with single_threaded_blas():
        futures = [_pool().submit(run, k) for k in range(N_THREADS)]
        wait(futures)
    parts = [f.result() for f in futures]  # raises the first thread's exception, if any
    # Thread k holds blocks k, k + N_THREADS, …: interleave them back into order.
    out: list[Any] = [None] * len(starts)
    for k, part in enumerate(parts):
        out[k::N_THREADS] = part
    return out
