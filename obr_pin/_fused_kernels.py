"""OBR's completion and dynamics per state in one compiled call (with the native shim).

Where the native shim is built (:mod:`obr_pin.closed_loop.native`), the usual path of
:meth:`obr_pin.completion.Completion.close_fast` (the closed-form seed, one
``computeJointJacobians``, the closure kernel that finds the loops closed and forms G, the passive
limits) and of :meth:`obr_pin.Robot.dynamics_batch` (the seed, ``crba``, the closure kernel,
G dtheta, the velocity terms and the generalized gravity from the CRBA's quantities
(``native.crba_terms``) and the projected dynamics, state after state) run without returning to
Python. Every state the usual
path does not take (a singular or limit verdict, a Newton step, a passive limit, an overflow) is
handed back to the caller, whose Python path decides it as before and raises its typed errors; so
the numbers and the errors are those of the per-call route (``tests/test_native.py``).

Argument groups (tuples the callers bind once): ``seed_head``/``seed_tail`` as
:func:`obr_pin._completion_kernels.seed` takes them, ``closure`` the compiled closure's
(:attr:`obr_pin.closed_loop.CompiledClosure.fused_closure`), ``passive`` = (slide index or -1,
needle length [m], gimbal indices, gimbal lower, upper [rad]).

numba's cache keys a kernel on its own file only: these kernels call kernels of other modules, so
after editing one of those, touch this file (or remove its ``__pycache__``) during development; an
install writes every file anew.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
import numpy.typing as npt

from obr_pin import _completion_kernels as ck
from obr_pin.closed_loop import _kernels as kernels
from obr_pin.closed_loop import _native_kernels as native_kernels
from obr_pin.closed_loop import native
from obr_pin.limits import first_range_violation

__all__ = ["close_fast", "complete_fast", "dynamics_batch", "place_fast", "state_terms"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _passive_within(
    q: FloatArray,
    check_limits: bool,
    slide_index: int,
    needle_length: float,
    v_gimbals: IntArray,
    gimbal_lower: FloatArray,
    gimbal_upper: FloatArray,
) -> bool:
    """The checks of ``Completion.check_passive``: the needle engaged, the gimbals within travel."""
    if slide_index >= 0 and not 0.0 <= q[slide_index] <= needle_length:
        return False
    if check_limits and v_gimbals.shape[0] > 0:
        angles = np.empty(v_gimbals.shape[0])
        for i in range(v_gimbals.shape[0]):
            angles[i] = q[v_gimbals[i]]
        if first_range_violation(angles, gimbal_lower, gimbal_upper) >= 0:
            return False
    return True


@_jit
def _seeded(
    theta: FloatArray,
    check_limits: bool,
    neutral: FloatArray,
    q: FloatArray,
    seed_head: tuple[Any, ...],
    seed_tail: tuple[Any, ...],
) -> bool:
    """The closed-form seed of ``theta`` into ``q``: whether it gave a finite configuration."""
    q[:] = neutral
    status, _ = ck.seed(theta, *seed_head, check_limits, *seed_tail, q)  # type: ignore[call-arg]
    return status == ck.OK and kernels.all_finite(q)


@_jit
def close_fast(
    theta: FloatArray,
    check_limits: bool,
    neutral: FloatArray,
    q: FloatArray,
    seed_head: tuple[Any, ...],
    seed_tail: tuple[Any, ...],
    closure: tuple[Any, ...],
    passive: tuple[Any, ...],
) -> bool:
    """The closed q at ``theta`` into ``q`` with G formed, on the usual path: True, or False where
    the caller's Python path must decide (``closed_at`` in ``closure`` then holds NaN)."""
    closed_at = closure[-1]
    closed_at[:] = np.nan
    if not _seeded(theta, check_limits, neutral, q, seed_head, seed_tail):
        return False
    status, _, _ = native_kernels.closes(closure[0], q, *closure[1:-1])
    if status != kernels.CLOSED or not _passive_within(q, check_limits, *passive):
        return False
    closed_at[:] = q
    return True


@_jit
def place_fast(
    theta: FloatArray,
    check_limits: bool,
    neutral: FloatArray,
    q: FloatArray,
    seed_head: tuple[Any, ...],
    seed_tail: tuple[Any, ...],
    handle: int,
    closed_at: FloatArray,
    tolerance: float,
    after_head: tuple[Any, ...],
    after_limits: tuple[Any, ...],
    after_frames: tuple[Any, ...],
) -> bool:
    """The closed q at ``theta`` into ``q`` with the reported frames placed, on the usual path of
    ``Completion.close`` without G: the seed, ``forwardKinematics`` on the shim's model (``handle``,
    the compiled closure's; its ``closed_at`` is set to NaN: G is not formed) and
    :func:`obr_pin._completion_kernels.after_forward` finding the loops closed to ``tolerance`` and
    the passive joints within range. False where the caller's Python path must decide.
    ``after_*``: after_forward's arguments before q, between q and ``check_limits``, after it.
    (:func:`complete_fast` without its closure tuple: a call from Python unboxes every array it
    is passed, so fewer arguments make a cheaper call.)"""
    closed_at[:] = np.nan
    if not _seeded(theta, check_limits, neutral, q, seed_head, seed_tail):
        return False
    native.forward_kinematics(handle, q)
    largest, code, _ = ck.after_forward(*after_head, q, *after_limits, check_limits, *after_frames)  # type: ignore[call-arg]
    return largest <= tolerance and code == 0


@_jit
def complete_fast(
    theta: FloatArray,
    check_limits: bool,
    neutral: FloatArray,
    q: FloatArray,
    seed_head: tuple[Any, ...],
    seed_tail: tuple[Any, ...],
    closure: tuple[Any, ...],
    tolerance: float,
    after_head: tuple[Any, ...],
    after_limits: tuple[Any, ...],
    after_frames: tuple[Any, ...],
) -> bool:
    """:func:`place_fast` with G formed: ``computeJointJacobians`` instead of
    ``forwardKinematics``, whose Jacobian then serves the closure kernel that forms G (the needle
    Jacobian's completion). ``closure``: as :func:`close_fast`'s."""
    handle, closed_at = closure[0], closure[-1]
    closed_at[:] = np.nan
    if not _seeded(theta, check_limits, neutral, q, seed_head, seed_tail):
        return False
    native.joint_jacobians(handle, q)
    largest, code, _ = ck.after_forward(*after_head, q, *after_limits, check_limits, *after_frames)  # type: ignore[call-arg]
    if not (largest <= tolerance and code == 0):
        return False
    status, _, _ = kernels.closure(*closure[1:-1])
    if status != kernels.CLOSED:
        return False
    closed_at[:] = q
    return True


@_jit
def state_terms(
    theta: FloatArray,
    dtheta: FloatArray,
    ddtheta: FloatArray,
    with_acceleration: bool,
    with_gravity: bool,
    check_limits: bool,
    neutral: FloatArray,
    q: FloatArray,
    seed_head: tuple[Any, ...],
    seed_tail: tuple[Any, ...],
    closure: tuple[Any, ...],
    passive: tuple[Any, ...],
    terms: tuple[Any, ...],
    mass_out: FloatArray,
    h_out: FloatArray,
    g_out: FloatArray,
    torque_out: FloatArray,
) -> bool:
    """The closed q at ``theta`` into ``q`` and M_a, h_a, g_a (g_a only ``with_gravity``, else
    ``g_out`` is not touched; tau_a with ``with_acceleration``) of one state on the usual path: True,
    or False where the caller's Python path must decide.
    ``terms``: :attr:`~obr_pin.closed_loop.CompiledClosure.fused_terms`."""
    if not _seeded(theta, check_limits, neutral, q, seed_head, seed_tail):
        closure[-1][:] = np.nan
        return False
    status = native_kernels.closed_terms(
        q, closure, dtheta, ddtheta, with_acceleration, with_gravity, terms[1], terms[0], mass_out, h_out, g_out,
        torque_out,
    )  # fmt: skip
    return status == kernels.CLOSED and _passive_within(q, check_limits, *passive)


@_jit
def dynamics_batch(
    thetas: FloatArray,
    dthetas: FloatArray,
    start: int,
    check_limits: bool,
    neutral: FloatArray,
    q: FloatArray,
    seed_head: tuple[Any, ...],
    seed_tail: tuple[Any, ...],
    closure: tuple[Any, ...],
    passive: tuple[Any, ...],
    terms: tuple[Any, ...],
    mass_out: FloatArray,
    h_out: FloatArray,
    g_out: FloatArray,
) -> int:
    """:func:`state_terms` for the states ``start``, ``start + 1``, ... into rows of the outputs,
    until one leaves the usual path: returns its index, or N when all are done."""
    no_acceleration, torque = terms[2], terms[3]
    for i in range(start, thetas.shape[0]):
        if not state_terms(
            thetas[i], dthetas[i], no_acceleration, False, True, check_limits, neutral, q, seed_head, seed_tail,
            closure, passive, terms, mass_out[i], h_out[i], g_out[i], torque,
        ):  # fmt: skip
            return i
    return thetas.shape[0]
