"""The engine under :mod:`obr_pin.experiment.campaign`: jobs run serially or on dask.distributed.

Contract: :func:`run_jobs` takes named jobs (a picklable function, its arguments, where its result
is stored and how a stored one is checked), skips those whose stored result checks out (``resume``),
runs the rest in this process (``scheduler="serial"``) or on a cluster (a ``LocalCluster`` of
one-thread worker processes started with :data:`WORKER_ENVIRONMENT`, a scheduler address, or a
``distributed.Client``), and returns the results by name; every job that raised is reported, named,
in one :class:`~obr_pin.errors.CampaignError` after the others have finished; a cluster left
without any worker for :data:`NO_WORKER_TIMEOUT` reports its unfinished jobs so rather than wait
for ever. Interrupts cancel the cluster's futures and propagate. What a job is (an experiment on
a rig, a plain function call) is the campaign module's business.
"""

from __future__ import annotations

import logging
import math
import os
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from obr_pin.errors import CampaignError, DataError, InputError, TaskError

__all__ = ["NO_WORKER_TIMEOUT", "POLL_INTERVAL", "SERIAL", "WORKER_ENVIRONMENT", "Job", "run_jobs", "usable_cores"]

_LOG = logging.getLogger("obr_pin.experiment.campaign")

#: Environment of the worker processes: one thread for every numerical library (the work is
#: parallel across processes; threads inside each would fight over the same cores).
WORKER_ENVIRONMENT = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "BLIS_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}
SERIAL = "serial"
#: [s] a cluster without any worker this long ends the campaign: its unfinished jobs are reported
#: (``NoWorkerError``) instead of waiting for workers that will not come (dead or never started).
#: Chosen: a nanny restarts a dead worker within seconds and a cluster's workers join within a
#: minute of its start; 120 s leaves room for both on a loaded machine.
NO_WORKER_TIMEOUT = 120.0
#: [s] how often the results are looked for while none is ready. Chosen: small against a task
#: (seconds to minutes: an experiment or a seed), negligible CPU (a queue check).
POLL_INTERVAL = 0.05


@dataclass(frozen=True)
class Job:
    """One named job: ``function(*args)``, its result stored at ``path`` (None: not stored) and
    ``stored(path)`` returning a stored result or raising DataError."""

    name: str
    function: Callable[..., Any]
    args: tuple[Any, ...]
    path: Path | None
    stored: Callable[[Path], Any]


def run_jobs(
    jobs: Sequence[Job], *, scheduler: object, workers: int | None, progress: bool, resume: bool, unit: str
) -> dict[str, Any]:
    """Run ``jobs`` (module docstring); ``unit`` names them in the progress bar and the log.

    Raises:
        InputError: malformed options, a job that cannot be pickled, a local cluster that did not
            start. CampaignError: some jobs raised (the others' results are stored).
    """
    if not isinstance(progress, bool) or not isinstance(resume, bool):
        raise InputError(f"progress and resume must be True or False, not {progress!r} and {resume!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InputError(f"workers must be a positive integer or None, not {workers!r}")
    results: dict[str, Any] = {}
    pending: list[Job] = []
    for job in jobs:
        if resume and job.path is not None and job.path.exists():
            try:
                results[job.name] = job.stored(job.path)
                continue
            except DataError as error:
                _LOG.warning("%s %r is run again: %s", unit, job.name, error)
        pending.append(job)
    from tqdm.auto import tqdm

    bar = tqdm(total=len(jobs), initial=len(jobs) - len(pending), unit=unit, disable=not progress, desc="campaign")
    errors: list[TaskError] = []
    try:
        if pending:
            if scheduler == SERIAL:
                _run_serial(pending, results, errors, bar)
            else:
                _run_distributed(pending, results, errors, bar, scheduler=scheduler, workers=workers)
    finally:
        bar.close()
    if errors:
        order = {job.name: i for i, job in enumerate(jobs)}
        errors.sort(key=lambda e: order[e.name])
        raise CampaignError(tuple(errors), completed=len(results), total=len(jobs))
    return results


def _failure(name: str, error: BaseException, trace: str | None = None) -> TaskError:
    text = trace if trace is not None else "".join(traceback.format_exception(error))
    return TaskError(name, type(error).__name__, str(error), text)


def _run_serial(pending: Sequence[Job], results: dict[str, Any], errors: list[TaskError], bar: Any) -> None:
    for job in pending:
        try:
            results[job.name] = job.function(*job.args)
        except Exception as error:  # every task error is reported, named; interrupts propagate
            errors.append(_failure(job.name, error))
        bar.update(1)


def _run_distributed(
    pending: Sequence[Job],
    results: dict[str, Any],
    errors: list[TaskError],
    bar: Any,
    *,
    scheduler: object,
    workers: int | None,
) -> None:
    import cloudpickle
    import dask
    from distributed import Client, LocalCluster, as_completed

    for job in pending:  # before starting anything: a task that cannot travel is the caller's error
        try:
            cloudpickle.dumps((job.function, job.args))
        except Exception as error:  # pickling raises anything (TypeError, RuntimeError, PicklingError)
            raise InputError(
                f"{job.name!r} cannot be sent to a worker: {type(error).__name__}: {error} (controller and rig "
                "factories must pickle: classes or functools.partial of picklable arguments)"
            ) from None
    cluster = None
    if scheduler is None:
        count = workers if workers is not None else usable_cores()
        try:
            environment = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), **WORKER_ENVIRONMENT}
            with dask.config.set({"distributed.nanny.pre-spawn-environ": environment}):
                cluster = LocalCluster(
                    n_workers=count, threads_per_worker=1, processes=True, dashboard_address=":0",
                    silence_logs=logging.CRITICAL,
                )  # fmt: skip
        except RuntimeError as error:  # the spawned workers re-import a script without a main guard
            raise InputError(
                f"the local cluster's worker processes did not start ({error}); a script that runs a campaign "
                "must do it under `if __name__ == '__main__':` (workers are spawned and import the script), "
                "or pass scheduler='serial'"
            ) from None
        client = Client(cluster, set_as_default=False)
    elif isinstance(scheduler, Client):
        client = scheduler
    elif isinstance(scheduler, str):
        client = Client(scheduler, set_as_default=False)
    else:
        raise InputError(f"scheduler must be None, 'serial', an address or a distributed.Client, not {scheduler!r}")
    owned = client is not scheduler
    try:
        futures = {}
        for job in pending:
            # pure=False: a re-run must run (it may follow a corrupt file with the same arguments)
            future = client.submit(job.function, *job.args, key=f"obr-{job.name}-{os.urandom(4).hex()}", pure=False)
            futures[future] = job
        try:
            finished = as_completed(list(futures), loop=client.loop)
            without_workers = _WorkerWatch(client)
            unfinished = dict(futures)
            while unfinished:
                batch = finished.next_batch(block=False)
                if not batch:
                    if without_workers.expired():
                        for future in finished.next_batch(block=False):  # finished meanwhile: kept
                            _collect(unfinished.pop(future), future, results, errors)
                            bar.update(1)
                        _abandon(unfinished.values(), errors, bar)
                        client.cancel(list(unfinished))
                        return
                    time.sleep(POLL_INTERVAL)
                    continue
                for future in batch:
                    _collect(unfinished.pop(future), future, results, errors)
                    bar.update(1)
        except BaseException:
            client.cancel(list(futures))
            raise
    finally:
        if owned:
            client.close()
        if cluster is not None:
            cluster.close()


def _collect(job: Job, future: Any, results: dict[str, Any], errors: list[TaskError]) -> None:
    """A finished future's result into ``results``, or its failure into ``errors``."""
    if future.status == "error":
        failure = future.exception()
        trace = "".join(traceback.format_tb(future.traceback())) if future.traceback() else None
        errors.append(_failure(job.name, failure, trace))
    elif future.status == "cancelled":
        errors.append(TaskError(job.name, "CancelledError", "the task was cancelled", ""))
    else:
        results[job.name] = future.result()


def _abandon(jobs: Iterable[Job], errors: list[TaskError], bar: Any) -> None:
    """Report ``jobs``, unfinished after the cluster stayed without workers (:data:`NO_WORKER_TIMEOUT`)."""
    message = (
        f"the cluster had no worker for {NO_WORKER_TIMEOUT:g} s (the worker processes died or never joined): "
        "the task was not run"
    )
    for job in jobs:
        errors.append(TaskError(job.name, "NoWorkerError", message, ""))
        bar.update(1)
    _LOG.error("campaign abandoned: %s", message)


class _WorkerWatch:
    """Whether ``client``'s cluster has been without any worker for :data:`NO_WORKER_TIMEOUT` s
    (asked at most once a second, and always before saying so)."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self.since: float | None = None
        self.asked = -math.inf

    def expired(self) -> bool:
        now = time.monotonic()
        overdue = self.since is not None and now - self.since > NO_WORKER_TIMEOUT
        if now - self.asked < 1.0 and not overdue:  # chosen: a scheduler call at most once a second
            return False
        self.asked = now  # asked again before a verdict of "expired": a worker may have joined
        if self.client.scheduler_info().get("workers"):
            self.since = None
            return False
        if self.since is None:
            self.since = now
        return now - self.since > NO_WORKER_TIMEOUT


def usable_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)
