"""The run loop's periods in one compiled call: the DAQ, a compiled controller law, the mechanics
(Pinocchio's constraint dynamics through the native shim) and the truth's channels.

:func:`run_segment` runs the periods ``first .. stop - 1`` of a run as the Python loop of
:mod:`obr_pin.sim.runner` runs each (the same kernels in the same order: the encoders and the
software's conversion, the law, the truth's row and the needle tip, the amplifiers, the substeps of
:meth:`obr_pin.sim.mechanics.Mechanics.advance` with the loop keeper's pull-back and projection),
and the loop check's measurement every ``check_every`` ticks, and returns at the first period that
needs the Python loop: a stop contact, an amplifier's limiting onset or derating change, a tick the
law declines (a clipping onset, a state off the fused dynamics' path), a non-finite command, a
residual the pull-back cannot absorb, a state the check must close, a passive joint at its stop.
That period is undone (every state it changed is restored from a copy taken at its start) and run
again by the Python loop, which then records its events, raises its errors or ends the run,
identically. The loop keeper's refresh of its pseudo-inverses (every ``REFRESH_PERIODS``) runs in
the kernel too. The caller (:mod:`obr_pin.sim.segment`) keeps out of a segment the periods only
Python does (fault onsets, motion capture, encoder noise, active faults).

numba caches a kernel keyed on its own file only; :func:`run_segment` calls the kernels of
:mod:`~obr_pin.sim._kernels.mechanics`, :mod:`~obr_pin.sim._kernels.closure`,
:mod:`~obr_pin.sim._kernels.daq`, :mod:`obr_pin._law_kernels` and the shim's wrappers: after editing
one of those during development, touch this file (an install writes every file anew).
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from obr_pin._law_kernels import law_tick
from obr_pin.closed_loop._kernels import residual as loop_residual
from obr_pin.closed_loop.native import constraint_dynamics, constraints_jacobian, forward_kinematics
from obr_pin.sim._kernels._jit import jit as _jit
from obr_pin.sim._kernels.closure import keep_closed
from obr_pin.sim._kernels.daq import amplify, limiting_began, record_state, sense
from obr_pin.sim._kernels.mechanics import begin_step, end_step, stops, tendons, within
from obr_pin.sim._kernels.refresh import REFRESHED, refresh

__all__ = ["needle_tip", "run_segment"]


@_jit
def needle_tip(
    handle: int, q: np.ndarray, placements: np.ndarray, parent: int, frame: np.ndarray, out: np.ndarray
) -> None:
    """The tip (3,) [m]: forward kinematics on the shim, then oMi[parent] * frame (``frame``: the
    frame's placement in its joint, rotation column-major then translation, as ``placements`` rows)."""
    forward_kinematics(handle, q)
    for i in range(3):
        total = 0.0
        for j in range(3):
            total += placements[parent, i + 3 * j] * frame[9 + j]
        out[i] = total + placements[parent, 9 + i]


@numba.njit(cache=True, nogil=True, inline="always")
def _substep(mech: Any, keep: Any) -> bool:
    """One step of :meth:`Mechanics._substep` on the shim; False where the Python loop must take the
    period (a contact began or ended, a residual too large or not finite)."""
    (handle, q, v, link, motor_angle, motor_speed, tendon, stop_torque, contact, torque, dt, _, drive, friction,
     axes, stop_table, work_links, work_motors, energy, q_next, joint_torque, end_stop, end_contact, ddq, start,
     _, _, _) = mech  # fmt: skip
    (a_rotation, a_error, b_rotation, b_error, weld_error, residual, position_pinv, passive, jacobian, velocity_pinv,
     velocity_error, limit, sizes, figures, _, _, _, _, _, _, _, _, _, _, _, _) = keep  # fmt: skip
    if start[0] == 0.0:  # the forces and accelerations at the state are not known yet
        loss = tendons(q, v, motor_angle, motor_speed, axes, drive, joint_torque, tendon)
        start[1] = loss + stops(q, v, axes, stop_table, joint_torque, stop_torque, contact)
        constraint_dynamics(handle, q, v, joint_torque)
        link[:] = ddq
        start[0] = 1.0
    end_loss = begin_step(
        q, v, link, motor_angle, motor_speed, tendon, torque, dt, drive, friction, axes, stop_table, work_links,
        work_motors, energy, q_next, joint_torque, end_stop, end_contact,
    )  # fmt: skip
    constraint_dynamics(handle, q_next, work_links[2], joint_torque)
    changed = end_step(
        work_links, ddq, work_motors, torque, dt, drive, friction, energy, start[1], end_loss, v, link, motor_angle,
        motor_speed, tendon, stop_torque, end_stop, contact, end_contact,
    )  # fmt: skip
    start[1] = end_loss
    if changed:
        return False
    constraints_jacobian(handle)
    keep_closed(
        a_rotation, a_error, b_rotation, b_error, weld_error, residual, position_pinv, passive, q_next, jacobian,
        velocity_pinv, v, velocity_error, limit, sizes,
    )  # fmt: skip
    if sizes[0] > figures[0]:
        figures[0] = sizes[0]
    if sizes[1] > figures[1]:
        figures[1] = sizes[1]
    if not sizes[0] <= limit:
        return False
    q[:] = q_next
    return True


@numba.njit(cache=True, nogil=True, inline="always")
def _save(state: Any, backup: Any) -> None:
    """Copy each array of ``state`` into its twin in ``backup`` (the 17 arrays a period changes)."""
    backup[0][...] = state[0]
    backup[1][...] = state[1]
    backup[2][...] = state[2]
    backup[3][...] = state[3]
    backup[4][...] = state[4]
    backup[5][...] = state[5]
    backup[6][...] = state[6]
    backup[7][...] = state[7]
    backup[8][...] = state[8]
    backup[9][...] = state[9]
    backup[10][...] = state[10]
    backup[11][...] = state[11]
    backup[12][...] = state[12]
    backup[13][...] = state[13]
    backup[14][...] = state[14]
    backup[15][...] = state[15]
    backup[16][...] = state[16]


@_jit
def run_segment(
    first: int, stop: int, tick: int, check_every: int, daq: Any, mech: Any, keep: Any, tip: Any, channels: Any,
    law: Any,
    progress: Any,
) -> int:  # fmt: skip
    """Periods ``first .. stop - 1`` (see the module docstring), the first starting at the
    mechanics' ``tick``, with the loop check after every period that ends on a multiple of
    ``check_every`` ticks and the keeper's refresh before each period it is due; returns the first
    period not run (``stop``, or the period the Python loop must take, left as it found it: also
    one whose check finds the state's residual above its tolerance, which the Python loop closes).

    Argument tuples (the arrays of the plant's objects, edited in place):
        daq: encoder zero, counts per rad, the conversion's theta at zero and resolution, the
            amplifiers' torque constant, continuous and peak current, budget, thermal state,
            derating, the pending command, the previous period's limiting, the control period.
        mech: the shim handle, q, v, the start accelerations, motor angles and speeds, tendon and
            stop torques, contacts, the applied torque, dt, substeps, drive, friction, axes, stop
            table, the step's work arrays, the energy book, q_next, the joint torques, the end stop
            torques and contacts, the shim's ddq, (start valid, start loss), the passive joints'
            indices and bounds.
        keep: the constraint data's views, the residual, the pseudo-inverses (positions, with the
            passive indices; velocities, with the shim's constraint Jacobian), J v, the full
            projection's threshold, the step's sizes, the figures (step excursion, velocity error,
            drift), then the check's: the loop closure's shim handle, placements, layout (six arrays),
            residual buffer, and the state tolerance; last the refresh's (its kernel's arguments after
            q, the tick of the last refresh (1,) int64, the periods between refreshes): a period
            starting that many ticks after the last refresh refreshes first, at the state (the
            dynamics call there, then :func:`~obr_pin.sim._kernels.refresh.refresh`), as
            ``Mechanics.begin_period`` does; a refresh that fails leaves the period to Python.
        tip: the shim's placements, the tip frame's parent joint and placement, the tip interval.
        channels: the run's t, counts, reference (angles, rates, accelerations: NaN where the table
            has none), command, applied, limited, theta, dtheta, motor angle and speed, tendon,
            stop, tip_t and tip.
        law: ``CompiledLaw.arguments`` (:func:`obr_pin._law_kernels.law_tick`; a tick it declines
            goes to the Python loop).
        progress: (1,) int64, the first period not yet completed, written after each (the caller's
            books follow it even when an interrupt arrives as the call returns).
    """
    (encoder_zero, counts_per_rad, theta_at_zero, resolution, constant, continuous, peak, budget, thermal, derated,
     pending, previous_limited, period) = daq  # fmt: skip
    (handle, q, v, link, motor_angle, motor_speed, tendon, stop_torque, contact, torque, _, substeps, _, _, axes,
     _, _, _, energy, _, joint_torque, _, _, _, start, passive_index, passive_low, passive_high) = mech  # fmt: skip
    (_, _, _, _, _, _, _, _, _, _, _, _, _, figures, closure, closure_placements, kinds, joints1, joints2, place1,
     place2, rows, residual, closed_at, tolerance, refreshing) = keep  # fmt: skip
    refresh_arguments, refreshed_at, refresh_every = refreshing
    placements, parent, frame, tip_every = tip
    (t, counts_out, reference, reference_rate, reference_acceleration, command_out, applied_out, limited_out,
     theta_out, dtheta_out, motor_out, speed_out, tendon_out, stop_out, tip_t, tip_out) = channels  # fmt: skip
    law_state = law[2]
    state = (q, v, link, motor_angle, motor_speed, tendon, stop_torque, contact, energy, torque, start, thermal,
             derated, pending, previous_limited, law_state, figures)  # fmt: skip
    backup = (q.copy(), v.copy(), link.copy(), motor_angle.copy(), motor_speed.copy(), tendon.copy(),
              stop_torque.copy(), contact.copy(), energy.copy(), torque.copy(), start.copy(), thermal.copy(),
              derated.copy(), pending.copy(), previous_limited.copy(), law_state.copy(), figures.copy())  # fmt: skip
    counts = np.empty(5, dtype=np.int64)
    theta, command = np.empty(5), np.empty(5)
    for k in range(first, stop):
        now = tick + k - first
        if now >= refreshed_at[0] + refresh_every:  # Mechanics.begin_period: the keeper's refresh at the state
            constraint_dynamics(handle, q, v, joint_torque)
            if refresh(handle, q, *refresh_arguments) != REFRESHED:
                return k  # the Python loop's period raises the typed error
            refreshed_at[0] = now
        _save(state, backup)
        sense(motor_angle, encoder_zero, counts_per_rad, theta_at_zero, resolution, counts, theta, counts_out[k])
        ok = law_tick(law, theta, reference[k], reference_rate[k], reference_acceleration[k], command)
        for i in range(5):
            if not np.isfinite(command[i]):
                ok = False
        if ok:
            record_state(
                k, q, v, axes, motor_angle, motor_speed, tendon, stop_torque, command, theta_out, dtheta_out,
                motor_out, speed_out, tendon_out, stop_out, command_out,
            )  # fmt: skip
            if k % tip_every == 0:
                tip_t[k // tip_every] = t[k]
                needle_tip(handle, q, placements, parent, frame, tip_out[k // tip_every])
            derating = amplify(
                pending, constant, continuous, peak, budget, thermal, derated, period, applied_out[k], limited_out[k]
            )
            pending[:] = command
            torque[:] = applied_out[k]
            for _ in range(substeps):
                if not _substep(mech, keep):
                    ok = False
                    break
            ok = ok and within(q, passive_index, passive_low, passive_high)
            if ok and (now + 1) % check_every == 0:  # LoopKeeper.check's measurement
                forward_kinematics(closure, q)
                closed_at[:] = np.nan  # the closure's placements are no longer those of its G
                size = loop_residual(closure_placements, kinds, joints1, joints2, place1, place2, rows, residual)
                if size > figures[2]:
                    figures[2] = size
                ok = size <= tolerance
            began = limiting_began(limited_out[k], previous_limited)
            ok = ok and not began and not derating
        if not ok:
            _save(backup, state)
            return k
        progress[0] = k + 1
    return stop
