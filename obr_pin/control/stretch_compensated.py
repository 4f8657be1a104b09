"""Computed torque with tendon-stretch compensation: the LINKS land on the reference (beyond the thesis).

The encoders sit on the motors; between motor and link a tendon of stiffness k stretches by the
torque it carries, tau_t / k. A controller that puts the motor reading on the reference leaves
the links short by that stretch: about G / k under gravity (up to ~0.4 deg on the back axes 4, 5,
millimetres at the needle tip) plus M ddtheta / k in motion. Here the motors are sent to where
they must be for the links to follow the reference:

    tau_t = M_l(theta_r) ddtheta_r + C(theta_r, dtheta_r) dtheta_r + G(theta_r)    [N m, link side]
    theta_m = theta_r + tau_t / k,   dtheta_m = dtheta_r + d(tau_t / k)/dt       (motor reading target)
    tau = Kp e + Ki sum(T e) + Kd (dtheta_m - dtheta_f) + tau_t + J_a ddtheta_r,   e = theta_m - theta
    u = clip(r tau + F((dtheta_m + lambda e) / r), -u_max, u_max)                [N m, motor side]

M_l the links' mass matrix (no rotor), J_a the rotor inertia reflected to the links (the belief's
armature, which the motor accelerates but the tendon does not carry), everything evaluated on the
REFERENCE (desired-state feed-forward: one model call per period, insensitive to encoder noise),
d(tau_t / k)/dt by the difference over one period. F is the belief's friction law at the demanded
speed, lambda e [rad/s] added to the target's rate (as in
:class:`~obr_pin.control.computed_torque.ComputedTorque`'s ``friction_error_rate``; default
:data:`~obr_pin.control.gains.DEFAULT_FRICTION_ERROR_RATE`): the compensation breaks a stuck motor
away within about a count instead of waiting for the integral to wind up through the stiction.
With the integral beside it, an axis at rest can keep a one-count limit cycle (the integral creeps
to the breakaway, the compensation flips at the count: a count's step back and forth about once a
second, the commanded torque stepping by ~1 mN m), where computed torque rests still; the needle tip
does not see a count (about 0.01 deg of link).
k is the belief's identified tendon stiffness (or the nominal design estimate, with its ~30 %
uncertainty, when the belief has none).

The integral (the PID's gains, :data:`~obr_pin.control.gains.DEFAULT_KI`, anti-windup by
conditional integration) takes out what the feed-forward misses at the slow speeds of an
insertion, where the motors stick: the friction law's error and the model's gravity error, which
would otherwise leave a band of stiction error / (r Kp) around the target. What it cannot remove:
the links' own tendon ringing, the encoder count, and the stretch error of a wrong tendon stiffness.
The gains are link-side SI like :class:`~obr_pin.control.computed_torque.ComputedTorque`'s.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
import numpy.typing as npt

from obr_pin.closed_loop.compiled import ActuatedTerms
from obr_pin.control._common import (
    RateFilter,
    check_period,
    checked_inputs,
    dynamics,
    gain_vector,
    pid_state_space,
)
from obr_pin.control._kernels import stretch_compensated_command, tendon_torque
from obr_pin.control.base import BeliefController
from obr_pin.control.belief import Belief
from obr_pin.control.gains import (
    DEFAULT_FRICTION_ERROR_RATE,
    DEFAULT_KD,
    DEFAULT_KI,
    DEFAULT_KP,
    DEFAULT_RATE_CUTOFF,
)
from obr_pin.errors import InputError, ObrPinError
from obr_pin.sim.parameters import nominal
from obr_pin.validation import finite_vector

__all__ = ["StretchCompensated"]

FloatArray = npt.NDArray[np.float64]


class StretchCompensated(BeliefController):
    """Computed torque with the motors aimed past the reference by the tendon stretch (see the module
    docstring): an :class:`~obr_pin.experiment.protocol.Controller`.

    Args:
        belief: what the software believes (model, ratios, tendon stiffness, friction).
        kp: [N m/rad, link side], a number or (5,).
        kd: [N m s/rad, link side].
        ki: [N m/(rad s), link side] integral of the motor-reading error (0: none), with
            conditional integration against the torque limit; the PID's defaults.
        period: the control period [s].
        rate_cutoff: the rate filter's cutoff [Hz], a number or five (None: the raw difference).
        friction: feed the belief's friction law forward (if it has one).
        friction_error_rate: lambda [1/s], a number or (5,) >= 0: the friction law at the target's
            rate plus lambda times the error in link radians (0: at the target's rate).
        torque_limit: clip against the amplifiers' ``"continuous"`` or ``"peak"`` torque.
        check_stability: refuse gains unstable on the believed model at home.

    Attributes:
        stiffness: (5,) the tendon stiffness used [N m/rad, link side].
        stiffness_source: ``"belief"`` or ``"design estimate"``.

    Raises:
        InputError: malformed gains or options.
        UnstableGainsError: see ``check_stability``.
    """

    name = "stretch_compensated"

    def __init__(
        self,
        belief: Belief,
        *,
        kp: float | npt.ArrayLike = DEFAULT_KP,
        kd: float | npt.ArrayLike = DEFAULT_KD,
        ki: float | npt.ArrayLike = DEFAULT_KI,
        period: float = 1e-3,
        rate_cutoff: float | Sequence[float | None] | None = DEFAULT_RATE_CUTOFF,
        friction: bool = True,
        friction_error_rate: float | npt.ArrayLike = DEFAULT_FRICTION_ERROR_RATE,
        torque_limit: Literal["continuous", "peak"] = "continuous",
        check_stability: bool = True,
    ) -> None:
        super().__init__(belief, period=check_period(period), torque_limit=torque_limit)
        self.kp = gain_vector(kp, "kp", "N m/rad")
        self.kd = gain_vector(kd, "kd", "N m s/rad")
        self.ki = gain_vector(ki, "ki", "N m/(rad s)")
        self.filter = RateFilter(self.period, rate_cutoff)
        if not isinstance(friction, bool):
            raise InputError(f"friction must be True or False, not {friction!r}")
        self.friction = belief.friction if friction else None
        self.friction_error_rate = gain_vector(friction_error_rate, "friction_error_rate", "1/s")
        if belief.tendon_stiffness is not None:
            self.stiffness, self.stiffness_source = belief.tendon_stiffness.copy(), "belief"
        else:
            self.stiffness, self.stiffness_source = nominal().drive.tendon_stiffness.copy(), "design estimate"
        robot = belief.robot
        self.armature = np.asarray(robot.params.armature, dtype=float) if robot.rotor_as_armature else np.zeros(5)
        self._zero = np.zeros(5)
        self._no_friction = np.zeros((5, 8))
        self._terms = ActuatedTerms.empty(5)  # the model call's buffers
        self.reset()
        if check_stability:
            self.check_stability()

    def reset(self) -> None:
        """Forget the rate, the integral, the previous stretch and the last feed-forward."""
        super().reset()
        self.filter.reset()
        self.integral = np.zeros(5)
        self._stretch = np.zeros(5)  # the last period's tendon stretch [rad]
        self._has_stretch = False
        self._tendon = np.zeros(5)

    def settle_reading(self, theta: npt.ArrayLike) -> FloatArray:
        """Read angles that hold the links at ``theta`` [rad]: theta + G(theta) / k."""
        link = finite_vector(theta, 5, "theta")
        return link + self.gravity_at(link) / self.stiffness

    def tendon_torque(self, theta: FloatArray, dtheta: FloatArray, ddtheta: FloatArray) -> FloatArray:
        """tau_t = M_l ddtheta + C dtheta + G (5,) [N m, link side] on the reference (the belief's
        identified gravity where it has one); the last value is held where the model cannot close."""
        try:
            terms = dynamics(self.belief.robot, theta, dtheta, out=self._terms)
        except ObrPinError:
            self.gravity_at(theta)  # records the failure once
            return self._tendon
        gravity = terms.G if self.belief.gravity is None else self.belief.gravity_torque(theta)
        tendon = np.empty(5)
        tendon_torque(terms.M, terms.h, terms.G, gravity, self.armature, ddtheta, tendon)
        self._tendon = tendon
        return tendon

    def update(self, t: float, measurement: object, reference: object) -> FloatArray:
        """Motor torques (5,) [N m] for the measurement and reference at time t [s]."""
        theta, ref = checked_inputs("StretchCompensated", measurement, reference)
        self._tick(t)
        rate = self.filter.update(theta)
        dtheta_ref = self._zero if ref.dtheta is None else ref.dtheta
        ddtheta_ref = self._zero if ref.ddtheta is None else ref.ddtheta
        tendon = self.tendon_torque(ref.theta, dtheta_ref, ddtheta_ref)
        command, clipped = np.empty(5), np.empty(5, dtype=bool)
        friction = self.friction
        anything = stretch_compensated_command(
            tendon, self.stiffness, self.armature, ref.theta, dtheta_ref, ddtheta_ref, theta, rate,
            self.kp, self.ki, self.kd, self.friction_error_rate, self.gear_ratio, self.torque_limit, self.period,
            self._stretch, self._has_stretch, self.integral,
            self._no_friction if friction is None else friction.packed,
            1.0 if friction is None else friction.regularisation_speed, friction is not None, command, clipped,
        )  # fmt: skip
        self._has_stretch = True
        return self._clip(command, clipped, anything)

    def linear_feedback(self, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The law linearised at rest: the PI-D (the feed-forward is on the reference; the friction
        law at the demanded speed is a bounded relay-like term left out, as in
        :class:`~obr_pin.control.computed_torque.ComputedTorque`): states (rate filter (10,),
        integral (5,))."""
        extra = np.zeros((5, 5))
        return pid_state_space(self.filter, self.gear_ratio, self.kp, self.ki, self.kd, extra)
