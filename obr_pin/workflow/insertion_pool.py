"""The insertion job's controller runs, shared between this process and worker processes.

A job runs each controller twice (on its calibrated belief, and on the design belief for
``true_tip_rms_uncalibrated_mm``), every run on a fresh seeded plant: independent tasks. The
design-belief runs need no calibration, so a worker starts them while this process calibrates and
identifies; the calibrated runs are then shared: all are queued for the workers, which take them
from the front, while this process takes back those no worker has begun from the back
(``Future.cancel`` succeeds only on a task not yet handed to a worker) and runs them itself. With
``size=0`` every run is done here.

Workers are ``spawn``-ed (the same on Linux, macOS and Windows: nothing of this process's state is
forked), their numerical libraries limited to one thread; a worker that dies makes the pool fall
back to running the rest here. A run's results are the same in either process: the plant is
seeded, the laws are the same code.
"""

from __future__ import annotations

import logging
import multiprocessing
import time
from collections.abc import Hashable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from types import TracebackType
from typing import Any

from obr_pin.errors import InputError
from obr_pin.workflow.insertion_runs import ControllerRun, run_controller

__all__ = ["RunPool", "timed_run"]

_LOG = logging.getLogger(__name__)
_LIMITS: list[Any] = []  # the worker's thread-pool limits, kept alive for its lifetime


def _one_thread() -> None:
    """Worker initialiser: every BLAS/OpenMP pool to one thread (the parallelism is the processes')."""
    from threadpoolctl import threadpool_limits

    _LIMITS.append(threadpool_limits(1))


def timed_run(*arguments: Any, progress: bool = False) -> tuple[ControllerRun, float]:
    """:func:`~obr_pin.workflow.insertion_runs.run_controller` and its wall time [s]."""
    start = time.perf_counter()
    run = run_controller(*arguments, progress=progress)
    return run, time.perf_counter() - start


class RunPool:
    """Controller runs on ``size`` worker processes and this one (module docstring).

    Args:
        size: worker processes (0: every run here).
        progress: progress bars for the runs done here (workers show none).

    Raises:
        InputError: size not an integer in [0, 64].
    """

    def __init__(self, size: int, *, progress: bool) -> None:
        if isinstance(size, bool) or not isinstance(size, int) or not 0 <= size <= 64:
            raise InputError(f"the pool's size must be an integer in [0, 64], not {size!r}")
        self.progress = progress
        self._futures: dict[Hashable, Future[tuple[ControllerRun, float]]] = {}
        self._arguments: dict[Hashable, tuple[Any, ...]] = {}
        self._executor: ProcessPoolExecutor | None = None
        if size:
            context = multiprocessing.get_context("spawn")
            self._executor = ProcessPoolExecutor(max_workers=size, mp_context=context, initializer=_one_thread)

    def submit(self, key: Hashable, *arguments: Any) -> None:
        """Queue the run ``run_controller(*arguments)`` under ``key``."""
        self._arguments[key] = arguments
        if self._executor is not None:
            try:
                self._futures[key] = self._executor.submit(timed_run, *arguments)
            except BrokenProcessPool:
                self._broken()

    def gather(self, keys: Sequence[Hashable]) -> dict[Hashable, tuple[ControllerRun, float]]:
        """The runs under ``keys`` with their wall times [s]. This process takes the runs no worker
        has begun, from the back of ``keys`` (the workers go from the front), then waits for the rest."""
        done: dict[Hashable, tuple[ControllerRun, float]] = {}
        for key in reversed(keys) if self._executor is not None else keys:
            future = self._futures.get(key)
            if future is None or future.cancel():
                self._futures.pop(key, None)
                done[key] = timed_run(*self._arguments[key], progress=self.progress)
        for key in keys:
            if key in done:
                continue
            future = self._futures.pop(key, None)
            if future is not None:
                try:
                    done[key] = future.result()
                    continue
                except BrokenProcessPool:
                    self._broken()
            done[key] = timed_run(*self._arguments[key], progress=self.progress)
        for key in keys:
            self._arguments.pop(key, None)
        return {key: done[key] for key in keys}

    def _broken(self) -> None:
        _LOG.warning("a worker process of the insertion job died: the remaining runs are done in this process")
        self.close()

    def close(self) -> None:
        """Stop the workers (runs not begun are dropped)."""
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None
            self._futures.clear()

    def __enter__(self) -> RunPool:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        self.close()
