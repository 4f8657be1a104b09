"""Compiled per-tick arithmetic of the controllers (five axes, no allocation, no BLAS).

A 1 kHz law does a dozen element-wise operations on 5-vectors a tick; as numpy calls each costs
about a microsecond of dispatch, together more than the model's dynamics call itself. These
kernels do the same arithmetic in one call each, in the order the laws' docstrings write it (the
results equal numpy's to rounding: sums of five products in a different order).
``benchmarks/controllers.py`` times the ticks built on them.
"""

from __future__ import annotations

import numba
import numpy as np
import numpy.typing as npt

from obr_pin._law_kernels import clip_mask, computed_torque_command, friction_law, pd_command, rate_step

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
