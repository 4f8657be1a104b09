"""Many independent experiments (or plain function calls) run as tasks, saved as they finish.

:func:`run_campaign` runs a list of :class:`~obr_pin.experiment.protocol.Experiment` s, each as one
task on :mod:`dask.distributed` (a ``LocalCluster`` of one-thread worker processes by default, a
running scheduler by its address, or ``scheduler="serial"`` in this process). The rig is built in
the worker from a picklable factory (e.g. ``functools.partial(Plant, params)``), so this module
knows nothing of a simulator. Each recording is saved by the worker the moment its run ends
(``Rig.execute(save_to=...)``, atomic; a rig that does not save is saved for it), so an
interrupted campaign resumes: a recording that loads and is complete is skipped, a corrupt or
partial one (a checkpoint of an interrupted run) is run again. :func:`run_tasks` does the same for
plain functions (a Monte Carlo of controlled runs), with JSON results.

Results come back as a :class:`RecordingSet`: a sequence that loads each recording from its file
when asked (a full FRF protocol is gigabytes of recordings; none is held in memory here).

Workers run with one BLAS/OpenMP/numba thread each (environment set before they start, and
``threadpoolctl`` inside the task), so N workers use N cores, not N x cores. This module is what a
task is and where its result goes; the engine that runs them (serially or on dask, resuming,
reporting failures) is :mod:`obr_pin.experiment.campaign_engine`.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, overload

from obr_pin.errors import CampaignError, DataError, InputError, TaskError
from obr_pin.experiment.campaign_engine import Job, run_jobs
from obr_pin.experiment.protocol import Experiment, Rig
from obr_pin.experiment.recording import Recording
from obr_pin.io import write_text_atomic

__all__ = ["RecordingSet", "Task", "recording_path", "run_campaign", "run_tasks", "run_tasks_collect", "saved_results"]

_LOG = logging.getLogger(__name__)
_RESULT_KIND = "obr-pin task result"


@dataclass(frozen=True)
class Task:
    """A plain function call as a campaign task: ``function(*args, **kwargs)``.

    Attributes:
        name: unique in its campaign and file-name safe (its result file is ``<name>.json``).
        function: a picklable callable (a module-level function or a ``functools.partial``).
        args, kwargs: its arguments (picklable).
    """

    name: str
    function: Callable[..., Any]
    args: tuple[Any, ...] = ()
    kwargs: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _check_name(self.name, "task")
        if not callable(self.function):
            raise InputError(f"task {self.name!r}: function must be callable, not {self.function!r}")
        object.__setattr__(self, "args", tuple(self.args))
        object.__setattr__(self, "kwargs", dict(self.kwargs))


class RecordingSet(Sequence[Recording]):
    """The recordings of a campaign, in the experiments' order, each loaded from its file on access
    (:meth:`Recording.load`; nothing is cached). ``paths`` are the files."""

    def __init__(self, paths: Sequence[Path]) -> None:
        self.paths: tuple[Path, ...] = tuple(Path(p) for p in paths)

    def __len__(self) -> int:
        return len(self.paths)

    @overload
    def __getitem__(self, index: int) -> Recording: ...
    @overload
    def __getitem__(self, index: slice) -> RecordingSet: ...
    def __getitem__(self, index: int | slice) -> Recording | RecordingSet:
        if isinstance(index, slice):
            return RecordingSet(self.paths[index])
        return Recording.load(self.paths[index])

    def __iter__(self) -> Iterator[Recording]:
        for path in self.paths:
            yield Recording.load(path)

    def __repr__(self) -> str:
        return f"RecordingSet({len(self.paths)} recordings)"


def recording_path(out_dir: str | os.PathLike[str], experiment: Experiment) -> Path:
    """Where :func:`run_campaign` keeps ``experiment``'s recording: ``out_dir/<name>.npz``."""
    return Path(out_dir) / f"{experiment.name}.npz"


def run_campaign(
    experiments: Sequence[Experiment],
    rig_factory: Callable[[], Rig],
    out_dir: str | os.PathLike[str],
    *,
    scheduler: object = None,
    workers: int | None = None,
    progress: bool = True,
    resume: bool = True,
) -> RecordingSet:
    """Run every experiment on a rig of its own, in parallel, saving each recording as it ends.

    Args:
        experiments: the plans; names must be unique (they name the files).
        rig_factory: builds a rig (``Rig.execute``) in the process that runs an experiment, a fresh
            one for every experiment (so a result never depends on which experiments a worker ran
            before, and a campaign run serially or on any cluster gives the same recordings).
            It must pickle for a cluster (a class or a ``functools.partial`` of one).
        out_dir: directory of the recordings (created); ``<name>.npz`` each, and whatever the rig
            saves beside it (a simulated rig saves its truth record there).
        scheduler: None for a ``LocalCluster`` of ``workers`` processes (started and closed here);
            ``"serial"`` to run in this process, one after the other; a scheduler address
            (``"tcp://host:8786"``) or a ``distributed.Client`` to use a running cluster (its
            workers need obr_pin installed; start them with ``--nthreads 1``).
        workers: processes of the local cluster (default: the cores this process may use).
        progress: a tqdm bar (``tqdm.auto``: a widget in notebooks), counting skipped recordings.
        resume: skip experiments whose recording exists, loads and is complete; False runs all.

    Returns:
        The recordings in the experiments' order (loaded from their files on access).

    Raises:
        InputError: malformed arguments, duplicate names, an unwritable ``out_dir``.
        CampaignError: some experiments failed (``.errors``: one :class:`~obr_pin.errors.TaskError`
            per experiment, naming it, with the worker's error and traceback); every other
            experiment has run and is saved, so running the campaign again redoes only those.
    """
    experiments = list(experiments)
    for experiment in experiments:
        if not isinstance(experiment, Experiment):
            raise InputError(f"experiments must be Experiment objects, not {type(experiment).__name__}")
    if not callable(rig_factory):
        raise InputError(f"rig_factory must build a rig (a class or a partial), not {rig_factory!r}")
    _check_unique([e.name for e in experiments], "experiment")
    directory = _prepare(out_dir)
    paths = [recording_path(directory, e) for e in experiments]
    jobs = [
        Job(e.name, _execute, (e, rig_factory, str(path)), path, _complete_recording(e))
        for e, path in zip(experiments, paths, strict=True)
    ]
    run_jobs(jobs, scheduler=scheduler, workers=workers, progress=progress, resume=resume, unit="run")
    return RecordingSet(paths)


def run_tasks(
    tasks: Sequence[Task],
    *,
    out_dir: str | os.PathLike[str] | None = None,
    scheduler: object = None,
    workers: int | None = None,
    progress: bool = True,
    resume: bool = True,
) -> list[Any]:
    """Run plain function calls as tasks (same engine and options as :func:`run_campaign`).

    With ``out_dir``, each result is written as it arrives to ``<name>.json`` (atomic; the result
    must be JSON-serialisable), and a later call skips the tasks whose file holds a result of the
    same name. Without it, nothing is saved and everything runs.

    Returns:
        The results in the tasks' order.

    Raises:
        InputError: malformed arguments, duplicate names.
        CampaignError: some tasks failed (``.errors``, one :class:`~obr_pin.errors.TaskError` each).
    """
    tasks = list(tasks)
    for task in tasks:
        if not isinstance(task, Task):
            raise InputError(f"tasks must be Task objects, not {type(task).__name__}")
    _check_unique([t.name for t in tasks], "task")
    directory = None if out_dir is None else _prepare(out_dir)
    jobs = []
    for task in tasks:
        path = None if directory is None else directory / f"{task.name}.json"
        arguments = (task, None if path is None else str(path))
        jobs.append(Job(task.name, _call, arguments, path, _stored_result(task.name)))
    results = run_jobs(jobs, scheduler=scheduler, workers=workers, progress=progress, resume=resume, unit="task")
    return [results[job.name] for job in jobs]


def run_tasks_collect(
    tasks: Sequence[Task],
    *,
    out_dir: str | os.PathLike[str],
    scheduler: object = None,
    workers: int | None = None,
    progress: bool = True,
) -> tuple[list[Any], tuple[TaskError, ...]]:
    """:func:`run_tasks` for a Monte Carlo that reports what it has: the results of the tasks that
    succeeded (now or in an earlier call; in the tasks' order) and the failures (empty if none),
    instead of one :class:`~obr_pin.errors.CampaignError` for the lot.

    Raises:
        InputError: as :func:`run_tasks`.
    """
    try:
        return run_tasks(tasks, out_dir=out_dir, scheduler=scheduler, workers=workers, progress=progress), ()
    except CampaignError as error:
        survivors = [r for r in saved_results(tasks, out_dir=out_dir) if r is not None]
        return survivors, tuple(error.errors)


def saved_results(tasks: Sequence[Task], *, out_dir: str | os.PathLike[str]) -> list[Any]:
    """The results :func:`run_tasks` saved under ``out_dir`` for ``tasks``, in their order, None
    where a task has no intact result file (not run, failed, or corrupt): what is left to report
    after a :class:`~obr_pin.errors.CampaignError`.

    Raises:
        InputError: a task that is not a :class:`Task`.
    """
    directory = Path(out_dir)
    out: list[Any] = []
    for task in tasks:
        if not isinstance(task, Task):
            raise InputError(f"tasks must be Task objects, not {type(task).__name__}")
        path = directory / f"{task.name}.json"
        try:
            out.append(_stored_result(task.name)(path) if path.exists() else None)
        except DataError:
            out.append(None)
    return out


# ---------------------------------------------------------------------- the tasks (run in workers)
def _execute(experiment: Experiment, rig_factory: Callable[[], Rig], path: str) -> str:
    """Build a rig, run one experiment on it and save its recording at ``path``."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        rig = rig_factory()
        execute = getattr(rig, "execute", None)
        if not callable(execute):
            raise InputError(f"rig_factory built a {type(rig).__name__}, which has no execute(experiment, save_to=...)")
        recording = execute(experiment, save_to=path, progress=False)  # the campaign has its own bar
        if not isinstance(recording, Recording):
            raise InputError(f"the rig returned a {type(recording).__name__}, not a Recording")
        if not Path(path).exists():  # a rig that does not save: save for it
            recording.save(path)
    return path


def _call(task: Task, path: str | None) -> Any:
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        result = task.function(*task.args, **task.kwargs)
    if path is not None:
        try:
            text = json.dumps({"kind": _RESULT_KIND, "name": task.name, "result": result}, allow_nan=True)
        except (TypeError, ValueError) as error:
            raise InputError(f"task {task.name!r} returned a result that is not JSON-serialisable: {error}") from None
        digest = hashlib.sha256(text.encode()).hexdigest()
        write_text_atomic(path, json.dumps({"sha256": digest, "body": text}))
    return result


# ---------------------------------------------------------------------- completion checks (client)
def _complete_recording(experiment: Experiment) -> Callable[[Path], Any]:
    """A check that ``path`` holds a complete recording of ``experiment`` (returns the path)."""

    def check(path: Path) -> Any:
        recording = Recording.load(path)  # DataError if corrupt
        if recording.name != experiment.name:
            raise DataError(f"{path} holds the recording of {recording.name!r}, not of {experiment.name!r}")
        if "partial" in recording.metadata:
            raise DataError(f"{path} is a partial recording ({recording.metadata['partial']})")
        planned = _as_json(dict(experiment.metadata))
        found = _as_json({k: v for k, v in recording.metadata.items() if k not in ("rig", "partial")})
        if found != planned:
            raise DataError(f"{path} was recorded for another plan of {experiment.name!r} (its metadata differ)")
        crashed = bool(recording.events_of("crash"))
        if not crashed and recording.samples != experiment.samples(recording.period):
            raise DataError(
                f"{path} holds {recording.samples} samples, the experiment plans {experiment.samples(recording.period)}"
            )
        return str(path)

    return check


def _as_json(value: object) -> object:
    return json.loads(json.dumps(value, default=str, allow_nan=True))


def _stored_result(name: str) -> Callable[[Path], Any]:
    def check(path: Path) -> Any:
        try:
            envelope = json.loads(path.read_text(encoding="utf-8"))
            body = envelope["body"]
            if hashlib.sha256(body.encode()).hexdigest() != envelope["sha256"]:
                raise DataError(f"{path}: checksum mismatch")
            content = json.loads(body)
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as error:
            raise DataError(f"{path}: not a task result ({type(error).__name__}: {error})") from None
        if content.get("kind") != _RESULT_KIND or content.get("name") != name:
            raise DataError(f"{path} is not the result of task {name!r}")
        return content["result"]

    return check


def _prepare(out_dir: object) -> Path:
    if not isinstance(out_dir, str | os.PathLike) or str(out_dir) == "":
        raise InputError(f"out_dir must be a directory path, not {out_dir!r}")
    directory = Path(out_dir)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(f"out_dir {str(directory)!r} cannot be created: {error.strerror or error}") from None
    if not os.access(directory, os.W_OK):
        raise InputError(f"out_dir {str(directory)!r} is not writable")
    return directory


def _check_name(name: object, what: str) -> None:
    if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
        raise InputError(f"{what} name must be a non-empty file-name-safe string, not {name!r}")


def _check_unique(names: Sequence[str], what: str) -> None:
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise InputError(f"two {what}s are named {name!r}; names must be unique (they name the files)")
        seen.add(name)
