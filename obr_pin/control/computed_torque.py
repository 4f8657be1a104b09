"""Computed torque (thesis ch. VI.3, eq. 48, Table 6): PD plus the model's feed-forward.

    tau = Kp e + Kd e' + M(theta) ddtheta_ref + C(theta, dtheta_f) dtheta_f + G(theta)   [N m, link side]
    u = clip(r tau + F((dtheta_ref + lambda e) / r), -u_max, u_max)                      [N m, motor side]

e = target - theta and e' = dtheta_ref - dtheta_f on the angles the motors read, in link radians
(the encoder angle through the gear ratio r = link / motor); the target is theta_ref (eq. 48) or,
with ``stretch``, the reading of the links at rest on it (below). M, C, G from the belief's
Pinocchio model (the closed chain in thesis coordinates, rotor inertias as armature: the inertia
the motors see); F the belief's friction law (``DriveFriction.torque``, its smooth law, which takes
MOTOR speeds). Without a friction law in the belief, F = 0.

With ``friction_error_rate`` lambda = 0 (the default: eq. 48 as printed) F is evaluated at the
reference speed: pure feed-forward, which no measurement noise can chatter. With lambda > 0
(beyond eq. 48) it is evaluated at the DEMANDED speed dtheta_ref + lambda e: at the slow speeds of
an insertion a motor held by stiction sits inside the PD's band |e| < F_s / (r Kp) of the drive's
stiction F_s, which the tip sees, and eq. 48 has no integral to leave it. The error term moves the
friction law's sign ramp tanh(w / w_reg) onto the error: the compensation is on once lambda |e| / r
passes the belief's w_reg, within a count of the encoders at
:data:`~obr_pin.control.gains.DEFAULT_FRICTION_ERROR_RATE` (which gives the reason for its size).
That makes it FEEDBACK on the quantised reading, as steep as a relay within that count: its
torque is bounded by the law's largest value over speed (F_c + F_v w_sat where viscous friction
saturates, F_s near zero speed), and it is not in the linear stability check
(:meth:`linear_feedback`), where a relay has no gain to linearise. It does not hunt on the plant as
long as the true friction absorbs it: a motor that the compensation pushes past the target meets
its own stiction before the reversed compensation, so the loop rests, within two counts
(``tests/control/test_controllers.py::test_holding_with_the_friction_law_at_the_demanded_speed``:
the law exact and 60 % too strong). A law too WEAK loses the effect: the compensation at the
demanded speed, past the law's Stribeck peak, then falls short of the stiction (with the law 30 %
low the band shrinks by about a quarter). Eq. 49's error dynamics
Kp e + Kd e' + M e'' = 0 hold for the links only while the tendons are stiff against the loop;
the tendons' modes (35-40 Hz on the back axes, 115-135 Hz on the others) and the one-period delay
bound Kp and Kd
(:mod:`obr_pin.control.stability`). Gains are link-side SI: Kp [N m/rad], Kd [N m s/rad]; the
thesis's Table 6 read as mN m per link degree (``gains.thesis_gains("computed_torque")``) is Kp
11.5-17.2 N m/rad with Kd 0.23 N m s/rad, whose Kd is beyond the front axes' delay limit.

With ``stretch=True`` (beyond eq. 48 as printed) the reference the motors track is the reading
the calibrated tendons give when the links rest on theta_ref, theta_ref + G(theta_ref) / k (the
belief's :meth:`~obr_pin.control.belief.Belief.motor_reading`, k its identified static stiffness):
eq. 48's theta is the LINK angle, which motor encoders read only up to the tendon stretch (about
1 mm at the needle tip under gravity on this robot). It costs one gravity evaluation at the
reference per period and leaves the loop's linearisation (and so its margins) unchanged.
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
)
from obr_pin.control._kernels import computed_torque_command
from obr_pin.control.base import BeliefController
from obr_pin.control.belief import Belief
from obr_pin.control.gains import DEFAULT_KD, DEFAULT_KP, DEFAULT_RATE_CUTOFF
from obr_pin.control.stability import gravity_stiffness
from obr_pin.errors import InputError, ObrPinError
from obr_pin.experiment.compiled_law import LAW_CT, CompiledLaw
from obr_pin.validation import finite_vector

__all__ = ["ComputedTorque"]

FloatArray = npt.NDArray[np.float64]
_AT = ("measured", "reference")


class ComputedTorque(BeliefController):
    """Computed torque (see the module docstring): an :class:`~obr_pin.experiment.protocol.Controller`.

    Args:
        belief: what the software believes (model, ratios, friction).
        kp: [N m/rad, link side], a number or (5,).
        kd: [N m s/rad, link side].
        period: the control period [s].
        rate_cutoff: the rate filter's cutoff [Hz], a number or five (None: the raw difference).
        dynamics_at: M, C, G at the ``"measured"`` state (eq. 48) or at the ``"reference"`` (the
            desired-state feed-forward).
        friction: feed the belief's friction law forward (if it has one).
        torque_limit: clip against the amplifiers' ``"continuous"`` or ``"peak"`` torque.
        check_stability: refuse gains unstable on the believed model at home.
        stretch: track the motor reading of the links at the reference (module docstring);
            needs a belief with a tendon stiffness.
        friction_error_rate: lambda [1/s], a number or (5,) >= 0: the friction law at the demanded
            speed dtheta_ref + lambda e, e the error in link radians (module docstring); 0 is eq.
            48's feed-forward at the reference speed.

    Raises:
        InputError: malformed gains or options.
        UnstableGainsError: see ``check_stability``.
    """

    name = "computed_torque"

    def __init__(
        self,
        belief: Belief,
        *,
        kp: float | npt.ArrayLike = DEFAULT_KP,
        kd: float | npt.ArrayLike = DEFAULT_KD,
        period: float = 1e-3,
        rate_cutoff: float | Sequence[float | None] | None = DEFAULT_RATE_CUTOFF,
        dynamics_at: Literal["measured", "reference"] = "measured",
        friction: bool = True,
        torque_limit: Literal["continuous", "peak"] = "continuous",
        check_stability: bool = True,
        stretch: bool = False,
        friction_error_rate: float | npt.ArrayLike = 0.0,
    ) -> None:
        super().__init__(belief, period=check_period(period), torque_limit=torque_limit)
        if not isinstance(stretch, bool):
            raise InputError(f"stretch must be True or False, not {stretch!r}")
        if stretch and belief.tendon_stiffness is None:
            raise InputError("stretch=True needs a belief with a tendon stiffness (Belief.from_identification)")
        self.stretch = stretch
        self.kp = gain_vector(kp, "kp", "N m/rad")
        self.kd = gain_vector(kd, "kd", "N m s/rad")
        self.filter = RateFilter(self.period, rate_cutoff)
        if dynamics_at not in _AT:
            raise InputError(f"dynamics_at must be one of {_AT}, not {dynamics_at!r}")
        self.dynamics_at = dynamics_at
        if not isinstance(friction, bool):
            raise InputError(f"friction must be True or False, not {friction!r}")
        self.friction = belief.friction if friction else None
        self.friction_error_rate = gain_vector(friction_error_rate, "friction_error_rate", "1/s")
        self._zero = np.zeros(5)
        self._no_mass = np.zeros((5, 5))
        self._no_friction = np.zeros((5, 8))
        self._terms = ActuatedTerms.empty(5)  # the model call's buffers
        self.reset()
        if check_stability:
            self.check_stability()

    def reset(self) -> None:
        """Forget the rate and the last feed-forward."""
        super().reset()
        self.filter.reset()
        self._feed_forward = np.zeros(5)
        self._stretch = np.zeros(5)

    def feed_forward(self, theta: FloatArray, dtheta: FloatArray, ddtheta: FloatArray) -> FloatArray:
        """M(theta) ddtheta + C(theta, dtheta) dtheta + G(theta) (5,) [N m, link side] from the
        belief's model (its identified gravity where it has one); where the model cannot close the
        pose the last value is held (``gravity_failures`` counts the periods)."""
        theta = finite_vector(theta, 5, "theta")
        dtheta = finite_vector(dtheta, 5, "dtheta")
        ddtheta = finite_vector(ddtheta, 5, "ddtheta")
        self._law((theta, dtheta), ddtheta, theta, theta, self._zero, self._zero, with_friction=False, clip=False)
        return self._feed_forward.copy()

    def _law(
        self,
        at: tuple[FloatArray, FloatArray],
        ddtheta: FloatArray,
        target: FloatArray,
        theta: FloatArray,
        dtheta_ref: FloatArray,
        rate: FloatArray,
        *,
        with_friction: bool,
        clip: bool = True,
    ) -> FloatArray:
        """The command (5,) [N m, motor side]: r (feed-forward at ``at`` = (angles, rates) + Kp
        (target - theta) + Kd (dtheta_ref - rate)), plus the friction law at the demanded speed
        ``with_friction`` (and a law in the belief), clipped (events at the onsets) with ``clip``; the
        feed-forward is left in ``self._feed_forward`` (one compiled call after the model's)."""
        try:
            terms = dynamics(self.belief.robot, *at, out=self._terms)
        except ObrPinError:
            self.gravity_at(at[0])  # records the failure once; the last feed-forward is held
            mass, nonlinear, model_gravity, gravity = self._no_mass, self._feed_forward, self._zero, self._zero
        else:
            mass, nonlinear = terms.M, terms.h
            if self.belief.gravity is None:  # h holds the model's gravity, the law's own (h - 0 + 0 = h)
                model_gravity = gravity = self._zero
            else:  # h's gravity swapped for the identified one
                model_gravity, gravity = terms.G, self.belief.gravity_torque(at[0])
        command, clipped = np.empty(5), np.empty(5, dtype=bool)
        friction = self.friction if with_friction else None
        anything = computed_torque_command(
            mass, nonlinear, model_gravity, gravity, ddtheta, target, theta, dtheta_ref, rate, self.kp, self.kd,
            self.gear_ratio, self.friction_error_rate, self._no_friction if friction is None else friction.packed,
            1.0 if friction is None else friction.regularisation_speed, friction is not None, self.torque_limit,
            self._feed_forward, command, clipped,
        )  # fmt: skip
        return self._clip(command, clipped, anything) if clip else command

    def motor_target(self, theta_ref: FloatArray) -> FloatArray:
        """The angle [rad, as the motors read it] the PD drives the reading to: ``theta_ref``, or with
        ``stretch`` the reading at rest on it, theta_ref + G(theta_ref) / k (where the model cannot
        close the reference, the last stretch is held)."""
        if not self.stretch:
            return theta_ref
        assert self.belief.tendon_stiffness is not None  # checked in __init__
        try:
            self._stretch = self.belief.gravity_torque(theta_ref) / self.belief.tendon_stiffness
        except ObrPinError:
            pass
        return theta_ref + self._stretch

    def update(self, t: float, measurement: object, reference: object) -> FloatArray:
        """Motor torques (5,) [N m] for the measurement and reference at time t [s]."""
        theta, ref = checked_inputs(type(self).__name__, measurement, reference)
        self._tick(t)
        rate = self.filter.update(theta)
        dtheta_ref = self._zero if ref.dtheta is None else ref.dtheta
        ddtheta_ref = self._zero if ref.ddtheta is None else ref.ddtheta
        at = (theta, rate) if self.dynamics_at == "measured" else (ref.theta, dtheta_ref)
        return self._law(at, ddtheta_ref, self.motor_target(ref.theta), theta, dtheta_ref, rate, with_friction=True)

    def compiled_law(self) -> CompiledLaw | None:
        """The law for a rig's compiled loop (:mod:`obr_pin._law_kernels`, :data:`LAW_CT`), or None
        where it has none: an identified gravity, ``stretch``, a believed robot without the native
        shim. The state goes in before each segment and back after it (``load``, ``finish``)."""
        fused = getattr(self.belief.robot, "fused_dynamics", None)
        dynamics = fused() if callable(fused) else None
        if dynamics is None or self.belief.gravity is not None or self.stretch:
            return None
        zero, bound, torque = dynamics
        friction = self.friction
        parameters = np.zeros((7, 5))
        rows = (self.kp, self.kd, self.gear_ratio, self.friction_error_rate, self.torque_limit, self.filter.blend)
        parameters[:6] = rows
        parameters[6, :4] = (
            self.period, 1.0 if friction is None else friction.regularisation_speed, friction is not None,
            self.dynamics_at == "measured",
        )  # fmt: skip
        table = self._no_friction if friction is None else friction.packed
        work = (np.zeros(5), np.zeros(5), np.zeros(5, dtype=bool))  # the tick's reference rate, acceleration, clip
        extra = (table, zero, bound, self._terms.M, self._terms.h, self._terms.G, torque, work)
        state = np.zeros((5, 5))
        return CompiledLaw(LAW_CT, parameters, state, lambda t: self._take_state(state, t),
                           lambda: self._give_state(state), extra)  # fmt: skip

    def _give_state(self, state: FloatArray) -> None:
        """The law's state into the compiled law's rows (see :data:`LAW_CT`)."""
        rate = self.filter
        state[0], state[1] = rate._previous, rate.rate
        state[2, 0], state[2, 1] = float(rate._started), float(self.saturated_ticks)
        state[3], state[4] = self._clipped, self._feed_forward

    def _take_state(self, state: FloatArray, t: float) -> None:
        """The compiled law's rows back after a segment whose last tick was at ``t`` [s]."""
        rate = self.filter
        rate._previous[:] = state[0]
        rate.rate = state[1].copy()
        rate._started = bool(state[2, 0])
        self.saturated_ticks = int(state[2, 1])
        self._clipped = state[3] != 0.0
        self._feed_forward[:] = state[4]
        self._previous_t = t

    def linear_feedback(self, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The law linearised at rest at ``theta``: PD on the filtered rate, plus dG/dtheta where
        the feed-forward is evaluated at the measured angles (states: the rate filter's)."""
        Af, Bf, Cf, Df = self.filter.state_space()
        r = np.diag(self.gear_ratio)
        gravity = gravity_stiffness(self.belief, theta) if self.dynamics_at == "measured" else np.zeros((5, 5))
        kp, kd = np.diag(self.kp), np.diag(self.kd)
        return Af, Bf, r @ (-kd @ Cf), r @ (-kp - kd @ Df + gravity)
