"""Keep BLAS single-threaded around skinny matrix products.

The tables here are multiplied by very thin matrices (n × 5, n × 21): BLAS threads then
spend more time synchronising than computing; with OpenBLAS on two cores such a
product ran six times slower threaded than on one thread. Code that wants both cores
splits the work into chunks over Python threads instead.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import ParamSpec, TypeVar

from threadpoolctl import ThreadpoolController

__all__ = ["single_threaded_blas", "with_single_threaded_blas"]

_P = ParamSpec("_P")
_R = TypeVar("_R")


@functools.lru_cache(maxsize=1)
def _controller() -> ThreadpoolController:
    return ThreadpoolController()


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
