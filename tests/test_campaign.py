"""The campaign engine: saving as runs end, resuming, re-running damaged files, typed task errors,
plain-function tasks, and one-thread workers (obr_pin.experiment.campaign)."""

from __future__ import annotations

import functools
import json
import operator
import os
import threading
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from obr_pin.errors import CampaignError, InputError, TaskError
from obr_pin.experiment import Experiment, HeldReference, Recording
from obr_pin.experiment.campaign import (
    RecordingSet,
    Task,
    recording_path,
    run_campaign,
    run_tasks,
    run_tasks_collect,
    saved_results,
)
from obr_pin.frozen import FrozenDict
from obr_pin.identification.frf_protocol import SineDwellController
from obr_pin.sim import Plant, nominal
from obr_pin.sim.truth import truth_path


@pytest.fixture(scope="module")
def params():
    return nominal()


@pytest.fixture(scope="module")
def model(params):
    return params.robot()


def _experiments(params, model, count: int, *, duration: float = 0.05, period: float = 1e-3) -> list[Experiment]:
    plant = Plant(params)
    conversion = plant.design_conversion()
    gravity = model.gravity_torque(model.home)
    factory = functools.partial(  # picklable: the controller builds its model in the worker
        SineDwellController, FrozenDict(dict(params.load_arguments)), conversion.gear_ratio, np.full(5, 5.0),
        np.full(5, 0.1), gravity, axis=1, frequency=20.0, amplitude=0.01, start=0.0, period=period,
    )  # fmt: skip
    return [
        Experiment(
            name=f"hold-{k}",
            duration=duration,
            controller=factory,
            reference=HeldReference(model.home),
            conversion=conversion,
            start=model.home,
            held_command=conversion.gear_ratio * gravity,
            metadata={"k": k},
        )
        for k in range(count)
    ]


def _controller_of(lock):  # a factory holding a lock: no pickler ships it
    raise AssertionError("never called")


class CountingRig:
    """A rig factory that counts the rigs it built (serial mode: in this process)."""

    built = 0
    stop_at: int | None = None

    def __init__(self, params) -> None:
        self.params = params

    def __call__(self) -> Plant:
        type(self).built += 1
        if self.stop_at is not None and type(self).built == self.stop_at:
            raise KeyboardInterrupt  # what Ctrl-C in the middle of a campaign looks like
        return Plant(self.params)


@pytest.fixture
def counting(params):
    CountingRig.built, CountingRig.stop_at = 0, None
    return CountingRig(params)


def test_serial_campaign_saves_every_recording_and_its_truth(tmp_path, params, model, counting):
    experiments = _experiments(params, model, 3)
    recordings = run_campaign(experiments, counting, tmp_path, scheduler="serial", progress=False)
    assert isinstance(recordings, RecordingSet) and len(recordings) == 3
    assert counting.built == 3
    for experiment, recording, path in zip(experiments, recordings, recordings.paths, strict=True):
        assert recording.name == experiment.name and recording.samples == 50
        assert path == recording_path(tmp_path, experiment)
        assert truth_path(path).exists()  # the simulated rig saved its truth beside
        assert recording.metadata["k"] == experiment.metadata["k"]


def test_resume_skips_complete_files_and_reruns_damaged_ones(tmp_path, params, model, counting):
    experiments = _experiments(params, model, 5)
    run_campaign(experiments, counting, tmp_path, scheduler="serial", progress=False)
    assert counting.built == 5
    paths = [recording_path(tmp_path, e) for e in experiments]
    # 0: intact; 1: truncated; 2: deleted; 3: a checkpoint of an interrupted run; 4: another plan's
    data = paths[1].read_bytes()
    paths[1].write_bytes(data[: len(data) // 2])
    paths[2].unlink()
    partial = Recording.load(paths[3])
    replace(partial.head(20), metadata={**partial.metadata, "partial": "interrupted by KeyboardInterrupt"}).save(
        paths[3]
    )
    other = Recording.load(paths[4])
    replace(other, metadata={**other.metadata, "k": 99}).save(paths[4])
    before = paths[0].stat().st_mtime_ns
    CountingRig.built = 0
    recordings = run_campaign(experiments, counting, tmp_path, scheduler="serial", progress=False)
    assert counting.built == 4  # all but the intact one
    assert paths[0].stat().st_mtime_ns == before
    assert [r.samples for r in recordings] == [50] * 5
    assert all("partial" not in r.metadata for r in recordings)
    assert recordings[4].metadata["k"] == 4


def test_an_interrupted_campaign_resumes_where_it_stopped(tmp_path, params, model, counting):
    experiments = _experiments(params, model, 4)
    CountingRig.stop_at = 3
    with pytest.raises(KeyboardInterrupt):
        run_campaign(experiments, counting, tmp_path, scheduler="serial", progress=False)
    done = [recording_path(tmp_path, e).exists() for e in experiments]
    assert done == [True, True, False, False]
    CountingRig.built, CountingRig.stop_at = 0, None
    run_campaign(experiments, counting, tmp_path, scheduler="serial", progress=False)
    assert counting.built == 2


def test_resume_false_runs_everything_again(tmp_path, params, model, counting):
    experiments = _experiments(params, model, 2)
    run_campaign(experiments, counting, tmp_path, scheduler="serial", progress=False)
    run_campaign(experiments, counting, tmp_path, scheduler="serial", progress=False, resume=False)
    assert counting.built == 4


def test_failed_experiments_are_named_and_the_others_saved(tmp_path, params, model, counting):
    experiments = _experiments(params, model, 3)
    wrong = _experiments(params, model, 1, period=2e-3)[0]  # a controller built for another rate
    experiments[1] = replace(wrong, name="wrong-rate")
    with pytest.raises(CampaignError) as caught:
        run_campaign(experiments, counting, tmp_path, scheduler="serial", progress=False)
    error = caught.value
    assert [e.name for e in error.errors] == ["wrong-rate"]
    assert isinstance(error.errors[0], TaskError) and error.errors[0].error_type == "InputError"
    assert "period" in error.errors[0].detail and "Traceback" in error.errors[0].worker_traceback
    assert error.completed == 2 and error.total == 3
    assert recording_path(tmp_path, experiments[0]).exists() and recording_path(tmp_path, experiments[2]).exists()


def test_bad_arguments_are_refused(tmp_path, params, model, counting):
    experiments = _experiments(params, model, 2)
    closure = replace(
        experiments[0], name="unpicklable", controller=functools.partial(_controller_of, threading.Lock())
    )
    with pytest.raises(InputError, match="unpicklable"):
        run_campaign([closure], functools.partial(Plant, params), tmp_path, workers=1, progress=False)
    with pytest.raises(InputError, match="unique"):
        run_campaign([experiments[0], experiments[0]], counting, tmp_path, scheduler="serial")
    with pytest.raises(InputError, match="Experiment"):
        run_campaign(["not an experiment"], counting, tmp_path, scheduler="serial")  # type: ignore[list-item]
    with pytest.raises(InputError, match="scheduler"):
        run_campaign(experiments, counting, tmp_path, scheduler=42)
    with pytest.raises(InputError, match="workers"):
        run_campaign(experiments, counting, tmp_path, workers=0)
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match="out_dir"):
        run_campaign(experiments, counting, tmp_path / "file" / "x", scheduler="serial")


def test_plain_tasks_run_and_resume_from_json(tmp_path):
    tasks = [Task(f"add-{k}", operator.add, (k, 10)) for k in range(3)]
    assert run_tasks(tasks, scheduler="serial", progress=False) == [10, 11, 12]
    assert run_tasks(tasks, out_dir=tmp_path, scheduler="serial", progress=False) == [10, 11, 12]
    # a stored result is used, not recomputed: change what the file says (with a valid checksum)
    stored = json.loads((tmp_path / "add-1.json").read_text())
    body = json.loads(stored["body"])
    body["result"] = 1000
    text = json.dumps(body)
    import hashlib

    (tmp_path / "add-1.json").write_text(
        json.dumps({"sha256": hashlib.sha256(text.encode()).hexdigest(), "body": text})
    )
    (tmp_path / "add-2.json").write_text("{not json")  # damaged: recomputed
    assert run_tasks(tasks, out_dir=tmp_path, scheduler="serial", progress=False) == [10, 1000, 12]


def test_a_failing_task_is_a_typed_error(tmp_path):
    import math

    tasks = [Task("fine", math.sqrt, (4.0,)), Task("negative", math.sqrt, (-1.0,))]
    with pytest.raises(CampaignError) as caught:
        run_tasks(tasks, scheduler="serial", progress=False)
    assert caught.value.errors[0].name == "negative" and caught.value.errors[0].error_type == "ValueError"


def test_saved_results_are_what_survived_a_failed_campaign(tmp_path):
    import math

    tasks = [Task("fine", math.sqrt, (4.0,)), Task("negative", math.sqrt, (-1.0,)), Task("later", math.sqrt, (9.0,))]
    with pytest.raises(CampaignError):
        run_tasks(tasks, out_dir=tmp_path, scheduler="serial", progress=False)
    assert saved_results(tasks, out_dir=tmp_path) == [2.0, None, 3.0]
    (tmp_path / "later.json").write_text("{damaged")
    assert saved_results(tasks, out_dir=tmp_path) == [2.0, None, None]
    assert saved_results(tasks, out_dir=tmp_path / "nowhere") == [None, None, None]
    with pytest.raises(InputError, match="Task"):
        saved_results(["fine"], out_dir=tmp_path)  # type: ignore[list-item]


def test_collecting_keeps_the_survivors_and_names_the_failures(tmp_path):
    import math

    tasks = [Task("fine", math.sqrt, (4.0,)), Task("negative", math.sqrt, (-1.0,)), Task("later", math.sqrt, (9.0,))]
    results, errors = run_tasks_collect(tasks, out_dir=tmp_path, scheduler="serial", progress=False)
    assert results == [2.0, 3.0]
    assert [(e.name, e.error_type) for e in errors] == [("negative", "ValueError")]
    results, errors = run_tasks_collect(tasks[::2], out_dir=tmp_path, scheduler="serial", progress=False)
    assert results == [2.0, 3.0] and errors == ()


def _thread_settings() -> dict[str, object]:
    from threadpoolctl import threadpool_info

    return {
        "numba": os.environ.get("NUMBA_NUM_THREADS"),
        "openblas": os.environ.get("OPENBLAS_NUM_THREADS"),
        "pools": sorted({int(p["num_threads"]) for p in threadpool_info()}),
        "pid": os.getpid(),
    }


def test_a_running_cluster_by_its_address_gives_the_serial_recordings(tmp_path, params, model):
    from distributed import Client, LocalCluster

    experiments = _experiments(params, model, 3)
    wrong = replace(_experiments(params, model, 1, period=2e-3)[0], name="wrong-rate")
    serial = run_campaign(experiments, functools.partial(Plant, params), tmp_path / "serial", scheduler="serial",
                          progress=False)  # fmt: skip
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0") as cluster, Client(cluster) as client:
        with pytest.raises(CampaignError) as caught:
            run_campaign([*experiments, wrong], functools.partial(Plant, params), tmp_path / "cluster",
                         scheduler=client.scheduler.address, progress=False)  # fmt: skip
    assert [e.name for e in caught.value.errors] == ["wrong-rate"]
    assert caught.value.errors[0].error_type == "InputError"
    parallel = RecordingSet([recording_path(tmp_path / "cluster", e) for e in experiments])
    for a, b in zip(serial, parallel, strict=True):  # a fresh rig per experiment: identical runs
        np.testing.assert_array_equal(a.counts, b.counts)
        np.testing.assert_array_equal(a.applied, b.applied)


def test_the_local_cluster_runs_one_thread_workers():
    settings = run_tasks([Task(f"threads-{k}", _thread_settings) for k in range(2)], workers=2, progress=False)
    for setting in settings:
        assert setting["numba"] == "1" and setting["openblas"] == "1"  # set before the workers start
        assert setting["pools"] in ([], [1])  # every BLAS/OpenMP pool in the worker runs one thread
        assert setting["pid"] != os.getpid()


def test_recording_set_is_a_lazy_sequence(tmp_path, params, model, counting):
    experiments = _experiments(params, model, 2)
    recordings = run_campaign(experiments, counting, tmp_path, scheduler="serial", progress=False)
    assert isinstance(recordings[1:], RecordingSet) and len(recordings[1:]) == 1
    assert recordings[-1].name == "hold-1"
    assert all(isinstance(p, Path) for p in recordings.paths)


def test_a_cluster_without_workers_ends_the_campaign_instead_of_waiting(monkeypatch, tmp_path):
    """A cluster whose workers died or never came: after NO_WORKER_TIMEOUT the unfinished tasks
    are reported as NoWorkerError, the finished ones kept (a bounded wait, not a hang)."""
    import math

    from distributed import Client, LocalCluster

    from obr_pin.experiment import campaign_engine

    monkeypatch.setattr(campaign_engine, "NO_WORKER_TIMEOUT", 1.5)
    tasks = [Task(f"root-{k}", math.sqrt, (float(k),)) for k in range(3)]
    with LocalCluster(n_workers=0, processes=False, dashboard_address=":0") as cluster, Client(cluster) as client:
        results, errors = run_tasks_collect(tasks, out_dir=tmp_path, scheduler=client, progress=False)
    assert results == []
    assert [(e.name, e.error_type) for e in errors] == [(t.name, "NoWorkerError") for t in tasks]
    assert "no worker for 1.5 s" in errors[0].detail
