"""The calibration chain on the simulated robot, graded against its truth on several seeds.

The quick protocol runs by default (about 100 s of robot time per seed); the full one is ``slow``.
Every test grades through :mod:`obr_pin.grading.calibration`, after the chain, which never sees the truth.
"""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from obr_pin.experiment import EncoderConversion
from obr_pin.grading.calibration import grade, true_encoder_offsets
from obr_pin.identification import CALIBRATION_LAYOUT, chain, homing
from obr_pin.sim import Plant, as_built, nominal
from obr_pin.sim.as_built import CALIBRATED_GEAR_RATIO
from obr_pin.sim.parameters import STOP_STIFFNESS

#: Seed 1's quick calibration is pinned against the same aims by tests/test_identify_example.py
#: (the whole identification on seed 1), so this file takes the other two of the three pinned seeds.
SEEDS = (2, 3)
#: The aims (issue 10), with the needle offset's, which the issue leaves open: 0.15 deg moves the
#: tip by ~0.1 mm on average over the workspace, half the tip's budget.
AIMS = {
    "stage_transform_err_mm": 0.5,
    "stage_transform_err_deg": 0.05,
    "gear_ratio_rel_err_max": 0.003,
    "limits_err_deg_max": 0.1,
    "encoder_offset_err_deg_max": 0.1,
    "needle_offset_err_deg": 0.15,
    "calibrated_tip_rms_mm": 0.2,
}
_RUNS: dict[tuple[int, str], tuple[chain.ChainResult, object, object]] = {}


class Replay:
    """A rig that has nothing to run: every recording must come from the directory."""

    control_period = 1e-3

    def execute(self, experiment, *, save_to=None, progress=False):
        raise AssertionError(f"the chain asked to run {experiment.name} although its recording was saved")


def _run(seed: int, settings: chain.ChainSettings, kind: str, tmp_path_factory) -> tuple:
    key = (seed, kind)
    if key not in _RUNS:
        params = as_built(seed=seed)
        out = tmp_path_factory.mktemp(f"chain_{kind}_{seed}")
        result = chain.run_chain(
            Plant(params, layout=CALIBRATION_LAYOUT), nominal=nominal(), settings=settings, out_dir=out
        )
        _RUNS[key] = (result, params, out)
    return _RUNS[key]


@pytest.fixture(scope="session", params=SEEDS)
def quick(request, tmp_path_factory):
    return _run(request.param, chain.ChainSettings.quick(), "quick", tmp_path_factory)


def test_the_quick_chain_meets_the_aims(quick) -> None:
    result, params, _ = quick
    scores = grade(result.calibration, params, poses=40)
    for key, aim in AIMS.items():
        assert scores[key] <= aim, f"{key} = {scores[key]:.4g} > {aim}"
    assert scores["nominal_tip_rms_mm"] > 25 * scores["calibrated_tip_rms_mm"]  # the design belief: millimetres
    assert sorted(scores["limits_not_measured"]) == ["theta3_max", "theta3_min"]  # not reachable with the needle in


def test_the_reported_uncertainty_covers_the_errors(quick) -> None:
    """Each offset, ratio and measured stop within 4 sigma of its reported one sigma (a Gaussian
    error exceeds 4 sigma once in 16,000; a model missing something shows as far more)."""
    result, params, _ = quick
    c = result.calibration
    assert np.all(np.abs(c.theta_at_zero - true_encoder_offsets(params)) < 4 * c.theta_at_zero_sigma)
    assert np.all(np.abs(c.gear_ratio - params.drive.gear_ratio) < 4 * c.gear_ratio_sigma)
    for estimate, sigma, truth, measured in (
        (c.theta_lower, c.theta_lower_sigma, params.stops.lower, c.limits_measured[:, 0]),
        (c.theta_upper, c.theta_upper_sigma, params.stops.upper, c.limits_measured[:, 1]),
    ):
        assert np.all(np.abs(estimate - truth)[measured] < 4 * sigma[measured])


def test_the_estimates_do_not_depend_on_the_truth_files(tmp_path_factory, tmp_path) -> None:
    """The same recordings with the plant's truth records deleted give the same calibration, to
    the last bit (and the chain resumes from saved recordings without running anything). One seed:
    the estimators are the same code on every seed."""
    result, _, out = _run(SEEDS[0], chain.ChainSettings.quick(), "quick", tmp_path_factory)
    copy = tmp_path / "replay"
    shutil.copytree(out / "recordings", copy / "recordings")
    truths = list((copy / "recordings").glob("*.truth.npz"))
    assert truths  # the plant saved them beside the recordings
    for path in truths:
        path.unlink()
    replay = chain.run_chain(Replay(), nominal=nominal(), settings=chain.ChainSettings.quick(), out_dir=copy)
    for name in (
        "gear_ratio",
        "theta_at_zero",
        "tendon_stiffness",
        "stage",
        "needle_offset",
        "theta_lower",
        "theta_upper",
        "gear_ratio_sigma",
        "theta_at_zero_sigma",
    ):
        np.testing.assert_array_equal(
            getattr(replay.calibration, name), getattr(result.calibration, name), err_msg=name
        )


def test_the_calibrated_robot_loads_from_the_file(quick) -> None:
    import obr_pin

    result, _, out = quick
    robot = obr_pin.load(calibration=out / "calibration.json")
    np.testing.assert_allclose(robot.params.gear_ratio, result.calibration.gear_ratio)
    assert (out / "report.json").exists()


@pytest.mark.parametrize("seed", SEEDS)
def test_quoting_the_thesis_misses_the_truth(seed) -> None:
    """Table 3's calibrated ratios, the design conversion's zero at home and the nominal limits are
    each off the truth of every graded seed by more than the aims (eq. 14: test_stage_transform)."""
    params = as_built(seed=seed)
    assert np.max(np.abs(np.array(CALIBRATED_GEAR_RATIO) / params.drive.gear_ratio - 1)) > 0.003
    robot = nominal().robot()
    stops = np.concatenate([params.stops.lower - robot.theta_lower, params.stops.upper - robot.theta_upper])
    assert np.min(np.abs(np.rad2deg(stops))) > 0.1
    assert np.max(np.abs(np.rad2deg(true_encoder_offsets(params) - robot.home))) > 0.1


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_the_full_chain_meets_the_aims(seed, tmp_path_factory) -> None:
    result, params, _ = _run(seed, chain.ChainSettings.full(), "full", tmp_path_factory)
    scores = grade(result.calibration, params, poses=60)
    for key, aim in AIMS.items():
        assert scores[key] <= aim, f"{key} = {scores[key]:.4g} > {aim}"


@pytest.mark.slow
def test_rehoming_after_a_new_power_up(tmp_path_factory) -> None:
    """A robot powered up in another pose: presses on the calibrated stops (approaches from 8 deg
    inside, since before homing the offsets are only known to the power-up's few degrees) find the
    new offsets of axes 1, 2, 4, 5 within 0.1 deg, without motion capture."""
    from dataclasses import replace

    result, params, _ = _run(1, chain.ChainSettings.quick(), "quick", tmp_path_factory)
    calibration = result.calibration
    moved = replace(params, power_up=params.power_up + np.deg2rad([1.5, -2.0, 0.0, 2.5, -1.0]))
    plant = Plant(moved, layout=CALIBRATION_LAYOUT)
    robot = calibration.robot(rotor_as_armature=False)
    prior = EncoderConversion(calibration.gear_ratio, robot.home, calibration.counts_per_revolution)
    experiments, _ = homing.protocol(robot, prior, inside_deg=8.0, capture=False)
    recordings = [plant.execute(e) for e in experiments]
    stops = homing.StopEstimate(
        calibration.theta_lower,
        calibration.theta_upper,
        calibration.theta_lower_sigma,
        calibration.theta_upper_sigma,
        calibration.limits_measured,
        np.zeros((5, 2)),
        np.zeros((5, 2)),
    )
    conversion, sigma, homed = homing.rehome(
        recordings,
        robot=robot,
        stops=stops,
        prior=prior,
        compliance=1 / calibration.tendon_stiffness,
        stop_stiffness=np.full(5, STOP_STIFFNESS),
    )
    errors = np.rad2deg(np.abs(conversion.theta_at_zero - true_encoder_offsets(moved)))
    assert homed.tolist() == [True, True, False, True, True]
    assert np.all(errors[homed] < 0.1), errors
    assert math.isfinite(float(np.max(sigma)))
