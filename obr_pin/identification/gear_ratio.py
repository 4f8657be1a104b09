"""Gear ratios, encoder offsets and static tendon stiffness: encoder angle against optical link angle.

The encoders sit on the motors, so at a sample the link angle is the motor's reading minus the
tendon's stretch under the torque tau it carries (thesis ch. III):

.. math::

    \\theta = \\theta_0 + r \\, \\phi - s \\, \\tau, \\qquad \\phi = 2 \\pi \\, \\mathrm{counts} / \\mathrm{cpr}

per axis, with r the gear ratio, theta_0 the link angle where the counts are zero (the encoder
offset), s = 1/k the tendon's static compliance. In free motion tau is the links' inverse dynamics
(nominal model; at rest their gravity torque G, up to ~0.4 deg of stretch on axes 4, 5); pressed
on a stop (:mod:`obr_pin.identification.homing`) it is what the motor holds, ``tau = (u - h)/r``
with u the applied motor torque and h the torque its static friction holds: one unknown per press
segment, near ``+f+`` if the motor last moved forward and ``-f-`` if backward (a motor whose press
level is ramped comes to rest at its slip level), with f+ and f- per axis (prior
:data:`FRICTION_PRIOR`) and the segments' spread about them :data:`HOLDING_SPREAD`. The presses
revisit a level from both sides, so the hysteresis there gives f+ + f-, and the levels' differences
give the stiffness. A least-squares fit of the optical angle against r phi alone takes the
stretch's slope along a sweep for a ratio error (0.2-0.7 %); here s is a parameter (prior: the
design estimate, 30 % wide). Gravity alone varies along a sweep almost as the axis's own angle
does, so it barely separates s from theta_0 and r; the presses, whose load differs from gravity by
a commanded 0.15-0.5 N m, do.

The fit is done on the markers themselves (a bundle adjustment), not on link angles computed
first: every sample of every marker on a stage body (:mod:`obr_pin.identification.kinematics`) is
a residual of the model ``world <- stage base <- body(theta) <- planned offset + correction``,
with the unknowns theta_0, r, s (5 each), the capture clock's lag, both bases' poses in the
capture world (6 each; started from :mod:`obr_pin.identification.stage_transform`), the press
segments' holding torques and the slip frictions, the needle mounting offset (with the syringe's
and needle's markers, whose loop :class:`~obr_pin.identification.kinematics.NeedleKinematics`
closes; numerical Jacobian), and per marker a placement correction in its body's frame and a static
bias in the capture world's (3 each, with priors of the placement scatter and :data:`MARKER_BIAS`:
a marker that turns with its body tells the two apart). Why markers and not angles: a marker's
placement error along its link's direction of motion is an angle offset that no data separates from
the encoder offset, but links 3 and 4 of a rhombus translate on 200 mm circles as the opposite axis
turns, and that translation's direction is the angle itself, whatever the markers' placement; the
joint axes and the point where they meet (the origin of {B}) likewise come from the motion, not
from the base markers. What stays with the base markers (the rotation of {B} about the axis-3 axis,
that of {F} about its normal, the position of {F} along its normal) is in the result's covariance
through the placement prior.

The clock: motion-capture time stamps lag by an unknown offset; the counts are interpolated at
``t_mocap - lag`` and the lag is fitted (it shows as an angle error proportional to speed, and the
sweeps go both ways). Outliers: samples beyond 5.5 noise deviations (chi-square 3 dof, 1e-6) are
dropped and the fit repeated. Uncertainty: the inverse normal matrix, scaled by the reduced
chi-square where that exceeds one (a model that misses something does not get to claim the noise
floor). The stiffness k = 1/s it reports is the one that makes the *nominal* model's load explain
the stretch: it absorbs the nominal masses' scale error, which is what the stretch compensation of
:mod:`obr_pin.identification.calibration` needs (it uses the same model).

This module is the fit's entry point, :func:`fit_gear_ratios`, and re-exports the rest:
:mod:`~obr_pin.identification.gear_ratio_protocol` (the sweep),
:mod:`~obr_pin.identification.gear_ratio_data` (the recordings pooled),
:mod:`~obr_pin.identification.gear_ratio_model` (the load and stretch model, the priors),
:mod:`~obr_pin.identification.gear_ratio_loop` (the needle loop's markers),
:mod:`~obr_pin.identification.gear_ratio_bundle` (the residuals and the iteration),
:mod:`~obr_pin.identification.gear_ratio_estimate` (the result and its uncertainty) and
:mod:`~obr_pin.identification.gear_ratio_angles` (link angles from a result).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from threadpoolctl import threadpool_limits

from obr_pin.errors import InputError
from obr_pin.experiment import EncoderConversion, Recording
from obr_pin.identification.gear_ratio_angles import link_angles, optical_angles
from obr_pin.identification.gear_ratio_bundle import Bundle
from obr_pin.identification.gear_ratio_data import BundleData
from obr_pin.identification.gear_ratio_estimate import GearRatioEstimate, PressSegment
from obr_pin.identification.gear_ratio_model import COMPLIANCE_PRIOR, FRICTION_PRIOR, HOLDING_SPREAD, MARKER_BIAS
from obr_pin.identification.gear_ratio_protocol import protocol
from obr_pin.identification.stage_transform import BaseRegistration, register_base
from obr_pin.robot import Robot

__all__ = [
    "COMPLIANCE_PRIOR",
    "FRICTION_PRIOR",
    "HOLDING_SPREAD",
    "MARKER_BIAS",
    "GearRatioEstimate",
    "PressSegment",
    "fit_gear_ratios",
    "link_angles",
    "optical_angles",
    "protocol",
]


def fit_gear_ratios(
    recordings: Sequence[Recording],
    robot: Robot,
    *,
    tendon_stiffness: npt.ArrayLike,
    initial: EncoderConversion | None = None,
    back: BaseRegistration | None = None,
    front: BaseRegistration | None = None,
    placement_sigma: float | None = None,
    bias_sigma: float = MARKER_BIAS,
    needle: bool = True,
    max_iterations: int = 60,
) -> GearRatioEstimate:
    """Fit the model of the module docstring to ``recordings`` (with motion capture).

    Args:
        recordings: captured runs: sweeps, and homing presses (their metadata ``procedure`` is
            ``"homing"``: their approach before contact is free motion, their settled press
            segments are presses, the rest is not used).
        robot: the nominal model (geometry, and the load through its inverse dynamics; build it
            with ``rotor_as_armature=False``: the rotors are behind the tendons).
        tendon_stiffness: (5,) prior (design) stiffness [N m/rad] (prior width :data:`COMPLIANCE_PRIOR`).
        initial: starting conversion (default: the first recording's own).
        back, front: starting base registrations (default: registered from the recordings).
        placement_sigma: the markers' placement scatter per coordinate [m], in their bodies' frames;
            default: what the larger base registration's residual scatter leaves beside the bias.
        bias_sigma: the markers' static bias per coordinate [m], in the capture world's frame.
        needle: fit the syringe's and needle's markers and the needle offset too (their loop's
            Jacobian costs most of the fit's time; a first estimate can go without).
        max_iterations: of each Levenberg-Marquardt pass.

    Raises:
        DataError: no usable recording, too few markers on the stage bodies.
        FitError: the iteration did not converge, or an axis did not move enough to be identified.
    """
    if not isinstance(robot, Robot):
        raise InputError(f"robot must be an obr_pin Robot, not {type(robot).__name__}")
    prior_k = np.asarray(tendon_stiffness, dtype=float)
    if prior_k.shape != (5,) or not np.all(np.isfinite(prior_k)) or np.any(prior_k <= 0.0):
        raise InputError(f"tendon_stiffness must be 5 positive numbers [N m/rad], not {tendon_stiffness!r}")
    if isinstance(bias_sigma, bool) or not (
        isinstance(bias_sigma, int | float) and math.isfinite(bias_sigma) and bias_sigma > 0.0
    ):  # True is an int to Python, not a length
        raise InputError(f"bias_sigma must be a positive number [m], not {bias_sigma!r}")
    if placement_sigma is not None and (
        isinstance(placement_sigma, bool)
        or not (isinstance(placement_sigma, int | float) and math.isfinite(placement_sigma) and placement_sigma > 0.0)
    ):
        raise InputError(f"placement_sigma must be a positive number [m] or None, not {placement_sigma!r}")
    data = BundleData.collect(recordings, robot, needle=needle)
    start = initial if initial is not None else recordings[0].conversion
    streams = [r.mocap for r in recordings if r.mocap is not None]
    registrations = {
        "back": back if back is not None else register_base(streams, "back"),
        "front": front if front is not None else register_base(streams, "front"),
    }
    sigma_p = placement_sigma
    if sigma_p is None:
        scatter = max(registrations["back"].scatter, registrations["front"].scatter, 1e-5)
        sigma_p = math.sqrt(max(scatter**2 - bias_sigma**2, (0.5 * scatter) ** 2))
    with threadpool_limits(1):  # a few hundred unknowns: BLAS threads only contend
        fit = Bundle(data, robot, start, prior_k, registrations, float(sigma_p), float(bias_sigma))
        fit.update_load()
        fit.solve(max_iterations)
        fit.update_load()  # at the fitted angles (the start can be degrees off)
        fit.solve(max_iterations)
        fit.reject_outliers()
        fit.solve(max_iterations)
        return fit.result()
