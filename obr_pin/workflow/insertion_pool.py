"""The insertion job's controller runs, shared between this process and worker processes.

A job runs each controller twice (on its calibrated belief, and on the design belief for
``true_tip_rms_uncalibrated_mm``), every run on a fresh seeded plant: independent tasks. The
design-belief runs need no calibration, so the workers take them while this process calibrates
and identifies (:meth:`RunPool.submit`); the calibrated runs are then split (:meth:`RunPool.share`):
the first ``floor(N W / (W + 1))`` of N go to the W workers, the rest are done here. A split fixed
in advance, not a shared queue: no queued run is ever cancelled or taken back (CPython 3.11's
process pool can hang at exit when a worker dies after a cancellation, gh-107219). With no workers
every run is done here.

Workers are ``spawn``-ed (the same on Linux, macOS and Windows: nothing of this process's state is
forked), their numerical libraries limited to one thread. A worker that dies breaks the pool (so
does a script calling the job without an ``if __name__ == "__main__":`` guard: its workers re-run
it and stop): the runs not finished by then are done here, the finished ones kept; a daemonic
process (e.g. a campaign's worker) gets no workers. An exception in a run, or an interrupt, stops
the workers at once. A run's results are the same in either process: the plant is seeded, the
laws are the same code.
"""

from __future__ import annotations

import logging
import multiprocessing
import time
from collections.abc import Callable, Hashable, Sequence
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
        size: worker processes (0: every run here; a daemonic process gets none).
        progress: progress bars for the runs done here (workers show none).
        task: what a run is, ``task(*arguments, progress=...)`` -> (result, seconds); a picklable
            top-level function (default :func:`timed_run`).

    Raises:
        InputError: size not an integer in [0, 64].
    """

    def __init__(self, size: int, *, progress: bool, task: Callable[..., Any] = timed_run) -> None:
        if isinstance(size, bool) or not isinstance(size, int) or not 0 <= size <= 64:
            raise InputError(f"the pool's size must be an integer in [0, 64], not {size!r}")
        if size and multiprocessing.current_process().daemon:
            size = 0  # a daemonic process may not have children
        self.size = size
        self.progress = progress
        self.task = task
        self._futures: dict[Hashable, Future[Any]] = {}
        self._arguments: dict[Hashable, tuple[Any, ...]] = {}
        self._executor: ProcessPoolExecutor | None = None
        self._broken = False
        if size:
            context = multiprocessing.get_context("spawn")
            self._executor = ProcessPoolExecutor(max_workers=size, mp_context=context, initializer=_one_thread)

    def submit(self, key: Hashable, *arguments: Any) -> None:
        """Queue the run ``run_controller(*arguments)`` under ``key`` for the workers (done here
        without any)."""
        self._arguments[key] = arguments
        if self._executor is None or self._broken:
            return
        try:
            self._futures[key] = self._executor.submit(self.task, *arguments)
        except (BrokenProcessPool, RuntimeError, OSError) as error:  # the pool cannot start or has died
            self._fail(error)

    def share(self, runs: Sequence[tuple[Hashable, tuple[Any, ...]]]) -> None:
        """Queue ``runs`` ((key, arguments) pairs): the first ``floor(N W / (W + 1))`` for the W
        workers, the rest for this process (done in :meth:`gather`)."""
        workers = 0 if self._executor is None or self._broken else self.size
        theirs = len(runs) * workers // (workers + 1)
        for index, (key, arguments) in enumerate(runs):
            if index < theirs:
                self.submit(key, *arguments)
            else:
                self._arguments[key] = arguments

    def gather(self, keys: Sequence[Hashable]) -> dict[Hashable, Any]:
        """The runs under ``keys`` with their wall times [s]: this process does its own share first,
        from the back, then takes the workers' results (a run a dead worker did not finish is done
        here). A run's exception is raised here."""
        done: dict[Hashable, Any] = {}
        for key in reversed(keys):
            if key not in self._futures:
                done[key] = self.task(*self._arguments[key], progress=self.progress)
        for key in keys:
            if key in done:
                continue
            try:
                done[key] = self._futures.pop(key).result()
            except BrokenProcessPool as error:
                self._fail(error)
                done[key] = self.task(*self._arguments[key], progress=self.progress)
        for key in keys:
            self._arguments.pop(key, None)
        return {key: done[key] for key in keys}

    def _fail(self, error: BaseException) -> None:
        if not self._broken:
            _LOG.warning(
                "the insertion job's worker processes failed (%s: %s); the remaining runs are done in this "
                "process (a script that runs the job with workers must do it under "
                "`if __name__ == '__main__':`)",
                type(error).__name__,
                error,
            )
        self._broken = True

    def close(self, *, terminate: bool = False) -> None:
        """Stop the workers: after their runs, or with ``terminate`` at once (an error, an interrupt)."""
        executor, self._executor = self._executor, None
        if executor is None:
            return
        if terminate:
            # no public way to stop a running task before Python 3.14: end the worker processes
            processes = list((getattr(executor, "_processes", None) or {}).values())
            for process in processes:
                process.terminate()
            executor.shutdown(wait=False)
            for process in processes:
                process.join(timeout=10.0)  # chosen: SIGTERM ends a worker in well under a second
        else:
            executor.shutdown(wait=True)
        self._futures.clear()

    def __enter__(self) -> RunPool:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        self.close(terminate=kind is not None)
