"""The compiled closure's per-state steps with Pinocchio called from inside the kernel.

Each is one numba call around the native shim (:mod:`obr_pin.closed_loop.native`) instead of
binding calls between kernel calls:

* :func:`closes`: ``computeJointJacobians(q)``, then :func:`~obr_pin.closed_loop._kernels.closure`;
* :func:`terms` (G formed at q already): ``crba(q)`` for M, v = G dtheta, then from the CRBA's
  placements, world Jacobian and centroidal map in one more pass (``native.crba_terms``) nle =
  C v + g, the joint velocities and accelerations at zero joint acceleration and g (the same as
  ``rnea(q, v, 0)`` and ``computeGeneralizedGravity(q)``, which a model with a joint not of one DOF
  takes instead), then :func:`~obr_pin.closed_loop._dynamics_kernels.dynamics_terms`;
* :func:`closed_terms`: ``crba(q)`` (its placements and world Jacobian serve the closure too),
  the closure kernel, then the rest of :func:`terms`: a state's dynamics in two traversals of
  the tree, where the binding form takes ``computeJointJacobians`` and ``computeAllTerms``.

The same quantities as the binding form's ``computeAllTerms`` (``tests/test_native.py`` compares
them). ``head`` is :attr:`~obr_pin.closed_loop.CompiledClosure.fused_terms`'s tuple: the dynamics
kernel's leading arrays (placements, velocities, accelerations, the layout, passive, the QR, gamma,
G, bias, M, nle, g: the NativeModel's views, nle its ``tau``).

numba's cache keys a kernel on its own file only: these kernels call kernels of other modules, so
after editing one of those, touch this file (or remove its ``__pycache__``) during development; an
install writes every file anew.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
import numpy.typing as npt

from obr_pin.closed_loop import native
from obr_pin.closed_loop._dynamics_kernels import dynamics_terms
from obr_pin.closed_loop._kernels import CLOSED, closure, matvec

__all__ = ["OVERFLOW", "closed_terms", "closes", "terms"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

#: Status of :func:`closed_terms` when the loops closed but the dynamics overflow float64.
OVERFLOW = 10


@_jit
def closes(
    handle: int,
    q: FloatArray,
    placements: FloatArray,
    jacobian: FloatArray,
    masks: FloatArray,
    kinds: IntArray,
    joints1: IntArray,
    joints2: IntArray,
    place1: FloatArray,
    place2: FloatArray,
    rows: IntArray,
    actuated: IntArray,
    passive: IntArray,
    tolerance: float,
    singular_tolerance: float,
    residual_out: FloatArray,
    constraint_jacobian: FloatArray,
    factored: FloatArray,
    tau: FloatArray,
    basis: FloatArray,
    step: FloatArray,
) -> tuple[int, float, float]:
    """``computeJointJacobians(q)`` on the shim's model, then :func:`closure` (its status, largest
    residual and rank ratio)."""
    native.joint_jacobians(handle, q)
    return closure(
        placements, jacobian, masks, kinds, joints1, joints2, place1, place2, rows, actuated, passive,
        tolerance, singular_tolerance, residual_out, constraint_jacobian, factored, tau, basis, step,
    )  # fmt: skip


@_jit
def _after_mass(
    handle: int,
    q: FloatArray,
    dtheta: FloatArray,
    ddtheta: FloatArray,
    with_acceleration: bool,
    with_gravity: bool,
    velocity: FloatArray,
    head: tuple[Any, ...],
    mass_out: FloatArray,
    h_out: FloatArray,
    g_out: FloatArray,
    torque_out: FloatArray,
) -> bool:
    """With M and G at q: v = G dtheta, the velocity terms (RNEA at zero acceleration), the gravity
    (``with_gravity``; else ``g_out`` is not touched), the projected dynamics."""
    matvec(head[13], dtheta, velocity)
    if not native.crba_terms(handle, velocity, with_gravity):  # (one pass from the CRBA's quantities)
        native.velocity_terms(handle, q, velocity)
        if with_gravity:
            native.gravity(handle, q)
    return dynamics_terms(*head, ddtheta, with_acceleration, with_gravity, mass_out, h_out, g_out, torque_out)  # type: ignore[call-arg]


@_jit
def terms(
    handle: int,
    q: FloatArray,
    dtheta: FloatArray,
    ddtheta: FloatArray,
    with_acceleration: bool,
    velocity: FloatArray,
    head: tuple[Any, ...],
    mass_out: FloatArray,
    h_out: FloatArray,
    g_out: FloatArray,
    torque_out: FloatArray,
) -> bool:
    """M_a, h_a, g_a (and tau_a with ``with_acceleration``) at q, whose G the buffers hold;
    whether the results are finite."""
    native.crba(handle, q)
    return _after_mass(handle, q, dtheta, ddtheta, with_acceleration, True, velocity, head,
                       mass_out, h_out, g_out, torque_out)  # fmt: skip


@_jit
def closed_terms(
    q: FloatArray,
    closure_arguments: tuple[Any, ...],
    dtheta: FloatArray,
    ddtheta: FloatArray,
    with_acceleration: bool,
    with_gravity: bool,
    velocity: FloatArray,
    head: tuple[Any, ...],
    mass_out: FloatArray,
    h_out: FloatArray,
    g_out: FloatArray,
    torque_out: FloatArray,
) -> int:
    """The loops' closure at q (G formed, ``closed_at`` set) and the dynamics there, from one CRBA
    (g_a only ``with_gravity``): CLOSED, a :func:`closure` status where it did not close (nothing
    else done, ``closed_at`` NaN), or OVERFLOW. ``closure_arguments``:
    :attr:`~obr_pin.closed_loop.CompiledClosure.fused_closure`."""
    handle = closure_arguments[0]
    closed_at = closure_arguments[-1]
    native.crba(handle, q)
    status, _, _ = closure(*closure_arguments[1:-1])
    if status != CLOSED:
        closed_at[:] = np.nan
        return status
    closed_at[:] = q
    if not _after_mass(handle, q, dtheta, ddtheta, with_acceleration, with_gravity, velocity, head,
                       mass_out, h_out, g_out, torque_out):  # fmt: skip
        return OVERFLOW
    return CLOSED
