"""Controller laws a rig can run inside its own compiled loop: their per-tick kernels and
:func:`law_tick`.

A controller's ``update`` costs a Python call, a ``Measurement`` and a ``Reference`` a period (about
10 us); where its law is plain arithmetic on arrays it can also offer it compiled: ``compiled_law()``
returns a :class:`~obr_pin.experiment.compiled_law.CompiledLaw` (or None where this configuration
has none), and a rig that runs periods in compiled code (the simulated rig,
:mod:`obr_pin.sim.segment`) calls :func:`law_tick` instead of ``update`` for the periods of a
segment. The law's state lives in the controller's own array (``CompiledLaw.state``, edited in
place by both routes), so the per-period ``update`` and the compiled loop compute the same numbers,
bit for bit (``tests/sim/test_segment.py``); after a segment the rig calls ``finish(t)`` with the
time of the segment's last period, so the controller's Python side (the time of its last sample)
follows.

This module sits below the controllers (:mod:`obr_pin.control`) and the rig (:mod:`obr_pin.sim`),
which both build on it and neither on the other; of obr_pin it imports only the robot's fused
dynamics kernels (:mod:`obr_pin._fused_kernels`); the laws' layouts are described in
:mod:`obr_pin.experiment.compiled_law`.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
import numpy.typing as npt
from numba.extending import overload

from obr_pin._fused_kernels import state_terms

__all__ = [
    "clip_mask",
    "computed_torque_command",
    "friction_law",
    "law_tick",
    "pd_command",
    "rate_step",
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
    law's gravity may be the identified one; both zero where it is the model's own), with
    e = target - theta [rad], command = r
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
def pd_command(
    theta: FloatArray,
    target: FloatArray,
    previous: FloatArray,
    rate: FloatArray,
    has_previous: bool,
    inverse_period: float,
    blend: float,
    kp: FloatArray,
    kd: FloatArray,
    bias: FloatArray,
    gravity: FloatArray,
    gear_ratio: FloatArray,
    rate_out: FloatArray,
    out: FloatArray,
) -> None:
    """:class:`~obr_pin.control.JointPD`'s law per axis, in its order: with a previous sample the
    rate (theta - previous) / T (blended: rate + a (difference - rate)) into ``rate_out`` (else
    ``rate`` is kept; ``rate_out`` may be ``rate``), previous <- theta, then
    u = r (Kp (target - theta) - Kd rate + bias + G)."""
    for i in range(theta.shape[0]):
        new_rate = rate[i]
        if has_previous:
            difference = (theta[i] - previous[i]) * inverse_period
            new_rate = difference if blend == 1.0 else rate[i] + blend * (difference - rate[i])
        rate_out[i] = new_rate
        previous[i] = theta[i]
        tau = kp[i] * (target[i] - theta[i]) - kd[i] * new_rate
        tau = tau + bias[i]
        tau = tau + gravity[i]
        out[i] = gear_ratio[i] * tau


def law_tick(law: Any, theta: FloatArray, target: FloatArray, rate: FloatArray, acceleration: FloatArray,
             command: FloatArray) -> bool:  # fmt: skip
    """One tick of a compiled law (``CompiledLaw.arguments``) on the measured angles ``theta``
    [rad] and the reference row (``target`` [rad], ``rate`` [rad/s], ``acceleration`` [rad/s^2]; a
    rate or acceleration the reference does not give is NaN, read as zero) into ``command`` (5,)
    [N m, motor side]. False where the controller's ``update`` must take the tick (an event it
    records, a state the model's usual path does not close): the caller then undoes the tick. Compiled
    callers only (the implementation is chosen by the law's type)."""
    raise NotImplementedError("law_tick runs in compiled code (obr_pin.sim._kernels.segment)")


@overload(law_tick, inline="always")
def _law_tick(law, theta, target, rate, acceleration, command):  # unannotated: numba matches the implementations
    if len(law) == 3:

        def pd(law, theta, target, rate, acceleration, command):
            _, parameters, state = law
            return _pd_tick(parameters, state, theta, target, command)

        return pd

    def ct(law, theta, target, rate, acceleration, command):
        _, parameters, state, extra = law
        return _ct_tick(parameters, state, extra, theta, target, rate, acceleration, command)

    return ct


@numba.njit(cache=True, nogil=True, inline="always")
def _pd_tick(parameters: FloatArray, state: FloatArray, theta: FloatArray, target: FloatArray,
             command: FloatArray) -> bool:  # fmt: skip
    """``LAW_PD``: :class:`~obr_pin.control.JointPD`'s ``update`` after its checks."""
    pd_command(
        theta, target, state[0], state[1], state[2, 0] != 0.0, parameters[5, 0], parameters[5, 1], parameters[0],
        parameters[1], parameters[2], parameters[3], parameters[4], state[1], command,
    )  # fmt: skip
    state[2, 0] = 1.0
    return True


@numba.njit(cache=True, nogil=True, inline="always")
def _ct_tick(parameters: FloatArray, state: FloatArray, extra: Any, theta: FloatArray, target: FloatArray,
             rate_ref: FloatArray, acceleration_ref: FloatArray, command: FloatArray) -> bool:  # fmt: skip
    """``LAW_CT``: :class:`~obr_pin.control.ComputedTorque`'s ``update`` after its checks (the
    rate filter, the model's fused dynamics, eq. 48 with friction, the clip); False where the fused
    dynamics leave the usual path or an axis starts being clipped (an event)."""
    friction, zero, bound, mass, h, gravity, torque, work = extra
    dtheta_ref, ddtheta_ref, clipped = work
    kp, kd, gear_ratio, error_rate = parameters[0], parameters[1], parameters[2], parameters[3]
    limit, blend = parameters[4], parameters[5]
    period, regularisation = parameters[6, 0], parameters[6, 1]
    has_friction, measured = parameters[6, 2] != 0.0, parameters[6, 3] != 0.0
    previous, rate = state[0], state[1]
    if state[2, 0] != 0.0:
        rate_step(theta, previous, rate, blend, period, rate)
    else:
        rate[:] = 0.0
        previous[:] = theta
        state[2, 0] = 1.0
    for i in range(5):  # a rate or acceleration the reference does not give is zero
        dtheta_ref[i] = 0.0 if math.isnan(rate_ref[i]) else rate_ref[i]
        ddtheta_ref[i] = 0.0 if math.isnan(acceleration_ref[i]) else acceleration_ref[i]
    neutral, q, seed_head, seed_tail, closure, passive, terms = bound
    at_theta, at_rate = (theta, rate) if measured else (target, dtheta_ref)
    # no generalised gravity pass: h holds the model's gravity, the law's own (zero for both G terms,
    # as the controller's update passes them)
    if not state_terms(at_theta, at_rate, zero, False, False, False, neutral, q, seed_head, seed_tail, closure,
                       passive, terms, mass, h, gravity, torque):  # fmt: skip
        return False
    anything = computed_torque_command(
        mass, h, zero, zero, ddtheta_ref, target, theta, dtheta_ref, rate, kp, kd, gear_ratio, error_rate,
        friction, regularisation, has_friction, limit, state[4], command, clipped,
    )  # fmt: skip
    if anything:
        for i in range(5):
            if clipped[i] and state[3, i] == 0.0:
                return False  # a clipping onset: the controller's update records its event
        state[2, 1] += 1.0
        for i in range(5):
            command[i] = min(max(command[i], -limit[i]), limit[i])
    for i in range(5):
        state[3, i] = 1.0 if clipped[i] else 0.0
    return True
