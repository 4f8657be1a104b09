"""The needle's retraction after a safety stop: drawn back along its own axis on a minimum-jerk profile.

Contract: :class:`Retraction` is the plan the safety supervisor
(:class:`~obr_pin.control.safety.SafetySupervisor`) makes at the moment of a stop and steps every
period; it reads the belief's model (the needle Jacobian) and nothing of the supervisor. Each step
(:meth:`Retraction.step`) returns the reference and what happened: the retraction ``"retracted"``
(the distance covered), ``"held"`` (the robot lagged it by more than ``abort_error``: the plan
holds where the robot is), or nothing. Rates are resolved on the needle Jacobian,
dtheta = J^+ [-v d; 0] over the usable axes (tip rows, and the direction rows times a 0.1 m lever
so both weigh alike), with v the profile's speed along the needle's direction d [m/s]. SI units.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from obr_pin.control.references import min_jerk
from obr_pin.errors import ObrPinError
from obr_pin.experiment.signals import Reference
from obr_pin.robot import Robot

__all__ = ["LEVER", "PEAK_OVER_MEAN", "Retraction"]

FloatArray = npt.NDArray[np.float64]

#: [m] weighs the needle direction's rate against the tip's, in the retraction and the tip estimate.
LEVER = 0.1
#: Peak over mean speed of a minimum-jerk segment.
PEAK_OVER_MEAN = 15.0 / 8.0


@dataclass
class Retraction:
    """A retraction plan (module docstring).

    Attributes:
        robot: the believed model the Jacobian comes from.
        t0: the stop's time [s]; ``start``: the reference the robot holds at the stop [rad];
            ``read0``: the reading then [rad].
        direction: the needle's direction at ``start`` (unit, {B}); ``distance`` [m]; ``duration`` [s].
        period: the control period [s]; ``refresh``: periods between Jacobian updates;
            ``abort_error``: the tip lag [m] beyond which the plan holds.
        theta, rate: the present reference [rad, rad/s]; ``held``, ``done``: the outcome so far.
    """

    robot: Robot
    t0: float
    start: FloatArray
    read0: FloatArray
    direction: FloatArray
    distance: float
    duration: float
    period: float
    refresh: int
    abort_error: float
    theta: FloatArray = field(init=False)
    rate: FloatArray = field(init=False)
    held: bool = False
    done: bool = False
    _refreshed: int = field(default=-(10**9), init=False, repr=False)
    _jacobian: FloatArray = field(default_factory=lambda: np.zeros((6, 5)), init=False, repr=False)

    def __post_init__(self) -> None:
        self.theta = np.array(self.start, dtype=float)
        self.rate = np.zeros(5)

    @classmethod
    def holding(cls, robot: Robot, start: FloatArray, *, period: float) -> Retraction:
        """A plan that only holds ``start`` (no retraction could be planned)."""
        plan = cls(robot, 0.0, start, start, np.zeros(3), 0.0, 0.0, period, 1, 0.0)
        plan.held = True
        return plan

    def step(
        self, t: float, theta: FloatArray, *, tick: int, columns: Sequence[int]
    ) -> tuple[Reference, str | None, float]:
        """(reference, news, lag) at time ``t`` [s] with the reading ``theta`` [rad]: ``news`` is
        ``"retracted"`` or ``"held"`` the period it happens, else None; ``lag`` the tip's lag behind
        the plan [m] (0 where not evaluated). ``tick`` counts periods (for the Jacobian's refresh),
        ``columns`` are the axes the retraction may use."""
        still = Reference(self.theta, np.zeros(5), np.zeros(5))
        if self.held:
            return still, None, 0.0
        progress = (t - self.t0) / self.duration
        if progress >= 1.0:
            news = None if self.done else "retracted"
            self.done = True
            return still, news, 0.0
        jacobian = self._jacobian_at(self.theta, tick)
        lag = float(np.linalg.norm(jacobian[:3] @ ((theta - self.read0) - (self.theta - self.start))))
        if lag > self.abort_error:
            self.held = True
            self.theta = self.start + (theta - self.read0)  # hold where the robot is
            return Reference(self.theta, np.zeros(5), np.zeros(5)), "held", lag
        _, ds, _ = min_jerk(progress)
        speed = self.distance * float(ds) / self.duration
        target = np.concatenate([-speed * self.direction, np.zeros(3)])
        rate = np.zeros(5)
        usable = list(columns)
        if usable:
            rate[usable] = np.linalg.lstsq(jacobian[:, usable], target, rcond=None)[0]
        acceleration = (rate - self.rate) / self.period
        self.theta = self.theta + rate * self.period
        self.rate = rate
        return Reference(self.theta.copy(), rate, acceleration), None, lag

    def _jacobian_at(self, pose: FloatArray, tick: int) -> FloatArray:
        """The weighted needle Jacobian (6, 5) at ``pose``, refreshed every ``refresh`` periods (the
        last one held where the model cannot close the pose)."""
        if tick - self._refreshed >= self.refresh:
            try:
                tip_jacobian, direction_jacobian = self.robot.needle_jacobian(pose, check_limits=False)
                self._jacobian = np.vstack([tip_jacobian, LEVER * direction_jacobian])
                self._refreshed = tick
            except ObrPinError:
                pass
        return self._jacobian
