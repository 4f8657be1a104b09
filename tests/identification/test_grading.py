"""The graders themselves: a calibration made of the truth scores (almost) zero, and the encoder
offsets they grade against are where the plant's counts are zero."""

from __future__ import annotations

import math

import numpy as np
import pytest

from obr_pin.grading.calibration import grade, true_encoder_offsets
from obr_pin.identification.calibration import Calibration
from obr_pin.parameters import stage_transform_to_arguments
from obr_pin.sim import Plant, as_built


def perfect(params) -> Calibration:
    """The calibration a perfect procedure would write: the truth's own values."""
    stage = stage_transform_to_arguments(params.robot().params.transform_front_to_back)
    return Calibration(
        gear_ratio=params.drive.gear_ratio,
        gear_ratio_sigma=np.zeros(5),
        theta_at_zero=true_encoder_offsets(params),
        theta_at_zero_sigma=np.zeros(5),
        counts_per_revolution=params.counts_per_revolution,
        tendon_stiffness=params.drive.tendon_stiffness,
        tendon_stiffness_sigma=np.zeros(5),
        stage=np.array(list(stage.values())),
        stage_sigma=np.zeros(6),
        needle_offset=np.array([params.xacro["needle_offset_x"], params.xacro["needle_offset_y"]]),
        needle_offset_sigma=np.zeros(2),
        theta_lower=params.stops.lower,
        theta_upper=params.stops.upper,
        theta_lower_sigma=np.zeros(5),
        theta_upper_sigma=np.zeros(5),
        limits_measured=np.ones((5, 2), dtype=bool),
    )


def test_the_true_offsets_are_where_the_counts_are_zero() -> None:
    params = as_built(seed=4)
    plant = Plant(params)
    np.testing.assert_allclose(true_encoder_offsets(params), plant.encoders.zero * params.drive.gear_ratio, atol=1e-13)


@pytest.mark.parametrize("seed", [1, 2])
def test_the_truth_scores_zero_but_the_gravity_floor(seed) -> None:
    """Every graded error is zero to rounding; the tip keeps the floor of the stretch compensation,
    whose gravity model (the xacro's masses) misses the as-built bodies' mass and centre-of-mass
    errors: below 0.07 mm RMS (a third of the 0.2 mm aim)."""
    params = as_built(seed=seed)
    scores = grade(perfect(params), params, poses=25)
    for key in (
        "stage_transform_err_mm",
        "stage_transform_err_deg",
        "gear_ratio_rel_err_max",
        "limits_err_deg_max",
        "encoder_offset_err_deg_max",
        "needle_offset_err_deg",
        "tendon_stiffness_rel_err_max",
    ):
        assert scores[key] < 1e-9, key
    assert scores["calibrated_tip_rms_mm"] < 0.07
    assert scores["nominal_tip_rms_mm"] > 5.0  # the design conversion and model: millimetres off
    assert not scores["limits_not_measured"]
    assert math.isfinite(scores["calibrated_tip_max_mm"])


@pytest.mark.parametrize("seed", [15, 31])
def test_graded_poses_keep_the_needle_inside_its_travel(seed) -> None:
    """Seeded, inside the limits, and the needle's slide through the front gimbal NEEDLE_MARGIN inside
    0 .. l_n (on seeds 15 and 31 an unmargined pose had the hub 3 um from the gimbal centre, which
    the calibrated model, 0.1 mm off, saw as disengaged)."""
    from obr_pin.grading.calibration import NEEDLE_MARGIN, graded_poses

    robot = as_built(seed=seed).robot()
    poses = graded_poses(robot, 60, seed=0)
    assert poses.shape == (60, 5)
    np.testing.assert_array_equal(poses, graded_poses(robot, 60, seed=0))
    assert np.all((poses >= robot.theta_lower) & (poses <= robot.theta_upper))
    for theta in poses:
        front, _ = robot.stage_points(theta)
        slide = (robot.needle_tip(theta) - front) @ robot.needle_direction(theta)
        assert NEEDLE_MARGIN <= slide <= robot.params.l_n - NEEDLE_MARGIN
