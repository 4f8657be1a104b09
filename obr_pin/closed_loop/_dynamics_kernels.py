"""Compiled actuated-coordinate dynamics around Pinocchio's ``computeAllTerms`` (no BLAS).

After :func:`obr_pin.closed_loop._kernels.closure` formed G and the QR of the passive constraint
block at q, and ``computeAllTerms(q, G dtheta)`` left M, nle, g and the joint velocities and
accelerations at zero joint acceleration: gamma = (dJ/dt) v, the bias (dG/dt) dtheta = [0; -J_p^+
gamma] (analytic), and M_a = G^T M G, h_a = G^T (nle + M bias), g_a = G^T g, tau_a = M_a ddtheta +
h_a. Rows and layout as in :mod:`obr_pin.closed_loop._kernels`.
"""

from __future__ import annotations

import numba
import numpy as np
import numpy.typing as npt

from obr_pin.closed_loop._kernels import _frame, all_finite
from obr_pin.closed_loop._linalg import qr_least_squares

__all__ = ["accelerations", "dynamics_terms", "project_dynamics"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def accelerations(
    placements: FloatArray,
    velocities: FloatArray,
    accelerations_local: FloatArray,
    kinds: IntArray,
    joints1: IntArray,
    joints2: IntArray,
    place1: FloatArray,
    place2: FloatArray,
    rows: IntArray,
    passive: IntArray,
    factored: FloatArray,
    tau: FloatArray,
    gamma: FloatArray,
    bias: FloatArray,
) -> None:
    """gamma (m,) = (dJ/dt) v at zero joint acceleration from the joint velocities and accelerations
    (Pinocchio's local ones, after ``forwardKinematics(q, v, 0)`` or ``computeAllTerms(q, v)``),
    and the bias (dG/dt) dtheta (nv,) = [0; -J_p^+ gamma] with the QR that :func:`closure` left.

    Point rows: classical accelerations of the two points (world); weld rows: ``Ad(oM1^-1)`` of the
    difference of the two joints' spatial accelerations in the world (the time derivative of the
    Jacobian rows of :func:`closure`, since J v = 0).
    """
    r1, r2 = np.empty((3, 3)), np.empty((3, 3))
    p1, p2 = np.empty(3), np.empty(3)
    first, second = np.empty(6), np.empty(6)
    for c in range(kinds.shape[0]):
        _frame(placements, joints1[c], place1[c], r1, p1)
        _frame(placements, joints2[c], place2[c], r2, p2)
        row = rows[c]
        if kinds[c] == 0:
            _point_acceleration(placements, velocities, accelerations_local, joints1[c], place1[c], first)
            _point_acceleration(placements, velocities, accelerations_local, joints2[c], place2[c], second)
            for i in range(3):
                gamma[row + i] = second[i] - first[i]
        else:
            _world_acceleration(placements, accelerations_local, joints1[c], first)
            _world_acceleration(placements, accelerations_local, joints2[c], second)
            w0, w1, w2 = second[3] - first[3], second[4] - first[4], second[5] - first[5]
            v0 = second[0] - first[0] - (p1[1] * w2 - p1[2] * w1)
            v1 = second[1] - first[1] - (p1[2] * w0 - p1[0] * w2)
            v2 = second[2] - first[2] - (p1[0] * w1 - p1[1] * w0)
            for i in range(3):
                gamma[row + i] = r1[0, i] * v0 + r1[1, i] * v1 + r1[2, i] * v2
                gamma[row + 3 + i] = r1[0, i] * w0 + r1[1, i] * w1 + r1[2, i] * w2
    m = gamma.shape[0]
    work = np.empty((m, 1))
    for i in range(m):
        work[i, 0] = -gamma[i]
    qr_least_squares(factored, tau, work)
    for k in range(bias.shape[0]):
        bias[k] = 0.0
    for j in range(passive.shape[0]):
        bias[passive[j]] = work[j, 0]


@_jit
def _point_acceleration(
    placements: FloatArray, velocities: FloatArray, accel: FloatArray, joint: int, place: FloatArray, out: FloatArray
) -> None:
    """Classical acceleration (world) of the point at ``place``'s origin on ``joint`` into out[:3]."""
    v, a, row = velocities[joint], accel[joint], placements[joint]
    r0, r1, r2 = place[9], place[10], place[11]
    # point velocity and spatial acceleration in the joint frame
    vp0 = v[0] + v[4] * r2 - v[5] * r1
    vp1 = v[1] + v[5] * r0 - v[3] * r2
    vp2 = v[2] + v[3] * r1 - v[4] * r0
    c0 = a[0] + a[4] * r2 - a[5] * r1 + v[4] * vp2 - v[5] * vp1
    c1 = a[1] + a[5] * r0 - a[3] * r2 + v[5] * vp0 - v[3] * vp2
    c2 = a[2] + a[3] * r1 - a[4] * r0 + v[3] * vp1 - v[4] * vp0
    for i in range(3):
        out[i] = row[i] * c0 + row[3 + i] * c1 + row[6 + i] * c2


@_jit
def _world_acceleration(placements: FloatArray, accel: FloatArray, joint: int, out: FloatArray) -> None:
    """The joint's spatial acceleration in world coordinates (at the world origin) into out (6,)."""
    a, row = accel[joint], placements[joint]
    for i in range(3):
        out[3 + i] = row[i] * a[3] + row[3 + i] * a[4] + row[6 + i] * a[5]
        out[i] = row[i] * a[0] + row[3 + i] * a[1] + row[6 + i] * a[2]
    t0, t1, t2 = row[9], row[10], row[11]
    w0, w1, w2 = out[3], out[4], out[5]
    out[0] += t1 * w2 - t2 * w1
    out[1] += t2 * w0 - t0 * w2
    out[2] += t0 * w1 - t1 * w0


@_jit
def dynamics_terms(
    placements: FloatArray,
    velocities: FloatArray,
    accelerations_local: FloatArray,
    kinds: IntArray,
    joints1: IntArray,
    joints2: IntArray,
    place1: FloatArray,
    place2: FloatArray,
    rows: IntArray,
    passive: IntArray,
    factored: FloatArray,
    tau: FloatArray,
    gamma: FloatArray,
    basis: FloatArray,
    bias: FloatArray,
    mass: FloatArray,
    nonlinear: FloatArray,
    gravity: FloatArray,
    ddtheta: FloatArray,
    with_acceleration: bool,
    with_gravity: bool,
    mass_out: FloatArray,
    nonlinear_out: FloatArray,
    gravity_out: FloatArray,
    torque_out: FloatArray,
) -> bool:
    """:func:`accelerations` then :func:`project_dynamics` in one call; returns whether every
    output is finite (finite but huge speeds can overflow float64)."""
    accelerations(
        placements, velocities, accelerations_local, kinds, joints1, joints2, place1, place2, rows, passive,
        factored, tau, gamma, bias,
    )  # fmt: skip
    project_dynamics(
        basis, bias, mass, nonlinear, gravity, ddtheta, with_acceleration, with_gravity, mass_out, nonlinear_out,
        gravity_out, torque_out,
    )  # fmt: skip
    finite = all_finite(mass_out) and all_finite(nonlinear_out) and (not with_gravity or all_finite(gravity_out))
    return finite and (not with_acceleration or all_finite(torque_out))


@_jit
def project_dynamics(
    basis: FloatArray,
    bias: FloatArray,
    mass: FloatArray,
    nonlinear: FloatArray,
    gravity: FloatArray,
    ddtheta: FloatArray,
    with_acceleration: bool,
    with_gravity: bool,
    mass_out: FloatArray,
    nonlinear_out: FloatArray,
    gravity_out: FloatArray,
    torque_out: FloatArray,
) -> None:
    """M_a = G^T M G, h_a = G^T (nle + M bias), ``with_gravity`` g_a = G^T g (else ``gravity_out``
    and ``gravity`` are not touched) and, ``with_acceleration``, the torque tau_a = M_a ddtheta +
    h_a (= G^T rnea(q, v, G ddtheta + bias)). M is read from its upper triangle (Pinocchio's CRBA
    fills only that); M_a is exactly symmetric."""
    nv, na = basis.shape
    mg = np.empty((nv, na))
    for i in range(nv):
        for a in range(na):
            total = 0.0
            for k in range(nv):
                entry = mass[i, k] if i <= k else mass[k, i]
                total += entry * basis[k, a]
            mg[i, a] = total
    for a in range(na):
        for b in range(a, na):
            total = 0.0
            for i in range(nv):
                total += basis[i, a] * mg[i, b]
            mass_out[a, b] = total
            mass_out[b, a] = total
    full = np.empty(nv)
    for i in range(nv):
        total = nonlinear[i]
        for k in range(nv):
            entry = mass[i, k] if i <= k else mass[k, i]
            total += entry * bias[k]
        full[i] = total
    for a in range(na):
        h = 0.0
        for i in range(nv):
            h += basis[i, a] * full[i]
        nonlinear_out[a] = h
    if with_gravity:
        for a in range(na):
            g = 0.0
            for i in range(nv):
                g += basis[i, a] * gravity[i]
            gravity_out[a] = g
    if with_acceleration:
        for a in range(na):
            total = nonlinear_out[a]
            for b in range(na):
                total += mass_out[a, b] * ddtheta[b]
            torque_out[a] = total
