"""The controlled insertion end to end (obr_pin.workflow.insertion.run_seed) on several drawn robots:
each calibrated and identified from its own recordings, controlled, graded on the truth afterwards.
The quick run on seed 0 is tests/test_examples.py's; these are the default settings (slow)."""

from __future__ import annotations

import functools
import math
import tempfile

import pytest

from obr_pin.errors import InputError
from obr_pin.workflow.insertion import CONTROLLERS, run_job, run_seed

SEEDS = (1, 2, 3)
#: Issue 12's aim for the best controller's true needle-tip RMS [mm].
AIM_BEST_MM = 0.30


@functools.cache
def _report(seed: int) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        return run_seed(seed, quick=False, controllers=CONTROLLERS, out_dir=folder)


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_claims_on_drawn_robots(seed) -> None:
    """Stretch compensation best (it takes the links' tendon stretch under gravity and in motion off,
    and its integral with the friction law at the demanded speed the friction band); every run free
    of crashes and saturation; calibration worth at least 5x on the true tip (the nominal kinematics
    are ~20 mm off)."""
    report = _report(seed)
    grades = report["controllers"]
    true_rms = {name: g["true_tip_rms_mm"] for name, g in grades.items()}
    assert all(math.isfinite(v) for v in true_rms.values()), true_rms
    assert min(true_rms, key=true_rms.get) == "stretch_compensated", true_rms
    for name, g in grades.items():
        assert g["crash"] is None and g["saturated_fraction"] == 0.0, (name, g)
        assert g["true_tip_rms_uncalibrated_mm"] > 5 * g["true_tip_rms_mm"], (name, g)


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_best_controller_aim(seed) -> None:
    """Issue 12's aim, not loosened: the best controller's true tip RMS <= 0.30 mm."""
    report = _report(seed)
    best = min(g["true_tip_rms_mm"] for g in report["controllers"].values())
    assert best <= AIM_BEST_MM, report["controllers"]["stretch_compensated"]


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_computed_torque_below_the_thesis(seed) -> None:
    """Issue 12: the job's computed torque (eq. 48 on the links through the calibrated tendon
    stiffness, the friction law at the demanded speed) below the thesis's 0.678 mm on the true tip.
    Eq. 48 as printed is not (1.8-2.2 mm on seeds 0, 1: ``examples/computed_torque_ablation.py``)."""
    assert _report(seed)["controllers"]["computed_torque"]["true_tip_rms_mm"] < 0.678


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_computed_torque_below_pid_gravity(seed) -> None:
    """Issue 12: computed torque below PID + gravity on the true tip (PID leaves the tendon stretch,
    ~1 mm at the tip, which its encoders cannot see)."""
    grades = _report(seed)["controllers"]
    assert grades["computed_torque"]["true_tip_rms_mm"] < grades["pid_gravity"]["true_tip_rms_mm"]


def test_bad_arguments_raise_before_motion(tmp_path) -> None:
    with pytest.raises(InputError, match="unknown controller"):
        run_job(0, quick=True, controllers=["lqr"], out_dir=tmp_path)
    with pytest.raises(InputError, match="seed"):
        run_job(-2, quick=True, out_dir=tmp_path)
    with pytest.raises(InputError, match="uncalibrated"):
        run_job(0, quick=True, out_dir=tmp_path, uncalibrated=["lqr"])
    run_job_seed = tmp_path / "other"
    run_job_seed.mkdir()
    (run_job_seed / "seed.json").write_text('{"seed": 5}')
    with pytest.raises(InputError, match="holds the results of seed 5"):
        run_job(0, quick=True, out_dir=run_job_seed)
    assert not (tmp_path / "calibration").exists() and not (run_job_seed / "calibration").exists()


def test_the_runs_in_worker_processes_give_the_serial_results(tmp_path) -> None:
    """The job's runs shared with a spawned worker (the design-belief run during the calibration)
    give the same grades as all in this process: the plants are seeded, the laws are the same code.
    The second job resumes the first's calibration and identification from ``out_dir``."""
    options = {"quick": True, "controllers": ("pid_gravity", "computed_torque"), "out_dir": tmp_path}
    serial = run_job(0, workers=1, uncalibrated=("computed_torque",), **options).report
    parallel = run_job(0, workers=2, uncalibrated=("computed_torque",), **options).report
    assert parallel["timings_s"]["workers"] == 2 and serial["timings_s"]["workers"] == 1
    assert parallel["controllers"] == serial["controllers"]
    assert parallel["controllers"]["computed_torque"]["true_tip_rms_uncalibrated_mm"] > 5.0  # ran, on the design model
    with pytest.raises(InputError, match="workers"):
        run_job(0, workers=0, **options)
