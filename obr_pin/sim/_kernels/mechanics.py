"""The compiled arithmetic of the stage and drive mechanics in one integration step: the motors' kicks
with set-valued friction, the links' half kicks, the tendon and stop torques, and the fused step
(see :mod:`obr_pin.sim._kernels`)."""

from __future__ import annotations

import math

import numpy as np

from obr_pin.sim._kernels._jit import jit as _jit

__all__ = [
    "FRICTION_COLUMNS",
    "begin_step",
    "end_step",
    "first_half",
    "motor_kick",
    "second_half",
    "slip_level",
    "stops",
    "tendons",
    "within",
]


#: Columns of the packed friction table (5, 8), one row per axis (see ``DriveFriction.packed``).
FRICTION_COLUMNS = (
    "coulomb+",
    "coulomb-",
    "stiction+",
    "stiction-",
    "viscous+",
    "viscous-",
    "stribeck_speed",
    "saturation_speed",
)


@_jit
def slip_level(friction: np.ndarray, axis: int, w: float) -> float:
    """Friction magnitude [N m] opposing motion in the sign of ``w`` [rad/s] (thesis ch. V.3 shape):
    F_c + (F_s - F_c) exp(-(w/w_s)^2) + F_v w_sat tanh(|w| / w_sat), each level per sign of w.
    ``friction`` is the packed (5, 8) table, columns :data:`FRICTION_COLUMNS`."""
    side = 0 if w >= 0.0 else 1
    speed = abs(w)
    row = friction[axis]
    coulomb, saturation = row[side], row[7]
    return (
        coulomb
        + (row[2 + side] - coulomb) * math.exp(-((speed / row[6]) ** 2))
        + row[4 + side] * saturation * math.tanh(speed / saturation)
    )


@_jit
def _slip_with_slope(row: np.ndarray, side: int, speed: float) -> tuple[float, float]:
    """:func:`slip_level` of one axis's table ``row`` on ``side`` (0: w > 0, 1: w < 0) at ``speed``
    = |w| > 0 [rad/s], and its derivative in the speed [N m s/rad]."""
    coulomb, stribeck, saturation = row[side], row[6], row[7]
    bump = math.exp(-((speed / stribeck) ** 2))
    level = math.tanh(speed / saturation)
    peak = row[2 + side] - coulomb
    value = coulomb + peak * bump + row[4 + side] * saturation * level
    slope = -2.0 * peak * bump * speed / (stribeck * stribeck) + row[4 + side] * (1.0 - level * level)
    return value, slope


@_jit
def _sliding_speed(row: np.ndarray, side: int, target: float, compliance: float) -> float:
    """The root s in (0, target) of s - target + compliance f(s) = 0 [rad/s] (f the slip level of
    ``row`` on ``side``, ``compliance`` = h / J): safeguarded Newton, bisection wherever a step would
    leave the bracket. The bracket holds a root whenever the motor slides (target > compliance F_s,
    the stiction level being f at zero speed); converged when a step or the bracket is within
    1e-13 + 1e-12 s. At most 60 iterations (the last iterate is returned should they run out; the
    kicks of ``tests/sim/test_mechanics.py`` check the residual of what it returns)."""
    low, high = 0.0, target
    value, slope = _slip_with_slope(row, side, target)
    s = target - compliance * value  # the first fixed-point iterate
    if not low < s < high:
        s = 0.5 * (low + high)
    for _ in range(60):
        value, slope = _slip_with_slope(row, side, s)
        g = s - target + compliance * value
        if g == 0.0:
            break
        if g > 0.0:
            high = s
        else:
            low = s
        derivative = 1.0 + compliance * slope
        updated = s - g / derivative if derivative > 0.0 else math.inf
        if not low <= updated <= high:  # outside the bracket (or no usable slope): bisect
            updated = 0.5 * (low + high)
        tolerance = 1e-13 + 1e-12 * updated
        converged = abs(updated - s) <= tolerance or high - low <= tolerance
        s = updated
        if converged:
            break
    return s


@_jit
def motor_kick(
    speed: np.ndarray,
    torque: np.ndarray,
    tendon: np.ndarray,
    h: float,
    drive: np.ndarray,
    friction: np.ndarray,
    out: np.ndarray,
    energy: np.ndarray,
) -> None:
    """Motor speeds after a half step h of command, tendon reaction and set-valued friction (see
    ``Plant._substep``); energy[0] += input work, energy[1] += friction loss [J].

    Backward Euler in the friction: J (w1 - free) = -h f(w1), f set-valued at rest. The motor
    sticks (w1 = 0) when the impulse the other torques give, J free, is within the stiction
    impulse h F_s of that direction; otherwise it slides on with the slip level at its new speed,
    w1 = free -+ h f(w1) / J, whose root between rest and ``free`` :func:`_sliding_speed` finds
    (to 1e-12 relative).
    """
    for i in range(speed.shape[0]):
        ratio, inertia = drive[0, i], drive[3, i]
        compliance = h / inertia
        w0 = speed[i]
        free = w0 + h * (torque[i] - ratio * tendon[i]) / inertia
        w1 = 0.0
        if free != 0.0:
            side = 0 if free > 0.0 else 1
            sign = 1.0 if free > 0.0 else -1.0
            if abs(free) > compliance * friction[i, 2 + side]:  # beyond stiction: it slides
                w1 = sign * _sliding_speed(friction[i], side, abs(free), compliance)
        mean = 0.5 * (w0 + w1)
        energy[0] += h * torque[i] * mean
        energy[1] += inertia * (free - w1) * mean
        out[i] = w1


@_jit
def first_half(
    v: np.ndarray,
    link: np.ndarray,
    motor_angle: np.ndarray,
    motor_speed: np.ndarray,
    tendon: np.ndarray,
    torque: np.ndarray,
    dt: float,
    drive: np.ndarray,
    friction: np.ndarray,
    work_links: np.ndarray,
    work_motors: np.ndarray,
    energy: np.ndarray,
) -> None:
    """First half kick and the drift. Links (rows of ``work_links``): v_half = v + dt/2 a, the
    displacement dt v_half, the predicted end velocity v_half + dt/2 a. Motors (rows of
    ``work_motors``): new angles phi + dt w_half, w_half, the predicted end speed 2 w_half - w
    (0 for a motor stuck at rest)."""
    h = 0.5 * dt
    for j in range(v.shape[0]):
        half = v[j] + h * link[j]
        work_links[0, j] = half
        work_links[1, j] = dt * half
        work_links[2, j] = half + h * link[j]
    motor_kick(motor_speed, torque, tendon, h, drive, friction, work_motors[1], energy)
    for i in range(motor_angle.shape[0]):
        work_motors[0, i] = motor_angle[i] + dt * work_motors[1, i]
        # a motor the kick stopped stays stopped (extrapolating would reverse it for its damper)
        w_half = work_motors[1, i]
        work_motors[2, i] = 0.0 if w_half == 0.0 else 2.0 * w_half - motor_speed[i]


@_jit
def tendons(
    q: np.ndarray,
    v: np.ndarray,
    motor_angle: np.ndarray,
    motor_speed: np.ndarray,
    axes: np.ndarray,
    drive: np.ndarray,
    joint_torque: np.ndarray,
    tendon: np.ndarray,
) -> float:
    """Tendon torques k (r (phi - s) - theta) + c (r w - dtheta) into ``tendon`` and onto the actuated
    entries of ``joint_torque`` (s: the tendon's slip on its capstan, row 4 of ``drive``, zero unless a
    fault made it slip); returns the dampers' dissipated power [W]."""
    lost = 0.0
    for i in range(axes.shape[0]):
        j = axes[i]
        ratio, stiffness, damping = drive[0, i], drive[1, i], drive[2, i]
        rate = ratio * motor_speed[i] - v[j]
        tau = stiffness * (ratio * (motor_angle[i] - drive[4, i]) - q[j]) + damping * rate
        tendon[i] = tau
        joint_torque[j] = tau
        lost += damping * rate * rate
    return lost


@_jit
def second_half(
    work_links: np.ndarray,
    link: np.ndarray,
    work_motors: np.ndarray,
    torque: np.ndarray,
    dt: float,
    drive: np.ndarray,
    friction: np.ndarray,
    v_out: np.ndarray,
    w_out: np.ndarray,
    energy: np.ndarray,
) -> None:
    """Second half kick: links v = v_half + dt/2 a(end); motors kicked from w_half with the tendon
    torques at the end (row 3 of ``work_motors``)."""
    h = 0.5 * dt
    for j in range(v_out.shape[0]):
        v_out[j] = work_links[0, j] + h * link[j]
    motor_kick(work_motors[1], torque, work_motors[3], h, drive, friction, w_out, energy)


@_jit
def within(q: np.ndarray, index: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> bool:
    """Whether every q[index[k]] lies in [lower[k], upper[k]] (False for NaN)."""
    for k in range(index.shape[0]):
        value = q[index[k]]
        if not (lower[k] <= value <= upper[k]):
            return False
    return True


@_jit
def stops(
    q: np.ndarray,
    v: np.ndarray,
    axes: np.ndarray,
    table: np.ndarray,
    joint_torque: np.ndarray,
    stop_torque: np.ndarray,
    contact: np.ndarray,
) -> float:
    """The axes' compliant stops, added onto the actuated entries of ``joint_torque``.

    ``table`` (4, 5): rows lower, upper [rad], stiffness [N m/rad], damping [N m s/rad]. Past a stop
    by d, the stop pushes back k d and damps c dtheta, never pulling (unilateral: the total is
    clipped at zero). ``stop_torque`` gets the torques, ``contact`` -1 / 0 / +1 (lower, none,
    upper) per axis; returns the damper's dissipated power [W]."""
    lost = 0.0
    for i in range(axes.shape[0]):
        j = axes[i]
        theta, rate = q[j], v[j]
        tau = 0.0
        side = -1 if theta < table[0, i] else (1 if theta > table[1, i] else 0)
        if side != 0:
            elastic = table[2, i] * (table[0 if side < 0 else 1, i] - theta)  # pushes back into the range
            tau = elastic - table[3, i] * rate
            if side * tau > 0.0:  # unilateral: the stop never pulls the axis on (lower: tau >= 0)
                tau = 0.0
            else:
                lost += (elastic - tau) * rate  # the damper's share of the work, >= 0 while it pushes
        stop_torque[i] = tau
        contact[i] = side
        joint_torque[j] += tau
    return lost


# ---------------------------------------------------------------------------------------------
# The fused step: the plant's hot path in three compiled calls (begin_step and end_step here, keep_closed in
# :mod:`~obr_pin.sim._kernels.closure`) around Pinocchio's dynamics and its
# constraint Jacobian (each call costs ~0.3 us; the same arithmetic as separate calls costs ~4 us).


@_jit
def begin_step(
    q: np.ndarray,
    v: np.ndarray,
    link: np.ndarray,
    motor_angle: np.ndarray,
    motor_speed: np.ndarray,
    tendon: np.ndarray,
    torque: np.ndarray,
    dt: float,
    drive: np.ndarray,
    friction: np.ndarray,
    axes: np.ndarray,
    stop_table: np.ndarray,
    work_links: np.ndarray,
    work_motors: np.ndarray,
    energy: np.ndarray,
    q_next: np.ndarray,
    joint_torque: np.ndarray,
    end_stop: np.ndarray,
    end_contact: np.ndarray,
) -> float:
    """:func:`first_half`, the drift q_next = q + dt v_half (every joint of the model is a 1-DOF
    revolute or prismatic joint, so ``pin.integrate`` is this sum; the plant checks it), and the
    tendon and stop torques at the end state onto ``joint_torque``; returns the dampers' power
    there [W]."""
    first_half(v, link, motor_angle, motor_speed, tendon, torque, dt, drive, friction, work_links, work_motors, energy)
    for j in range(q.shape[0]):
        q_next[j] = q[j] + work_links[1, j]
    lost = tendons(q_next, work_links[2], work_motors[0], work_motors[2], axes, drive, joint_torque, work_motors[3])
    return lost + stops(q_next, work_links[2], axes, stop_table, joint_torque, end_stop, end_contact)


@_jit
def end_step(
    work_links: np.ndarray,
    acceleration: np.ndarray,
    work_motors: np.ndarray,
    torque: np.ndarray,
    dt: float,
    drive: np.ndarray,
    friction: np.ndarray,
    energy: np.ndarray,
    start_loss: float,
    end_loss: float,
    v: np.ndarray,
    link: np.ndarray,
    motor_angle: np.ndarray,
    motor_speed: np.ndarray,
    tendon: np.ndarray,
    stop_torque: np.ndarray,
    end_stop: np.ndarray,
    contact: np.ndarray,
    end_contact: np.ndarray,
) -> bool:
    """:func:`second_half` with the end accelerations, the dampers' loss (trapezoidal), and the end
    state copied in (link accelerations, motor angles, tendon and stop torques); returns whether a
    stop contact changed (``contact`` is then left for the caller to update)."""
    second_half(work_links, acceleration, work_motors, torque, dt, drive, friction, v, motor_speed, energy)
    energy[2] += 0.5 * dt * (start_loss + end_loss)
    for j in range(link.shape[0]):
        link[j] = acceleration[j]
    changed = False
    for i in range(motor_angle.shape[0]):
        motor_angle[i] = work_motors[0, i]
        tendon[i] = work_motors[3, i]
        stop_torque[i] = end_stop[i]
        if contact[i] != end_contact[i]:
            changed = True
    return changed
