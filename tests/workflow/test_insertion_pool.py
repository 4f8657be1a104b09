"""The insertion job's run pool (obr_pin.workflow.insertion_pool.RunPool) with stand-in runs: each run
done exactly once, a worker's death costs only the runs unfinished by then (done here), a run's
exception reaches the caller and stops the workers, and the split leaves a lone run here."""

from __future__ import annotations

import multiprocessing
import os
from pathlib import Path

import pytest

from obr_pin.errors import InputError
from obr_pin.workflow.insertion_pool import RunPool


def _run(folder: str, key: str, *, progress: bool = False) -> tuple[str, float]:
    """A stand-in run: notes where it ran (one line a run in ``folder/key``); "die" kills its
    worker, "raise" raises; returns (key, 0)."""
    in_worker = multiprocessing.parent_process() is not None
    with open(Path(folder) / key, "a") as log:
        log.write(("worker" if in_worker else "here") + "\n")
    if key.startswith("die") and in_worker:
        os._exit(3)
    if key.startswith("raise"):
        raise ValueError(f"run {key} failed")
    return key, 0.0


def _where(folder: Path, key: str) -> list[str]:
    return (folder / key).read_text().split()


def test_every_run_once_shared_between_the_workers_and_here(tmp_path) -> None:
    keys = [f"run{k}" for k in range(6)]
    with RunPool(1, progress=False, task=_run) as pool:
        pool.submit("early", str(tmp_path), "early")  # for the workers, as the design-belief runs
        pool.share([(k, (str(tmp_path), k)) for k in keys])
        results = pool.gather(["early", *keys])
    assert results == {k: (k, 0.0) for k in ["early", *keys]}
    places = {k: _where(tmp_path, k) for k in ["early", *keys]}
    assert all(len(p) == 1 for p in places.values()), places  # each exactly once
    assert [places[k][0] for k in keys] == ["worker"] * 3 + ["here"] * 3  # floor(6 * 1 / 2) to the worker
    assert places["early"] == ["worker"]


def test_a_lone_run_stays_here(tmp_path) -> None:
    """One shared run with one worker: floor(1 / 2) = 0 go to the worker (no idle wait here)."""
    with RunPool(1, progress=False, task=_run) as pool:
        pool.share([("only", (str(tmp_path), "only"))])
        assert pool.gather(["only"]) == {"only": ("only", 0.0)}
    assert _where(tmp_path, "only") == ["here"]


def test_a_dead_worker_costs_only_its_unfinished_runs(tmp_path) -> None:
    keys = ["a", "die-b", "c", "d"]
    with RunPool(2, progress=False, task=_run) as pool:
        for k in keys:
            pool.submit(k, str(tmp_path), k)
        results = pool.gather(keys)
    assert results == {k: (k, 0.0) for k in keys}
    assert _where(tmp_path, "die-b")[-1] == "here"  # done again here after its worker died
    for k in ("a", "c", "d"):
        assert _where(tmp_path, k).count("here") <= 1 and len(_where(tmp_path, k)) <= 2, (k, _where(tmp_path, k))


def test_a_failing_run_reaches_the_caller_and_stops_the_workers(tmp_path) -> None:
    with pytest.raises(ValueError, match="raise-a failed"), RunPool(1, progress=False, task=_run) as pool:
        pool.submit("raise-a", str(tmp_path), "raise-a")
        pool.gather(["raise-a"])
    assert _where(tmp_path, "raise-a") == ["worker"]


def test_bad_sizes_are_refused() -> None:
    for size in (-1, 65, 1.5, True, "2"):
        with pytest.raises(InputError, match="size"):
            RunPool(size, progress=False)  # type: ignore[arg-type]
