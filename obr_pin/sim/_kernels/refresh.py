"""The loop keeper's refresh in one compiled call (native shim): the pseudo-inverses of the passive
constraint blocks at a closed state, as :meth:`obr_pin.sim.closure.LoopKeeper.refresh` computes them.

:func:`refresh` checks the loops at q on the keeper's compiled closure (``computeJointJacobians``
and the closure kernel, as ``CompiledClosure.polish(q, max_steps=0)``), forms the position
pseudo-inverse of the passive block of the residual Jacobian, reads the constraint Jacobian of the
last dynamics call (``getConstraintsJacobian`` on the shim, LOCAL frames) and forms the velocity
pseudo-inverse from its passive block: the arithmetic of
:func:`obr_pin.closed_loop.model.full_column_rank_pinv` (Householder QR, R^-1 Q^T), so the keeper's
Python path and the compiled segments (:mod:`obr_pin.sim._kernels.segment`) get the same bits. A
state the refresh cannot take (a residual not finite, a passive block that loses rank) is reported,
not raised: the caller's Python path then raises its typed error with its message.

numba caches a kernel keyed on its own file only: after editing a kernel this one calls, touch this
file (an install writes every file anew).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from obr_pin.closed_loop import _kernels as closure_kernels
from obr_pin.closed_loop._linalg import householder_qr, qr_pseudo_inverse
from obr_pin.closed_loop._native_kernels import closes
from obr_pin.closed_loop.native import constraints_jacobian
from obr_pin.sim._kernels._jit import jit as _jit

__all__ = ["REFRESHED", "passive_pseudo_inverse", "refresh"]

#: :func:`refresh`'s status when both pseudo-inverses were formed (else a closure status: NOT_FINITE,
#: SINGULAR).
REFRESHED = 0


@_jit
def passive_pseudo_inverse(
    jacobian: np.ndarray, passive: np.ndarray, tolerance: float, factored: np.ndarray, tau: np.ndarray,
    out: np.ndarray,
) -> bool:  # fmt: skip
    """out (n_p, m) = pinv(J[:, passive]) of a (m, n) Jacobian by Householder QR of the block (into
    the work arrays ``factored`` (m, n_p), ``tau`` (n_p,)); False (``out`` untouched) where the
    rank ratio min |R_ii| / max |R_ii| is below ``tolerance`` (or NaN)."""
    for i in range(jacobian.shape[0]):
        for j in range(passive.shape[0]):
            factored[i, j] = jacobian[i, passive[j]]
    if not householder_qr(factored, tau) >= tolerance:
        return False
    qr_pseudo_inverse(factored, tau, out)
    return True


@_jit
def refresh(
    handle: int, q: np.ndarray, closure: Any, residual_jacobian: np.ndarray, passive: np.ndarray,
    singular_tolerance: float, factored: np.ndarray, tau: np.ndarray, position_pinv: np.ndarray,
    local_jacobian: np.ndarray, velocity_pinv: np.ndarray,
) -> int:  # fmt: skip
    """Both pseudo-inverses at ``q`` (nq,), unchanged (see the module docstring): REFRESHED, or the
    closure's NOT_FINITE or SINGULAR (the pseudo-inverses may then be partly written, and
    ``closed_at`` too where the closure itself passed). ``handle``: the plant's shim model (its
    last dynamics call's constraint Jacobian lands in ``local_jacobian``); ``closure``: the keeper's
    :attr:`~obr_pin.closed_loop.CompiledClosure.fused_closure`, whose residual Jacobian buffer is
    ``residual_jacobian``."""
    status, _, _ = closes(closure[0], q, *closure[1:-1])
    if status == closure_kernels.NOT_FINITE or status == closure_kernels.SINGULAR:
        return status
    closed_at = closure[-1]
    if status == closure_kernels.CLOSED:
        closed_at[:] = q
    else:  # above the keeper's tolerance: G not formed (polish with max_steps=0)
        closed_at[:] = np.nan
    if not passive_pseudo_inverse(residual_jacobian, passive, singular_tolerance, factored, tau, position_pinv):
        return closure_kernels.SINGULAR
    constraints_jacobian(handle)
    if not passive_pseudo_inverse(local_jacobian, passive, singular_tolerance, factored, tau, velocity_pinv):
        return closure_kernels.SINGULAR
    return REFRESHED
