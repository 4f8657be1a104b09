"""Compiled per-tick arithmetic of the controllers (five axes, no allocation, no BLAS).

A 1 kHz law does a dozen element-wise operations on 5-vectors a tick; as numpy calls each costs
about a microsecond of dispatch, together more than the model's dynamics call itself. These
kernels do the same arithmetic in one call each, in the order the laws' docstrings write it (the
results equal numpy's to rounding: sums of five products in a different order).
``benchmarks/controllers.py`` times the ticks built on them.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt

from obr_pin._law_kernels import pd_command

__all__ = [
    "clip_mask",
    "computed_torque_command",
    "friction_law",
    "pd_command",
    "pid_command",
    "rate_step",
    "stretch_compensated_command",
    "tendon_torque",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
_jit = numba.njit(cache=True, nogil=True)


@_jit
def rate_step(
    theta: FloatArray, previous: FloatArray, rate: FloatArray, blend: FloatArray, period: float, out: FloatArray
) -> None:
    """One step of :class:`~obr_pin.control._common.RateFilter`: out = rate + a ((theta - previous)
    / T - rate) per axis (a = 1: the raw difference); then previous <- theta."""
    for i in range(theta.shape[0]):
        difference = (theta[i] - previous[i]) / period
        a = blend[i]
        out[i] = difference if a == 1.0 else rate[i] + a * (difference - rate[i])
        previous[i] = theta[i]


@_jit
def clip_mask(command: FloatArray, limit: FloatArray, clipped: BoolArray) -> bool:
    """clipped[i] = |command[i]| > limit[i]; returns whether any is (NaN commands are not clipped)."""
    anything = False
    for i in range(command.shape[0]):
        over = abs(command[i]) > limit[i]
        clipped[i] = over
        anything = anything or over
    return anything


@_jit
def computed_torque_command(
    mass: FloatArray,
    nonlinear: FloatArray,
    gravity_model: FloatArray,
    gravity: FloatArray,
    ddtheta_ref: FloatArray,
    target: FloatArray,
    theta: FloatArray,
    dtheta_ref: FloatArray,
    rate: FloatArray,
    kp: FloatArray,
    kd: FloatArray,
    gear_ratio: FloatArray,
    friction_error_rate: FloatArray,
    packed: FloatArray,
    regularisation: float,
    has_friction: bool,
    limit: FloatArray,
    feed_forward: FloatArray,
    command: FloatArray,
    clipped: BoolArray,
) -> bool:
    """Eq. 48 on the links, then through the gear, with the friction law at the demanded speed:
    feed_forward = M ddtheta_ref + h - G_model + gravity [N m, link side] (h holds G_model: the
    law's gravity may be the identified one), with e = target - theta [rad], command = r
    (feed_forward + Kp e + Kd (dtheta_ref - rate)) + F((dtheta_ref + lambda e) / r)
    [N m, motor side] (F only ``has_friction``); ``clipped`` marks |command| above ``limit``
    (the caller clips), the return whether any is."""
    n = theta.shape[0]
    demanded = np.empty(n)
    for i in range(n):
        total = 0.0
        for j in range(n):
            total += mass[i, j] * ddtheta_ref[j]
        total += nonlinear[i] - gravity_model[i] + gravity[i]
        feed_forward[i] = total
        e = target[i] - theta[i]
        command[i] = gear_ratio[i] * (total + kp[i] * e + kd[i] * (dtheta_ref[i] - rate[i]))
        demanded[i] = (dtheta_ref[i] + friction_error_rate[i] * e) / gear_ratio[i]
    if has_friction:
        friction = np.empty(n)
        friction_law(packed, regularisation, demanded, friction)
        for i in range(n):
            command[i] += friction[i]
    return clip_mask(command, limit, clipped)


@_jit
def friction_law(packed: FloatArray, regularisation: float, speed: FloatArray, out: FloatArray) -> None:
    """:class:`~obr_pin.sim.friction.DriveFriction`'s smooth law [N m, motor side] at motor speeds
    [rad/s] on its packed (5, 8) table (columns coulomb+-, stiction+-, viscous+-, Stribeck speed,
    saturation speed)."""
    for i in range(speed.shape[0]):
        w = speed[i]
        side = 1 if w < 0.0 else 0
        coulomb = packed[i, side]
        static = coulomb + (packed[i, 2 + side] - coulomb) * math.exp(-((w / packed[i, 6]) ** 2))
        saturation = packed[i, 7]
        out[i] = math.tanh(w / regularisation) * static + packed[i, 4 + side] * saturation * math.tanh(w / saturation)


@_jit
def _winding(command: float, error: float, limit: float) -> bool:
    """Conditional integration's test: the drive at its limit and pushed further by the error."""
    return abs(command) > limit and ((command > 0.0 and error > 0.0) or (command < 0.0 and error < 0.0))


@_jit
def pid_command(
    theta_ref: FloatArray,
    theta: FloatArray,
    dtheta_ref: FloatArray,
    rate: FloatArray,
    gravity: FloatArray,
    kp: FloatArray,
    ki: FloatArray,
    kd: FloatArray,
    gear_ratio: FloatArray,
    limit: FloatArray,
    period: float,
    integral: FloatArray,
    command: FloatArray,
    clipped: BoolArray,
) -> bool:
    """PID + gravity (thesis ch. VI.1): e = theta_ref - theta, I += T e, command = r (Kp e + Ki I +
    Kd (dtheta_ref - rate) + G) [N m, motor side]; where the command passes the limit in the
    error's direction the integral keeps its previous value (conditional integration).
    ``clipped`` marks |command| above ``limit`` (the caller clips), the return whether any is."""
    for i in range(theta.shape[0]):
        e = theta_ref[i] - theta[i]
        rest = kp[i] * e + kd[i] * (dtheta_ref[i] - rate[i]) + gravity[i]
        previous = integral[i]
        integral[i] = previous + period * e
        value = gear_ratio[i] * (rest + ki[i] * integral[i])
        if _winding(value, e, limit[i]):
            integral[i] = previous
            value = gear_ratio[i] * (rest + ki[i] * previous)
        command[i] = value
    return clip_mask(command, limit, clipped)


@_jit
def tendon_torque(
    mass: FloatArray,
    nonlinear: FloatArray,
    model_gravity: FloatArray,
    gravity: FloatArray,
    armature: FloatArray,
    ddtheta: FloatArray,
    out: FloatArray,
) -> None:
    """tau_t = M ddtheta - J_a ddtheta + h - G_model + gravity [N m, link side]: the tendons' torque on
    the reference (M includes the rotor armature J_a, which the tendons do not carry)."""
    n = ddtheta.shape[0]
    for i in range(n):
        total = 0.0
        for j in range(n):
            total += mass[i, j] * ddtheta[j]
        out[i] = total - armature[i] * ddtheta[i] + nonlinear[i] - model_gravity[i] + gravity[i]


@_jit
def stretch_compensated_command(
    tendon: FloatArray,
    stiffness: FloatArray,
    armature: FloatArray,
    theta_ref: FloatArray,
    dtheta_ref: FloatArray,
    ddtheta_ref: FloatArray,
    theta: FloatArray,
    rate: FloatArray,
    kp: FloatArray,
    ki: FloatArray,
    kd: FloatArray,
    friction_error_rate: FloatArray,
    gear_ratio: FloatArray,
    limit: FloatArray,
    period: float,
    stretch: FloatArray,
    has_stretch: bool,
    integral: FloatArray,
    packed: FloatArray,
    regularisation: float,
    has_friction: bool,
    command: FloatArray,
    clipped: BoolArray,
) -> bool:
    """The stretch-compensated law (:mod:`obr_pin.control.stretch_compensated`): the stretch
    tau_t / k and its one-period difference (zero on the first period) give the motor target and
    its rate; e = target - theta; I += T e; command = r (Kp e + Ki I + Kd (rate_target - rate) +
    tau_t + J_a ddtheta_ref) + F((rate_target + lambda e) / r) [N m, motor side], lambda the
    ``friction_error_rate``; ``stretch`` is updated in place. Conditional integration: when any
    axis with Ki > 0 passes its limit in the error's direction, every axis doing so keeps its
    previous integral. ``clipped`` marks |command| above ``limit`` (the caller clips), the return
    whether any is."""
    n = theta.shape[0]
    errors = np.empty(n)
    rests = np.empty(n)
    previous = np.empty(n)
    friction = np.zeros(n)
    demanded = np.empty(n)
    for i in range(n):
        new_stretch = tendon[i] / stiffness[i]
        stretch_rate = (new_stretch - stretch[i]) / period if has_stretch else 0.0
        stretch[i] = new_stretch
        target_rate = dtheta_ref[i] + stretch_rate
        e = theta_ref[i] + new_stretch - theta[i]
        errors[i] = e
        rests[i] = kp[i] * e + kd[i] * (target_rate - rate[i]) + tendon[i] + armature[i] * ddtheta_ref[i]
        previous[i] = integral[i]
        integral[i] += period * e
        demanded[i] = (target_rate + friction_error_rate[i] * e) / gear_ratio[i]
    if has_friction:
        friction_law(packed, regularisation, demanded, friction)
    hold = False
    for i in range(n):
        command[i] = gear_ratio[i] * (rests[i] + ki[i] * integral[i]) + friction[i]
        if ki[i] > 0.0 and _winding(command[i], errors[i], limit[i]):
            hold = True
    if hold:
        for i in range(n):
            if _winding(command[i], errors[i], limit[i]):
                integral[i] = previous[i]
                command[i] = gear_ratio[i] * (rests[i] + ki[i] * previous[i]) + friction[i]
    return clip_mask(command, limit, clipped)
