"""Pieces the controllers share: gain parsing, input checks, the rate filter, the dynamics call.

Kept private: each controller module states its own law; these are the plumbing under it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from obr_pin.closed_loop.compiled import ActuatedTerms
from obr_pin.control._kernels import friction_law, rate_step
from obr_pin.errors import InputError
from obr_pin.experiment.signals import Measurement, Reference
from obr_pin.robot import Robot
from obr_pin.sim.friction import DriveFriction
from obr_pin.validation import finite_vector, positive_number

__all__ = [
    "Dynamics",
    "RateFilter",
    "check_period",
    "checked_inputs",
    "dynamics",
    "friction_torque",
    "gain_vector",
    "pid_state_space",
]

FloatArray = npt.NDArray[np.float64]


def gain_vector(value: float | npt.ArrayLike, name: str, unit: str) -> FloatArray:
    """A gain per axis (5,) >= 0 from a number or five numbers; ``unit`` names its unit in messages."""
    if isinstance(value, bool) or (np.ndim(value) == 0 and not isinstance(value, int | float | np.floating)):
        raise InputError(f"{name} must be a number or five numbers [{unit}], not {value!r}")
    values: npt.ArrayLike = [value] * 5 if np.ndim(value) == 0 else value  # type: ignore[assignment]
    gain = finite_vector(values, 5, f"{name} [{unit}]")
    if np.any(gain < 0.0):
        raise InputError(f"{name} must be >= 0 [{unit}], not {gain.tolist()}")
    return gain.copy()


def check_period(period: object) -> float:
    """A control period [s] in [1e-5, 0.1] (the rigs' range)."""
    value = positive_number(period, "period", "in seconds")
    if not 1e-5 <= value <= 0.1:
        raise InputError(f"period must be in [1e-5, 0.1] s, not {value!r}")
    return value


def checked_inputs(who: str, measurement: object, reference: object) -> tuple[FloatArray, Reference]:
    """The measured angles (5,) [rad] and the reference, or InputError (wrong types, NaN readings)."""
    if not isinstance(measurement, Measurement) or not isinstance(reference, Reference):
        raise InputError(
            f"{who}.update takes a Measurement and a Reference, not {type(measurement).__name__} "
            f"and {type(reference).__name__}"
        )
    return finite_vector(measurement.theta, 5, "measurement.theta"), reference


class RateFilter:
    """The rate of a sampled angle: the finite difference over the period through a first-order
    low-pass (backward Euler), or the raw difference without a cutoff.

        d_k = (y_k - y_{k-1}) / T,     rate_k = rate_{k-1} + a (d_k - rate_{k-1}),
        a = T / (1 / (2 pi f_c) + T)                                              [-]

    f_c [Hz] per axis (a number or five, each None for the raw difference: a = 1; NaN in
    ``cutoff``). The first sample
    has no rate (zero). :meth:`state_space` gives the same map as matrices.
    """

    def __init__(self, period: float, cutoff: float | Sequence[float | None] | None) -> None:
        self.period = period
        nyquist = 0.5 / period
        entries = [cutoff] * 5 if cutoff is None or np.ndim(cutoff) == 0 else list(cutoff)  # type: ignore[arg-type]
        if len(entries) != 5:
            raise InputError(f"rate_cutoff must be a number, None or 5 of them [Hz], not {cutoff!r}")
        raw = np.array([value is None for value in entries])
        values = gain_vector([1.0 if value is None else value for value in entries], "rate_cutoff", "Hz")  # type: ignore[arg-type]
        if np.any(values <= 0.0) or np.any(values >= nyquist):
            raise InputError(
                f"rate_cutoff must be above 0 and below the Nyquist frequency {nyquist:g} Hz, not {cutoff!r}"
            )
        self.cutoff = np.where(raw, np.nan, values)
        self.blend = np.where(raw, 1.0, period / (1.0 / (2.0 * math.pi * values) + period))
        self.reset()

    def reset(self) -> None:
        self._previous = np.zeros(5)
        self._started = False
        self.rate = np.zeros(5)

    def update(self, theta: FloatArray) -> FloatArray:
        """The rate (5,) [rad/s] after the sample ``theta`` (5,) float64 [rad] (a fresh array: an
        earlier rate a caller holds is not changed)."""
        rate = np.empty(5)
        if self._started:
            rate_step(theta, self._previous, self.rate, self.blend, self.period, rate)
        else:
            rate[:] = 0.0
            self._previous[:] = theta
            self._started = True
        self.rate = rate
        return rate

    def state_space(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(A, B, C, D) of the filter: state (y_{k-1}, rate_{k-1}) (10,), input y_k (5,), output rate_k."""
        a, T, eye, zero = np.diag(self.blend), self.period, np.eye(5), np.zeros((5, 5))
        C = np.hstack([-a / T, eye - a])
        D = a / T
        A = np.vstack([np.hstack([zero, zero]), C])
        B = np.vstack([eye, D])
        return A, B, C, D


class Dynamics(NamedTuple):
    """M (5, 5) [kg m^2], h = C dtheta + G (5,) and G (5,) [N m, link side]."""

    M: FloatArray
    h: FloatArray
    G: FloatArray


def dynamics(robot: Robot, theta: FloatArray, dtheta: FloatArray, *, out: ActuatedTerms | None = None) -> Dynamics:
    """M, h, G of ``robot`` at (theta, dtheta) without checking joint limits (a controller must not
    stop because a reading lies a hair past a model limit).

    The one place the controllers call the model's dynamics: ``Robot.dynamics`` (one closure for
    all three; into the buffers ``out``, ``ActuatedTerms.empty(5)``, when given: the result then
    lives there until the next call) where the robot has it, else the per-call methods (which
    share one cached closure).
    """
    fast = getattr(robot, "dynamics", None)
    if fast is not None:
        terms = fast(theta, dtheta, check_limits=False, out=out)
        return Dynamics(terms.M, terms.h, terms.G)
    return Dynamics(
        robot.mass_matrix(theta, check_limits=False),
        robot.nonlinear_effects(theta, dtheta, check_limits=False),
        robot.gravity_torque(theta, check_limits=False),
    )


def pid_state_space(
    rate: RateFilter, gear_ratio: FloatArray, kp: FloatArray, ki: FloatArray, kd: FloatArray, extra: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(A, B, C, D) of u = r (-Kp y + Ki i - Kd rate(y) + extra y), i_k = i_{k-1} - T y_k: the linear
    part of a PID on the read-angle deviation y (5,) [rad] -> motor torques (5,) [N m], ``extra``
    (5, 5) a further proportional term (e.g. dG/dtheta). States: the rate filter's, then one
    integrator per axis with Ki > 0 (an unused integrator would be a spurious pole at z = 1)."""
    Af, Bf, Cf, Df = rate.state_space()
    T, r = rate.period, np.diag(gear_ratio)
    used = np.flatnonzero(ki > 0.0)
    n = used.size
    select = np.eye(5)[:, used]  # (5, n)
    A = np.block([[Af, np.zeros((10, n))], [np.zeros((n, 10)), np.eye(n)]])
    B = np.vstack([Bf, -T * select.T])
    C = r @ np.hstack([-np.diag(kd) @ Cf, np.diag(ki) @ select])
    D = r @ (-np.diag(kp) - T * np.diag(ki) - np.diag(kd) @ Df + extra)
    return A, B, C, D


def friction_torque(friction: DriveFriction, speed: FloatArray) -> FloatArray:
    """``friction.torque(speed)`` (5,) [N m, motor side] for motor speeds (5,) [rad/s], compiled (the
    numpy law costs ~10 us a call, a fifth of a computed-torque period's budget)."""
    out = np.empty(5)
    friction_law(friction.packed, friction.regularisation_speed, speed, out)
    return out
