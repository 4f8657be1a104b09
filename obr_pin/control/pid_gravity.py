"""PID on the encoder angles with gravity feed-forward (thesis ch. VI.1, Table 4), in motor torques.

    e = theta_ref - theta,   e' = dtheta_ref - dtheta_f,   i_k = i_{k-1} + T e_k
    tau = Kp e + Ki i + Kd e' + G(theta)                                          [N m, link side]
    u = clip(r tau, -u_max, u_max)                                                [N m, motor side]

theta the angles the motors read (``measurement.theta``), dtheta_f their rate through the rate
filter, G the belief's gravity (thesis eq. 24) at the measured angles (or at the reference), r the
belief's gear ratios. The gains are link-side SI: Kp [N m/rad], Ki [N m/(rad s)], Kd [N m s/rad].
The thesis's Table 4 gains are unitless; :mod:`obr_pin.control.gains` converts them (read as mN m
per degree of link angle, ``gains.thesis_gains("pid_gravity")``: Kp 17-52 N m/rad) and shows that
even so the front axes' (Kp 29 and 40 N m/rad, Kd 0.17 and 0.29) are beyond what the one-period
delay allows against their tendon modes on the frictionless model.

Anti-windup: the command is clipped to the amplifiers' limit u_max (continuous by default, the
torque they deliver indefinitely; ``AmplifierLimits.datasheet()``), and an axis stops integrating
while its command is clipped in the direction its error pushes (conditional integration).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
import numpy.typing as npt

from obr_pin.control._common import RateFilter, check_period, checked_inputs, gain_vector, pid_state_space
from obr_pin.control._kernels import pid_command
from obr_pin.control.base import BeliefController
from obr_pin.control.belief import Belief
from obr_pin.control.gains import DEFAULT_KD, DEFAULT_KI, DEFAULT_KP, DEFAULT_RATE_CUTOFF
from obr_pin.control.stability import gravity_stiffness

__all__ = ["PIDGravity"]

FloatArray = npt.NDArray[np.float64]


class PIDGravity(BeliefController):
    """PID + gravity (see the module docstring): an :class:`~obr_pin.experiment.protocol.Controller`.

    Args:
        belief: what the software believes (model, ratios, gravity).
        kp: [N m/rad, link side], a number or (5,).
        ki: [N m/(rad s), link side].
        kd: [N m s/rad, link side].
        period: the control period [s].
        rate_cutoff: the rate filter's cutoff [Hz], a number or five (None: the raw difference).
        gravity: G at the ``"measured"`` angles or at the ``"reference"``.
        torque_limit: clip and anti-windup against the amplifiers' ``"continuous"`` or ``"peak"``
            torque.
        check_stability: refuse (:class:`~obr_pin.errors.UnstableGainsError`) gains that are
            unstable on the believed model at home (:mod:`obr_pin.control.stability`).

    Raises:
        InputError: malformed gains or options.
        UnstableGainsError: see ``check_stability``.
    """

    name = "pid_gravity"

    def __init__(
        self,
        belief: Belief,
        *,
        kp: float | npt.ArrayLike = DEFAULT_KP,
        ki: float | npt.ArrayLike = DEFAULT_KI,
        kd: float | npt.ArrayLike = DEFAULT_KD,
        period: float = 1e-3,
        rate_cutoff: float | Sequence[float | None] | None = DEFAULT_RATE_CUTOFF,
        gravity: Literal["measured", "reference"] = "measured",
        torque_limit: Literal["continuous", "peak"] = "continuous",
        check_stability: bool = True,
    ) -> None:
        super().__init__(belief, period=check_period(period), torque_limit=torque_limit)
        self.kp = gain_vector(kp, "kp", "N m/rad")
        self.ki = gain_vector(ki, "ki", "N m/(rad s)")
        self.kd = gain_vector(kd, "kd", "N m s/rad")
        self.filter = RateFilter(self.period, rate_cutoff)
        self.gravity = self._gravity_option(gravity)
        self.reset()
        if check_stability:
            self.check_stability()

    def reset(self) -> None:
        """Forget the rate, the integral and the last gravity torque."""
        super().reset()
        self.filter.reset()
        self.integral = np.zeros(5)
        self._zero = np.zeros(5)

    def update(self, t: float, measurement: object, reference: object) -> FloatArray:
        """Motor torques (5,) [N m] for the measurement and reference at time t [s]."""
        theta, ref = checked_inputs("PIDGravity", measurement, reference)
        self._tick(t)
        rate = self.filter.update(theta)
        gravity = self.gravity_at(theta if self.gravity == "measured" else ref.theta)
        command, clipped = np.empty(5), np.empty(5, dtype=bool)
        anything = pid_command(
            ref.theta, theta, self._zero if ref.dtheta is None else ref.dtheta, rate, gravity, self.kp, self.ki,
            self.kd, self.gear_ratio, self.torque_limit, self.period, self.integral, command, clipped,
        )  # fmt: skip
        return self._clip(command, clipped, anything)

    def linear_feedback(self, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The law linearised at rest at ``theta`` (see :mod:`obr_pin.control.stability`): states
        (rate filter (10,), integral (5,)), input the read-angle deviation, output motor torques."""
        extra = gravity_stiffness(self.belief, theta) if self.gravity == "measured" else np.zeros((5, 5))
        return pid_state_space(self.filter, self.gear_ratio, self.kp, self.ki, self.kd, extra)
