"""Drive friction from constant-velocity ramps through the disturbance observer (thesis ch. V.3).

Protocol (:func:`ramp_experiments`): each axis in turn strokes back and forth at several motor
speeds, both directions over the same angles, while the others rest; the tracking controller's
feed-forward is the model's gravity, Coriolis and inertia along the reference (thesis: gravity and
Coriolis fed forward, inertia subtracted afterwards).

Estimate (:func:`fit_friction`): the observer (:mod:`obr_pin.identification.dob`), with the moving
axis's whole reflected inertia J_m + r^2 M_ii from the model (so the inertial torque is compensated
inside it, without differentiating the speed), gives d_hat = LPF(r h + f(w)); the model's gravity,
Coriolis and centrifugal torques r h_hat(theta, dtheta) along the measured motion, through the same
low-pass, are subtracted; on each constant-speed stretch (after
the observer and the tracking settle) the mean is one point (w, f) of the friction curve, with the
standard error of its mean from sub-window means. Per axis, the asymmetric law of
:class:`~obr_pin.sim.friction.DriveFriction` is fitted to the points of both signs: its levels
(Coulomb, stiction, viscous per sign) are linear given the Stribeck and saturation speeds, which
are found by a grid search then a bounded nonlinear refinement, all levels kept >= 0 and stiction
>= Coulomb.

What biases it: the model's gravity error at the stroke's poses enters each point directly. The
mean of the two directions' points at one speed does not depend on gravity (the symmetric part of
friction is gravity-free), their half-difference does: a gravity error dG shifts the + branch by
+r dG and the - branch by -r dG. A constant gravity error is therefore indistinguishable from an
asymmetry of friction; use the identified gravity (:mod:`obr_pin.identification.base_parameters`,
which separates the two only through the curvature of the gravity torque over the angles each axis
moves through), and the report quotes what remains. That curvature is small over a few tens of
degrees (axis 3's gravity is nearly a cosine about its mid-range), so the ramps end with strokes over
each axis's whole safe range (``RampDesign.full_range``; the short slow strokes stay near its
middle). How well the two are separated over many drawn robots: ``examples/identification_monte_carlo.py``.

This module is the law's fit, :func:`fit_friction`, and re-exports the rest:
:mod:`~obr_pin.identification.friction_protocol` (the ramps) and
:mod:`~obr_pin.identification.friction_measurement` (the points through the observer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares, nnls

from obr_pin.errors import DataError, FitError
from obr_pin.experiment import AXES
from obr_pin.identification._threads import single_threaded
from obr_pin.identification.friction_measurement import FrictionPoints, axis_inertia, friction_points
from obr_pin.identification.friction_protocol import RampDesign, ramp_experiments
from obr_pin.sim.friction import DriveFriction

__all__ = [
    "FrictionEstimate",
    "FrictionPoints",
    "RampDesign",
    "axis_inertia",
    "fit_friction",
    "friction_points",
    "ramp_experiments",
]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class FrictionEstimate:
    """The fitted friction law and its uncertainty.

    Attributes:
        law: the law (motor side), the same type as the plant's truth.
        levels_std: (5, 2, 3) standard deviations of (Coulomb, stiction, viscous) per axis and sign
            [N m, N m, N m s/rad]; NaN where the fit's Jacobian was singular.
        speeds_std: (5, 2) of (Stribeck speed, saturation speed) [rad/s].
        residual_rms: (5,) RMS of the points' residuals [N m].
        points: the data it was fitted to.
        identifiable: (5,) whether every parameter of the axis was determined (a Jacobian of full
            rank: a Stribeck speed below the slowest stroke, for one, is not).
        asymmetry_std: (5,) [N m, motor side] the standard deviation the gravity model's own
            uncertainty at the ramps' poses gives every level, with opposite signs on the two
            branches (a gravity error is an asymmetry, module docstring); included in
            ``levels_std`` of Coulomb and stiction; zero if not given.
    """

    law: DriveFriction
    levels_std: FloatArray
    speeds_std: FloatArray
    residual_rms: FloatArray
    points: FrictionPoints
    identifiable: npt.NDArray[np.bool_]
    asymmetry_std: FloatArray


def _levels(
    speed: FloatArray, torque: FloatArray, weight: FloatArray, ws: float, wsat: float
) -> tuple[FloatArray, float]:
    """Non-negative levels (Fc+, dFs+, Fv+, Fc-, dFs-, Fv-) at fixed speeds, and the weighted cost."""
    positive = speed > 0
    exp = np.exp(-((speed / ws) ** 2))
    sat = wsat * np.tanh(speed / wsat)
    sign = np.sign(speed)
    columns = []
    for side in (positive, ~positive):
        columns += [sign * side, sign * exp * side, sat * side]
    matrix = np.column_stack(columns) * weight[:, None]
    levels, norm = nnls(matrix, torque * weight)
    return levels, float(norm**2)


def _law_values(parameters: FloatArray, speed: FloatArray) -> FloatArray:
    fc_p, dfs_p, fv_p, fc_n, dfs_n, fv_n, log_ws, log_wsat = parameters
    ws, wsat = math.exp(log_ws), math.exp(log_wsat)
    positive = speed > 0
    fc = np.where(positive, fc_p, fc_n)
    dfs = np.where(positive, dfs_p, dfs_n)
    fv = np.where(positive, fv_p, fv_n)
    return np.sign(speed) * (fc + dfs * np.exp(-((speed / ws) ** 2))) + fv * wsat * np.tanh(speed / wsat)


def _weighted_residual(parameters: FloatArray, speed: FloatArray, torque: FloatArray, weight: FloatArray) -> FloatArray:
    return (_law_values(parameters, speed) - torque) * weight


@single_threaded
def fit_friction(
    points: FrictionPoints,
    *,
    regularisation_speed: float = 0.05,
    floor: float = 2e-5,
    gravity_std: npt.ArrayLike | None = None,
) -> FrictionEstimate:
    """Fit the asymmetric law per axis to friction points (module docstring).

    Args:
        points: from :func:`friction_points`.
        regularisation_speed: the law's w_reg [rad/s] (its smooth sign, for feed-forward use).
        floor: smallest standard error a point is weighted with [N m] (the observer's averages are
            far more precise than the points' systematic errors; this keeps one point from
            dominating).
        gravity_std: (5,) [N m, motor side] the subtracted gravity's standard deviation at each
            axis's ramp poses (r x :meth:`BaseParameterEstimate.gravity_std`), added to the levels'
            uncertainty.

    Raises:
        DataError: an axis has fewer than 3 points of either sign.
        FitError: the refinement did not converge.
    """
    coulomb = np.zeros((AXES, 2))
    stiction = np.zeros((AXES, 2))
    viscous = np.zeros((AXES, 2))
    stribeck = np.ones(AXES)
    saturation = np.ones(AXES)
    levels_std = np.full((AXES, 2, 3), np.nan)
    speeds_std = np.full((AXES, 2), np.nan)
    residual_rms = np.zeros(AXES)
    identifiable = np.zeros(AXES, dtype=bool)
    for axis in range(AXES):
        speed, torque, error = points.of_axis(axis)
        if np.sum(speed > 0) < 3 or np.sum(speed < 0) < 3:
            raise DataError(
                f"axis {axis + 1} has {np.sum(speed > 0)} + / {np.sum(speed < 0)} - friction points; "
                "3 of each are needed"
            )
        weight = 1.0 / np.maximum(error, floor)
        magnitude = np.abs(speed)
        grid_s = np.geomspace(max(0.05, 0.3 * magnitude.min()), 3.0 * magnitude.max(), 25)
        grid_v = np.geomspace(max(0.1, 0.5 * magnitude.min()), 10.0 * magnitude.max(), 25)
        best = (math.inf, 0.0, 0.0, np.zeros(6))
        for ws in grid_s:
            for wsat in grid_v:
                levels, cost = _levels(speed, torque, weight, ws, wsat)
                if cost < best[0]:
                    best = (cost, ws, wsat, levels)
        _, ws, wsat, levels = best
        start = np.concatenate([levels, [math.log(ws), math.log(wsat)]])
        lower = np.concatenate([np.zeros(6), [math.log(grid_s[0]), math.log(grid_v[0])]])
        upper = np.concatenate([np.full(6, np.inf), [math.log(grid_s[-1]), math.log(grid_v[-1])]])
        start = np.clip(start, lower + 1e-12, np.where(np.isfinite(upper), upper - 1e-12, start + 1.0))
        result = least_squares(
            _weighted_residual, start, bounds=(lower, upper), x_scale="jac", args=(speed, torque, weight)
        )
        if not result.success and result.status <= 0:
            raise FitError(f"the friction fit of axis {axis + 1} did not converge: {result.message}")
        p = result.x
        residual = _law_values(p, speed) - torque
        residual_rms[axis] = float(np.sqrt(np.mean(residual**2)))
        coulomb[axis] = (p[0], p[3])
        stiction[axis] = (p[0] + p[1], p[3] + p[4])
        viscous[axis] = (p[2], p[5])
        stribeck[axis], saturation[axis] = math.exp(p[6]), math.exp(p[7])
        jacobian = result.jac
        dof = max(1, speed.size - p.size)
        scale = float(np.sum(result.fun**2)) / dof
        rank = np.linalg.matrix_rank(jacobian, tol=1e-8 * max(1.0, float(np.abs(jacobian).max())))
        identifiable[axis] = rank == p.size and speed.size > p.size
        if rank == p.size:
            covariance = np.linalg.inv(jacobian.T @ jacobian) * max(scale, 1.0)
            sd = np.sqrt(np.diag(covariance))
            # stiction = Coulomb + excess: its variance includes their covariance
            fs_p = math.sqrt(max(covariance[0, 0] + covariance[1, 1] + 2 * covariance[0, 1], 0.0))
            fs_n = math.sqrt(max(covariance[3, 3] + covariance[4, 4] + 2 * covariance[3, 4], 0.0))
            levels_std[axis] = [[sd[0], fs_p, sd[2]], [sd[3], fs_n, sd[5]]]
            speeds_std[axis] = (stribeck[axis] * sd[6], saturation[axis] * sd[7])
    asymmetry = np.zeros(AXES) if gravity_std is None else np.abs(np.asarray(gravity_std, dtype=float)).reshape(AXES)
    levels_std[:, :, :2] = np.sqrt(levels_std[:, :, :2] ** 2 + asymmetry[:, None, None] ** 2)
    law = DriveFriction(coulomb, stiction, viscous, stribeck, saturation, regularisation_speed)
    return FrictionEstimate(law, levels_std, speeds_std, residual_rms, points, identifiable, asymmetry)
