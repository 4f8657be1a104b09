"""Graders of a calibration against the simulated robot's truth (tests and examples only).

A grader reads the as-built parameter set (:func:`obr_pin.sim.as_built.as_built`), which no
identification code may see. The calibration is taken by its public face (duck-typed: the
attributes of :class:`obr_pin.identification.calibration.Calibration`), so this module imports
nothing of the identification side.

The metric that matters is the needle tip (:func:`tip_errors`): over seeded poses across the
workspace (:func:`graded_poses`: the needle engaged in the front gimbal with :data:`NEEDLE_MARGIN`
to spare at either end, so that a model a fraction of a millimetre off can close every pose too),
held at rest (the plant placed at the true angles with its tendons loaded by gravity),
the true tip against the tip the calibrated model computes from the same encoder counts (with the
stretch compensation of ``Calibration.link_angles``); and, for comparison, the tip the nominal
model computes from the counts through the design conversion (thesis Table 3's design ratios,
encoder zero at home, no stretch compensation: what the software knows before calibrating).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from obr_pin.errors import ObrPinError
from obr_pin.robot import load
from obr_pin.sampling import random_thetas
from obr_pin.sim.parameters import PlantParameters, nominal
from obr_pin.sim.plant import Plant

__all__ = ["KINEMATIC_METRICS", "NEEDLE_MARGIN", "grade", "graded_poses", "tip_errors", "true_encoder_offsets"]

#: The kinematic figures of :func:`grade` that issue 10 names (besides the needle's offset and the
#: tip residual), in the reports' order.
KINEMATIC_METRICS: tuple[str, ...] = (
    "stage_transform_err_mm",
    "stage_transform_err_deg",
    "gear_ratio_rel_err_max",
    "limits_err_deg_max",
    "encoder_offset_err_deg_max",
)

FloatArray = npt.NDArray[np.float64]
#: [m] the needle's slide through the front gimbal stays this far inside its travel (0 .. l_n) at a
#: graded pose: a pose with the hub at the gimbal centre is the workspace's edge, where a model
#: 0.1 mm off sees the needle out (chosen: a few times the calibration's tip residual).
NEEDLE_MARGIN = 2e-3


def graded_poses(robot: Any, count: int, *, seed: int) -> FloatArray:
    """``count`` (count, 5) [rad] poses drawn uniformly inside the actuated limits that ``robot`` (the
    truth's model) can take with the needle :data:`NEEDLE_MARGIN` inside its travel (seeded)."""
    rng = np.random.default_rng(seed)
    length = float(robot.params.l_n)
    kept: list[FloatArray] = []
    while len(kept) < count:
        for theta in random_thetas(robot, count, seed=rng):
            front, _ = robot.stage_points(theta, check_limits=False)
            tip = robot.needle_tip(theta, check_limits=False)
            slide = float((tip - front) @ robot.needle_direction(theta, check_limits=False))
            if NEEDLE_MARGIN <= slide <= length - NEEDLE_MARGIN:
                kept.append(theta)
    return np.array(kept[:count])


def true_encoder_offsets(params: PlantParameters) -> FloatArray:
    """(5,) [rad] the motors' readings, in link units, where the counts are zero: r phi at power-up,
    with phi the motor angles the plant powers up with (the links at ``power_up`` held by tendons
    stretched by gravity: theta + G(theta) / k)."""
    robot = params.robot()
    gravity = robot.gravity_torque(params.power_up, check_limits=False)
    return params.power_up + gravity / params.drive.tendon_stiffness


def tip_errors(
    params: PlantParameters, calibration: Any, *, poses: int = 40, seed: int = 0
) -> tuple[FloatArray, FloatArray, int]:
    """Tip errors [m] at ``poses`` seeded rest poses across the workspace (:func:`graded_poses`):
    (calibrated (P,), nominal (P,), nominal poses the nominal model could not close)."""
    plant = Plant(params)
    thetas = graded_poses(plant.robot, poses, seed=seed)
    model = load(calibration=calibration, rotor_as_armature=False)
    design = nominal()
    nominal_model = load(rotor_as_armature=False, **dict[str, Any](design.load_arguments))
    design_conversion = plant.design_conversion()
    calibrated, uncalibrated, failures = [], [], 0
    for theta in thetas:
        plant.reset(theta)
        counts = plant.counts
        truth = plant.needle_tip()
        estimate = calibration.link_angles(counts, robot=model)
        calibrated.append(float(np.linalg.norm(model.needle_tip(estimate, check_limits=False) - truth)))
        try:
            tip = nominal_model.needle_tip(design_conversion.theta(counts), check_limits=False)
            uncalibrated.append(float(np.linalg.norm(tip - truth)))
        except ObrPinError:
            failures += 1
    return np.array(calibrated), np.array(uncalibrated), failures


def grade(calibration: Any, params: PlantParameters, *, poses: int = 40, seed: int = 0) -> dict[str, Any]:
    """The graded figures of a calibration against the truth ``params`` (JSON-ready):
    ``stage_transform_err_mm``, ``stage_transform_err_deg`` (the angle of the rotation error),
    ``gear_ratio_rel_err_max``, ``limits_err_deg_max`` (over the measured stops; the others are
    listed in ``limits_not_measured`` with their errors in ``limits_err_deg``),
    ``encoder_offset_err_deg_max``, ``needle_offset_err_deg`` (the norm of both angles' errors),
    ``tendon_stiffness_rel_err_max``, ``calibrated_tip_rms_mm`` / ``_max_mm``, ``nominal_tip_rms_mm``
    / ``_max_mm`` (see :func:`tip_errors`)."""
    true_robot = params.robot()
    true_stage = true_robot.params.transform_front_to_back
    stage = calibration.transform_front_to_back
    difference = true_stage.actInv(stage)
    gear = np.asarray(params.drive.gear_ratio)
    offsets = true_encoder_offsets(params)
    limits = np.column_stack([params.stops.lower, params.stops.upper])
    estimated = np.column_stack([calibration.theta_lower, calibration.theta_upper])
    limit_errors = np.rad2deg(estimated - limits)
    measured = np.asarray(calibration.limits_measured, dtype=bool)
    names = [f"theta{i + 1}_{side}" for i in range(5) for side in ("min", "max")]
    needle_true = np.array([params.xacro.get("needle_offset_x", 0.0), params.xacro.get("needle_offset_y", 0.0)])
    calibrated, uncalibrated, failures = tip_errors(params, calibration, poses=poses, seed=seed)
    return {
        "stage_transform_err_mm": float(np.linalg.norm(stage.translation - true_stage.translation) * 1e3),
        "stage_transform_err_deg": float(math.degrees(np.linalg.norm(pin.log3(difference.rotation)))),
        "gear_ratio_rel_err_max": float(np.max(np.abs(np.asarray(calibration.gear_ratio) / gear - 1.0))),
        "gear_ratio_rel_err": (np.asarray(calibration.gear_ratio) / gear - 1.0).tolist(),
        "limits_err_deg_max": float(np.max(np.abs(limit_errors[measured]))) if np.any(measured) else math.nan,
        "limits_err_deg": dict(zip(names, limit_errors.ravel().tolist(), strict=True)),
        "limits_not_measured": [n for n, m in zip(names, measured.ravel(), strict=True) if not m],
        "encoder_offset_err_deg_max": float(
            np.max(np.abs(np.rad2deg(np.asarray(calibration.theta_at_zero) - offsets)))
        ),
        "encoder_offset_err_deg": np.rad2deg(np.asarray(calibration.theta_at_zero) - offsets).tolist(),
        "needle_offset_err_deg": float(
            math.degrees(np.linalg.norm(np.asarray(calibration.needle_offset) - needle_true))
        ),
        "tendon_stiffness_rel_err_max": float(
            np.max(np.abs(np.asarray(calibration.tendon_stiffness) / params.drive.tendon_stiffness - 1.0))
        ),
        "calibrated_tip_rms_mm": float(np.sqrt(np.mean(calibrated**2)) * 1e3),
        "calibrated_tip_max_mm": float(np.max(calibrated) * 1e3),
        "nominal_tip_rms_mm": float(np.sqrt(np.mean(uncalibrated**2)) * 1e3) if uncalibrated.size else math.nan,
        "nominal_tip_max_mm": float(np.max(uncalibrated) * 1e3) if uncalibrated.size else math.nan,
        "nominal_tip_unclosed_poses": failures,
        "tip_poses": poses,
    }
