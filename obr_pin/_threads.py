"""One BLAS thread for the many small matrix operations of the estimators and the simulated rig.

Pinocchio closures and 10 x 10 LAPACK calls cost 10-20 x more when BLAS spins up threads on a busy
machine (measured: 16 ms against 0.65 ms per inverse dynamics on 2 shared cores). A
``threadpoolctl.threadpool_limits`` costs ~3 ms to enter on such a machine (it rescans the loaded
libraries); one controller, made once, limits in microseconds. It knows the libraries loaded when
it was made (at the first use in a process): one loaded later keeps its own thread count.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager
from functools import lru_cache, wraps
from typing import Any, ParamSpec, TypeVar

from threadpoolctl import ThreadpoolController

__all__ = ["single_thread", "single_threaded"]

P = ParamSpec("P")
R = TypeVar("R")


@lru_cache(maxsize=1)
def _controller() -> ThreadpoolController:
    return ThreadpoolController()


def single_thread() -> AbstractContextManager[Any]:
    """A context in which BLAS and OpenMP pools run one thread."""
    return _controller().limit(limits=1)


def single_threaded(function: Callable[P, R]) -> Callable[P, R]:
    """``function`` run inside :func:`single_thread`."""

    @wraps(function)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with single_thread():
            return function(*args, **kwargs)

    return wrapper
