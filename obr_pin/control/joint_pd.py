"""A joint-space PD on the encoder angles with gravity feed-forward, in motor torques.

    tau = Kp (theta_ref - theta) - Kd dtheta_f + G(theta or theta_ref) + bias      [N m, link side]
    u = r tau                                                                     [N m, motor side]

(G the gravity torque of the model the controller is given, thesis eq. 24; r the gear ratios it
believes, thesis Table 3). The rate dtheta_f is the finite difference of the measured angles over
the control period, optionally through a first-order low-pass filter (backward Euler): the raw
difference of quantised encoder angles jumps by a whole count per period, which the D gain turns
into torque chatter. It is the simplest controller that holds the robot against gravity and follows
a slow joint reference; the friction it leaves is what integral action and friction compensation
are for.
"""

from __future__ import annotations

import logging
import math
from typing import Literal

import numpy as np
import numpy.typing as npt

from obr_pin._law_kernels import pd_command
from obr_pin.errors import InputError, ObrPinError
from obr_pin.experiment.compiled_law import LAW_PD, CompiledLaw
from obr_pin.experiment.signals import Measurement, Reference
from obr_pin.robot import Robot
from obr_pin.validation import finite_vector, positive_number

__all__ = ["JointPD"]

FloatArray = npt.NDArray[np.float64]
_LOG = logging.getLogger(__name__)

_GRAVITY = ("measured", "reference", "none")


class JointPD:
    """PD + gravity feed-forward: an :class:`~obr_pin.experiment.protocol.Controller`.

    Args:
        robot: the model the controller believes (the nominal robot, never the plant's truth).
        gear_ratio: the gear ratios it believes (5,) [-]: motor torque = ratio x link torque.
        kp: proportional gain(s) [N m/rad, link side], a number or (5,).
        kd: derivative gain(s) [N m s/rad, link side]. The D gain is bounded by the tendon modes
            and the DAQ's one-period delay: on the front axes 1, 2 (tendon modes near 115 Hz, 1.5
            periods of delay with the hold) a D action that still acts at the mode destabilises it.
            Without friction, kp = 10 with kd = 0.2 and kp = 20 with kd = 0.15 (both with the
            50 Hz filter) are unstable at home: a pole near |z| = 1.03 at the front axes' tendon
            mode; stiction hides it until an excitation breaks the motors loose, then the axes
            limit-cycle near 115 Hz (``tests/control/test_stability.py``). JointPD states no margin;
            the controllers built on a Belief (``PIDGravity``, ``ComputedTorque``) do and refuse
            unstable gains, and ``obr_pin.control.gains`` gives stable defaults per axis. The
            defaults here (kp 5, kd 0.15, a 10 Hz rate filter) are stable on the design model and
            on drawn robots at home (``tests/control/test_stability.py``).
        period: the control period [s] (the finite difference's step); ``update`` refuses to be
            called at another rate, which would scale the D term silently.
        rate_cutoff: the rate filter's cutoff [Hz], below the Nyquist frequency 1 / (2 period);
            None for the raw difference.
        gravity: the feed-forward G at the ``"measured"`` angles, at the ``"reference"``, or
            ``"none"``. Each evaluation costs a closure of the model (~100 us). Where the model
            cannot close the pose (the needle leaving its gimbal in the model, a singular rhombus),
            the last G it could compute is held and ``gravity_failures`` counts the periods (a
            warning is logged the first time): the experiment goes on with a slightly stale
            feed-forward rather than ending on a pose the real robot reaches.
        bias: a constant link torque (5,) [N m] added, e.g. G at a fixed pose as a cheap
            feed-forward for small motions.
    """

    def __init__(
        self,
        robot: Robot,
        gear_ratio: npt.ArrayLike,
        *,
        kp: float | npt.ArrayLike = 5.0,
        kd: float | npt.ArrayLike = 0.15,
        period: float = 1e-3,
        rate_cutoff: float | None = 10.0,
        gravity: Literal["measured", "reference", "none"] = "measured",
        bias: npt.ArrayLike | None = None,
    ) -> None:
        if not isinstance(robot, Robot):
            raise InputError(f"robot must be an obr_pin Robot (obr_pin.load(...)), not {type(robot).__name__}")
        self.robot = robot
        self.gear_ratio = finite_vector(gear_ratio, 5, "gear_ratio")
        if np.any(self.gear_ratio <= 0.0):
            raise InputError(f"gear_ratio must be positive, not {self.gear_ratio.tolist()}")
        self.kp = _gain(kp, "kp")
        self.kd = _gain(kd, "kd")
        self.period = positive_number(period, "period", "in seconds")
        self.rate_cutoff: float | None = None  # [Hz]; None: the raw difference
        if rate_cutoff is None:
            self.blend = 1.0
        else:
            cutoff = positive_number(rate_cutoff, "rate_cutoff", "in Hz")
            nyquist = 0.5 / self.period
            if cutoff >= nyquist:
                raise InputError(f"rate_cutoff must be below the Nyquist frequency {nyquist:g} Hz, not {cutoff:g}")
            time_constant = 1.0 / (2.0 * math.pi * cutoff)  # [s]
            self.blend = self.period / (time_constant + self.period)  # [-] 0.24 at 1 kHz and 50 Hz
            self.rate_cutoff = cutoff
        if gravity not in _GRAVITY:
            raise InputError(f"gravity must be one of {_GRAVITY}, not {gravity!r}")
        self.gravity = gravity
        self.bias = np.zeros(5) if bias is None else finite_vector(bias, 5, "bias")
        self._inverse_period = 1.0 / self.period
        self.reset()

    def reset(self) -> None:
        """Forget the previous sample (the rate restarts from zero) and the last gravity torque."""
        self._previous_t = math.nan
        # the law's state, edited in place by the compiled law (here and in a rig's compiled loop):
        # the previous sample, the rate, (1 once there is a previous sample)
        self._state = np.zeros((3, 5))
        self._gravity = np.zeros(5)
        self._no_gravity = np.zeros(5)
        self.gravity_failures = 0

    @property
    def rate(self) -> FloatArray:
        """The (filtered) rate of the last update [rad/s] (a copy)."""
        return self._state[1].copy()

    def update(self, t: float, measurement: Measurement, reference: Reference) -> FloatArray:
        """Motor torques (5,) [N m] for the measured link angles and the reference at time t [s]."""
        if not isinstance(measurement, Measurement) or not isinstance(reference, Reference):
            raise InputError(
                f"JointPD.update takes a Measurement and a Reference, not {type(measurement).__name__} "
                f"and {type(reference).__name__}"
            )
        theta = finite_vector(measurement.theta, 5, "measurement.theta")
        target = np.ascontiguousarray(reference.theta, dtype=float)
        state = self._state
        has_previous = bool(state[2, 0])
        if has_previous:
            interval = t - self._previous_t
            if abs(interval - self.period) > 1e-6 * self.period:
                raise InputError(
                    f"JointPD was built for a period of {self.period:g} s but is called {interval:g} s apart "
                    "(the D term would scale with the mismatch); call reset() after a pause"
                )
        gravity = self._no_gravity
        if self.gravity != "none":
            gravity = self._feed_forward(theta if self.gravity == "measured" else target)
        # the law in one compiled call, in the order of the module docstring (the bias and a zero G
        # add exact zeros where absent)
        command = np.empty(5)
        pd_command(
            theta, target, state[0], state[1], has_previous, self._inverse_period, self.blend, self.kp, self.kd,
            self.bias, gravity, self.gear_ratio, state[1], command,
        )  # fmt: skip
        state[2, 0] = 1.0
        self._previous_t = t
        return command

    def compiled_law(self) -> CompiledLaw | None:
        """The law for a rig's compiled loop (:mod:`obr_pin._law_kernels`), sharing this controller's
        state; None where the feed-forward needs the model every period (``gravity`` not "none")."""
        if self.gravity != "none":
            return None
        parameters = np.zeros((6, 5))
        parameters[:5] = self.kp, self.kd, self.bias, self._no_gravity, self.gear_ratio
        parameters[5, :2] = self._inverse_period, self.blend
        return CompiledLaw(LAW_PD, parameters, self._state, self._finish)

    def _finish(self, t: float) -> None:
        self._previous_t = t

    def _feed_forward(self, pose: FloatArray) -> FloatArray:
        try:
            self._gravity = self.robot.gravity_torque(pose, check_limits=False)
        except ObrPinError as error:
            if self.gravity_failures == 0:
                _LOG.warning("JointPD holds its last gravity torque: the model cannot close %s (%s)", pose, error)
            self.gravity_failures += 1
        return self._gravity


def _gain(value: float | npt.ArrayLike, name: str) -> FloatArray:
    values: npt.ArrayLike = [value] * 5 if np.ndim(value) == 0 else value  # type: ignore[assignment]
    gain = finite_vector(values, 5, name)
    if np.any(gain < 0.0):
        raise InputError(f"{name} must be >= 0, not {gain.tolist()}")
    return gain
