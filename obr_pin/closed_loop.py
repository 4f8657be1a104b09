"""Closed kinematic chains on Pinocchio: a cut tree plus loop-closure constraints.

Generic machinery for any Pinocchio model whose loops were cut into a tree and are closed by
``pin.RigidConstraintModel`` s (``CONTACT_3D``: two points coincide; ``CONTACT_6D``: two frames
coincide), with a chosen set of actuated joints. Nothing here knows about OBR.

Conventions (v-space is Pinocchio's tangent space, of size ``model.nv``):

* constraint residual ``r(q)``: for a 3D constraint the world-frame vector from point 1 to point 2
  [m]; for a 6D constraint ``log6(oM1^-1 oM2)`` [m, rad]. The loop is closed when ``r = 0``.
* constraint Jacobian ``J = dr/dq`` (derivative along ``pin.integrate``), exact, not only at closure.
* actuated basis ``G`` (nv x na) spans the velocities that keep the loops closed, normalised so that
  its actuated rows are the identity: ``v = G dtheta``.

The model gets an operational frame at each constraint placement that has none (frames made by
:func:`constraint_from_frames` are reused); create ``pin.Data`` after building a ClosedLoopModel.

A planar loop closed by a 3D constraint has a residual row that vanishes identically; every solver
here uses least squares that tolerate such rank deficiency.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.linalg import lapack

from obr_pin.errors import ConvergenceError, InputError, ModelError, SingularityError

__all__ = [
    "ActuatedState",
    "ClosedLoopModel",
    "ClosureBasis",
    "FrameAxisTask",
    "FramePositionTask",
    "Task",
    "constraint_from_frames",
]

FloatArray = npt.NDArray[np.float64]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_LOCAL = pin.ReferenceFrame.LOCAL


def constraint_from_frames(
    model: pin.Model, frame_a: str, frame_b: str, contact_type: pin.ContactType, *, name: str | None = None
) -> pin.RigidConstraintModel:
    """A loop-closure constraint that makes model frames ``frame_a`` and ``frame_b`` coincide.

    Args:
        model: the cut-tree model holding both frames.
        frame_a, frame_b: names of the cut frame pair.
        contact_type: ``pin.ContactType.CONTACT_3D`` (origins coincide: a cut revolute or
            spherical joint) or ``CONTACT_6D`` (frames coincide: a cut weld).
        name: constraint name (default ``"<frame_a>~<frame_b>"``).

    Raises:
        ModelError: a frame is missing.
    """
    ids = []
    for frame in (frame_a, frame_b):
        if not model.existFrame(frame):
            raise ModelError(f"model {model.name!r} has no frame {frame!r} to close a loop with")
        ids.append(model.getFrameId(frame))
    fa, fb = (model.frames[i] for i in ids)
    constraint = pin.RigidConstraintModel(
        contact_type, model, fa.parentJoint, fa.placement, fb.parentJoint, fb.placement, _LOCAL
    )
    constraint.name = name or f"{frame_a}~{frame_b}"
    return constraint


class Task(Protocol):
    """An IK task: a residual that is zero when the task is met, and its Jacobian."""

    def residual_and_jacobian(self, model: pin.Model, data: pin.Data) -> tuple[FloatArray, FloatArray]:
        """Residual (m,) and Jacobian (m, nv); kinematics and joint Jacobians are up to date."""
        ...


@dataclass(frozen=True)
class FramePositionTask:
    """Put the origin of frame ``frame_id`` at ``target`` (world) [m]; 3 rows."""

    frame_id: int
    target: FloatArray

    def residual_and_jacobian(self, model: pin.Model, data: pin.Data) -> tuple[FloatArray, FloatArray]:
        """Residual: frame origin minus target [m]; Jacobian: its world-aligned linear Jacobian."""
        placement = pin.updateFramePlacement(model, data, self.frame_id)
        jacobian = pin.getFrameJacobian(model, data, self.frame_id, _LWA)[:3]
        return placement.translation - self.target, jacobian


@dataclass(frozen=True)
class FrameAxisTask:
    """Point the local axis ``axis`` of frame ``frame_id`` along the unit ``target`` (world); 2 rows.

    The residual is the axis's component orthogonal to the target, in a fixed basis of that plane;
    it vanishes for the target and for its opposite, so a solution is checked for ``axis . target > 0``.
    """

    frame_id: int
    axis: FloatArray
    target: FloatArray

    def residual_and_jacobian(self, model: pin.Model, data: pin.Data) -> tuple[FloatArray, FloatArray]:
        """Residual (2,) [-] and its Jacobian (2, nv)."""
        placement = pin.updateFramePlacement(model, data, self.frame_id)
        direction = placement.rotation @ self.axis
        basis = _orthonormal_complement(self.target)
        angular = pin.getFrameJacobian(model, data, self.frame_id, _LWA)[3:]
        # d(direction)/dt = omega x direction = -[direction]x omega
        return basis.T @ direction, -basis.T @ pin.skew(direction) @ angular


def _orthonormal_complement(unit: FloatArray) -> FloatArray:
    """Two orthonormal columns orthogonal to the unit vector ``unit`` (3, 2)."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(unit[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    first = np.cross(unit, helper)
    first /= np.linalg.norm(first)
    return np.column_stack([first, np.cross(unit, first)])


class ClosureBasis(NamedTuple):
    """The configuration-only part of the actuated coordinates at a closed ``q``.

    Attributes:
        basis: G (nv, na), ``v = G dtheta``.
        jacobian: the constraint Jacobian J (residual_size, nv).
        pseudo_inverse: pinv of J's passive columns (n_passive, residual_size).
    """

    basis: FloatArray
    jacobian: FloatArray
    pseudo_inverse: FloatArray


class ActuatedState(NamedTuple):
    """What the actuated-coordinate dynamics need at one closed state (see :meth:`ClosedLoopModel.actuated_state`).

    Attributes:
        basis: G (nv, na), ``v = G dtheta``.
        velocity: v (nv,) [rad/s or m/s].
        bias: (dG/dt) dtheta (nv,): the joint acceleration when ddtheta = 0.
        jacobian: the constraint Jacobian J (residual_size, nv).
        pseudo_inverse: pinv of J's passive columns (n_passive, residual_size).
    """

    basis: FloatArray
    velocity: FloatArray
    bias: FloatArray
    jacobian: FloatArray
    pseudo_inverse: FloatArray


class ClosedLoopModel:
    """A cut-tree Pinocchio model, its loop constraints and its actuated velocity indices.

    Args:
        model: the cut-tree model.
        constraints: the loop closures (3D or 6D ``pin.RigidConstraintModel``).
        actuated: indices in v-space of the actuated joints, in the order of the actuated
            coordinates.
        singular_tolerance: the passive constraint block counts as rank deficient (a singular
            configuration) when its smallest singular value is below this fraction of its largest.
    """

    def __init__(
        self,
        model: pin.Model,
        constraints: Sequence[pin.RigidConstraintModel],
        actuated: npt.ArrayLike,
        *,
        singular_tolerance: float = 1e-10,
    ) -> None:
        self.model = model
        self.constraints = list(constraints)
        for c in self.constraints:
            if c.type not in (pin.ContactType.CONTACT_3D, pin.ContactType.CONTACT_6D):
                raise ModelError(f"constraint {c.name!r} is neither CONTACT_3D nor CONTACT_6D")
        self.actuated = np.asarray(actuated, dtype=int)
        if len(set(self.actuated.tolist())) != len(self.actuated) or np.any(self.actuated >= model.nv):
            raise ModelError(f"actuated indices {self.actuated.tolist()} are not distinct v-indices of the model")
        mask = np.ones(model.nv, dtype=bool)
        mask[self.actuated] = False
        self.passive = np.flatnonzero(mask)
        self.singular_tolerance = singular_tolerance
        self._residual_size = sum(3 if c.type == pin.ContactType.CONTACT_3D else 6 for c in self.constraints)
        # (is_point, frame1, frame2): model frames at the two constraint placements, so that one
        # framesForwardKinematics call places them all (Boost.Python SE3 arithmetic costs ~1 us a call)
        self._pairs = [
            (
                c.type == pin.ContactType.CONTACT_3D,
                _frame_at(model, c.joint1_id, c.joint1_placement, f"{c.name}_1"),
                _frame_at(model, c.joint2_id, c.joint2_placement, f"{c.name}_2"),
            )
            for c in self.constraints
        ]
        self.data = model.createData()
        self._dynamics: tuple[pin.Data, pin.StdVec_RigidConstraintModel, pin.StdVec_RigidConstraintData] | None = None

    @property
    def residual_size(self) -> int:
        """Number of residual rows (3 per point constraint, 6 per weld)."""
        return self._residual_size

    # ------------------------------------------------------------------ residual and Jacobian
    def residual(self, q: FloatArray) -> FloatArray:
        """Loop-closure residual at ``q`` (runs forward kinematics on ``self.data``)."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self._residual_from_kinematics()

    def residual_and_jacobian(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Residual and its exact Jacobian ``dr/dq`` (residual_size, nv) at ``q``."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return self._residual_from_kinematics(), self._jacobian_from_kinematics()

    def _residual_from_kinematics(self) -> FloatArray:
        residual = np.empty(self.residual_size)
        oMf = self.data.oMf
        row = 0
        for is_point, frame1, frame2 in self._pairs:
            if is_point:
                residual[row : row + 3] = oMf[frame2].translation - oMf[frame1].translation
                row += 3
            else:
                residual[row : row + 6] = pin.log6(oMf[frame1].actInv(oMf[frame2])).vector
                row += 6
        return residual

    def _jacobian_from_kinematics(self) -> FloatArray:
        blocks = []
        model, data = self.model, self.data
        for is_point, frame1, frame2 in self._pairs:
            if is_point:
                j1 = pin.getFrameJacobian(model, data, frame1, _LWA)[:3]
                j2 = pin.getFrameJacobian(model, data, frame2, _LWA)[:3]
                blocks.append(j2 - j1)
            else:
                m12 = data.oMf[frame1].actInv(data.oMf[frame2])
                j1 = pin.getFrameJacobian(model, data, frame1, _LOCAL)
                j2 = pin.getFrameJacobian(model, data, frame2, _LOCAL)
                # body twist of m12 = nu2 - Ad(m12^-1) nu1; d log6(m12) = Jlog6(m12) * that twist
                blocks.append(pin.Jlog6(m12) @ (j2 - m12.inverse().action @ j1))
        return np.vstack(blocks) if blocks else np.zeros((0, self.model.nv))

    # ------------------------------------------------------------------ projection
    def project(
        self,
        q: FloatArray,
        *,
        fixed: Sequence[int] | None = None,
        tol: float = 1e-12,
        max_iter: int = 30,
    ) -> FloatArray:
        """Close the loops by Gauss-Newton from ``q``, moving only the joints not in ``fixed``.

        Args:
            q: start configuration (nq,); its fixed coordinates are kept.
            fixed: v-indices held still (default: the actuated joints).
            tol: stop when the largest residual component is at most this [m or rad].
            max_iter: iteration budget.

        Returns:
            The closed configuration; ``self.data`` then holds its forward kinematics.

        Raises:
            ConvergenceError: the residual did not reach ``tol`` (the start is too far from the
                constraint manifold, or the fixed joints admit no closure).
        """
        free = self.passive if fixed is None else np.setdiff1d(np.arange(self.model.nv), np.asarray(fixed, dtype=int))
        q = np.array(q, dtype=float)
        residual = self.residual(q)
        error = _max_abs(residual)
        for _ in range(max_iter):
            if error <= tol:
                return q
            _, jacobian = self.residual_and_jacobian(q)
            step = np.zeros(self.model.nv)
            step[free] = -np.linalg.lstsq(jacobian[:, free], residual, rcond=None)[0]
            q, residual, error = self._line_search(q, step, error)
        if error <= tol:
            return q
        raise ConvergenceError(
            f"loop closure did not converge: residual {error:.3e} after {max_iter} iterations (tolerance {tol:.1e})"
        )

    def _line_search(self, q: FloatArray, step: FloatArray, error: float) -> tuple[FloatArray, FloatArray, float]:
        scale = 1.0
        for _ in range(8):
            trial = pin.integrate(self.model, q, scale * step)
            residual = self.residual(trial)
            trial_error = _max_abs(residual)
            if trial_error < error or scale < 1e-2:
                return trial, residual, trial_error
            scale *= 0.5
        return trial, residual, trial_error

    # ------------------------------------------------------------------ actuated coordinates
    def actuated_basis(self, q: FloatArray) -> FloatArray:
        """``G`` (nv, na) with ``v = G dtheta`` on the constraint manifold at ``q`` (closed).

        Raises:
            SingularityError: the passive joints are not determined by the actuated ones (the
                passive block of the constraint Jacobian loses rank).
        """
        return self.closure_basis(q).basis

    def closure_basis(self, q: FloatArray) -> ClosureBasis:
        """G, J and pinv(J_passive) at a closed ``q`` (reuse it for several states at the same q).

        Raises:
            SingularityError: as :meth:`actuated_basis`.
        """
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        jacobian = self._jacobian_from_kinematics()
        pseudo_inverse = _full_column_rank_pinv(jacobian[:, self.passive], self.singular_tolerance)
        basis = np.zeros((self.model.nv, self.actuated.size))
        basis[self.actuated] = np.eye(self.actuated.size)
        basis[self.passive] = -pseudo_inverse @ jacobian[:, self.actuated]
        return ClosureBasis(basis, jacobian, pseudo_inverse)

    def acceleration_bias(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """gamma = (dJ/dt) v: the residual's second derivative at zero joint acceleration.

        Valid on the manifold with a velocity that keeps it (``J v = 0``): then the residual's
        acceleration is ``J dv + gamma``. 3D rows: difference of the points' classical accelerations
        (world); 6D rows: ``a2 - Ad(M2^-1 M1) a1``, spatial accelerations in the frames' own axes.
        """
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        gamma = np.empty(self.residual_size)
        row = 0
        for is_point, frame1, frame2 in self._pairs:
            if is_point:
                a1 = pin.getFrameClassicalAcceleration(model, data, frame1, _LWA).linear
                a2 = pin.getFrameClassicalAcceleration(model, data, frame2, _LWA).linear
                gamma[row : row + 3] = a2 - a1
                row += 3
            else:
                m21 = data.oMf[frame2].actInv(data.oMf[frame1])
                a1 = pin.getFrameAcceleration(model, data, frame1, _LOCAL).vector
                a2 = pin.getFrameAcceleration(model, data, frame2, _LOCAL).vector
                gamma[row : row + 6] = a2 - m21.action @ a1
                row += 6
        return gamma

    def actuated_state(
        self, q: FloatArray, dtheta: FloatArray, *, closure: ClosureBasis | None = None
    ) -> ActuatedState:
        """G, the joint velocity v = G dtheta, and the bias acceleration (dG/dt) dtheta at closed ``q``.

        Args:
            q: closed configuration (nq,).
            dtheta: actuated velocities (na,).
            closure: :meth:`closure_basis` at ``q`` if already computed.

        Raises:
            SingularityError: as :meth:`actuated_basis`.
        """
        closure = closure if closure is not None else self.closure_basis(q)
        velocity = closure.basis @ np.asarray(dtheta, dtype=float)
        bias = np.zeros(self.model.nv)
        bias[self.passive] = -closure.pseudo_inverse @ self.acceleration_bias(q, velocity)
        return ActuatedState(closure.basis, velocity, bias, closure.jacobian, closure.pseudo_inverse)

    # ------------------------------------------------------------------ dynamics in actuated coordinates
    def mass_matrix(self, q: FloatArray, *, closure: ClosureBasis | None = None) -> FloatArray:
        """M_a = G^T M G (na, na) [kg m^2 or kg]: the closed chain's inertia in actuated coordinates."""
        basis = (closure if closure is not None else self.closure_basis(q)).basis
        reduced = basis.T @ self._joint_mass_matrix(q) @ basis
        return 0.5 * (reduced + reduced.T)  # exactly symmetric, not only to rounding

    def _joint_mass_matrix(self, q: FloatArray) -> FloatArray:
        # Pinocchio's Python crba returns the full symmetric matrix (a test pins that)
        return pin.crba(self.model, self.data, q)

    def gravity(self, q: FloatArray, *, closure: ClosureBasis | None = None) -> FloatArray:
        """g_a = G^T g(q) (na,): generalized gravity in actuated coordinates [N m or N]."""
        basis = (closure if closure is not None else self.closure_basis(q)).basis
        return basis.T @ pin.computeGeneralizedGravity(self.model, self.data, q)

    def nonlinear_effects(
        self, q: FloatArray, dtheta: FloatArray, *, closure: ClosureBasis | None = None
    ) -> FloatArray:
        """h_a = G^T (rnea(q, v, 0) + M (dG/dt) dtheta) (na,): Coriolis, centrifugal and gravity."""
        state = self.actuated_state(q, dtheta, closure=closure)
        return state.basis.T @ pin.rnea(self.model, self.data, q, state.velocity, state.bias)

    def inverse_dynamics(
        self, q: FloatArray, dtheta: FloatArray, ddtheta: FloatArray, *, closure: ClosureBasis | None = None
    ) -> FloatArray:
        """tau_a = G^T rnea(q, G dtheta, G ddtheta + (dG/dt) dtheta) (na,): actuated torques [N m or N].

        By virtual work, these torques on the actuated joints alone produce ``ddtheta``; the loop
        closures take the rest.
        """
        state = self.actuated_state(q, dtheta, closure=closure)
        acceleration = state.basis @ np.asarray(ddtheta, dtype=float) + state.bias
        return state.basis.T @ pin.rnea(self.model, self.data, q, state.velocity, acceleration)

    def coriolis_matrix(self, q: FloatArray, dtheta: FloatArray, *, closure: ClosureBasis | None = None) -> FloatArray:
        """C_a = G^T (C G + M dG/dt) (na, na), with C Pinocchio's Coriolis matrix.

        With it, ``dM_a/dt - 2 C_a`` is skew-symmetric and ``C_a dtheta + g_a = h_a``. dG/dt comes
        from ``J dG/dt = -(dJ/dt) G`` with ``(dJ/dt) w = H[v, w]`` (the residual's Hessian, symmetric
        in its two arguments) obtained by polarisation of the acceleration bias:
        ``H[v, w] = (gamma(v + w) - gamma(v - w)) / 4``.
        """
        state = self.actuated_state(q, dtheta, closure=closure)
        hessian_columns = []
        for column in state.basis.T:
            plus = self.acceleration_bias(q, state.velocity + column)
            minus = self.acceleration_bias(q, state.velocity - column)
            hessian_columns.append((plus - minus) / 4.0)
        basis_rate = np.zeros_like(state.basis)
        basis_rate[self.passive] = -state.pseudo_inverse @ np.column_stack(hessian_columns)
        coriolis = pin.computeCoriolisMatrix(self.model, self.data, q, state.velocity)
        return state.basis.T @ (coriolis @ state.basis + self._joint_mass_matrix(q) @ basis_rate)

    def reduced_forward_dynamics(
        self, q: FloatArray, dtheta: FloatArray, tau: FloatArray, *, closure: ClosureBasis | None = None
    ) -> FloatArray:
        """ddtheta = M_a^-1 (tau_a - h_a) (na,): forward dynamics in actuated coordinates."""
        closure = closure if closure is not None else self.closure_basis(q)
        state = self.actuated_state(q, dtheta, closure=closure)
        mass = self.mass_matrix(q, closure=closure)
        nonlinear = state.basis.T @ pin.rnea(self.model, self.data, q, state.velocity, state.bias)
        return np.linalg.solve(mass, np.asarray(tau, dtype=float) - nonlinear)

    def constraint_forward_dynamics(
        self,
        q: FloatArray,
        dtheta: FloatArray,
        tau: FloatArray,
        *,
        closure: ClosureBasis | None = None,
        mu: float = 1e-8,
        max_iter: int = 10,
    ) -> FloatArray:
        """ddtheta (na,) from ``pin.constraintDynamics`` with ``tau`` on the actuated joints only.

        The proximal solver needs ``mu > 0`` when loop rows are redundant (a planar loop closed by a
        3D constraint); two iterations reach machine precision here, ``max_iter`` bounds it. Its own
        residual report is not a convergence test, so the constraint acceleration ``J ddq + gamma``
        is checked instead.

        Raises:
            ConvergenceError: the closures' accelerations are not met to 1e-8 (relative).
        """
        closure = closure if closure is not None else self.closure_basis(q)
        velocity = closure.basis @ np.asarray(dtheta, dtype=float)
        torque = np.zeros(self.model.nv)
        torque[self.actuated] = tau
        if self._dynamics is None:
            data = self.model.createData()
            models = pin.StdVec_RigidConstraintModel()
            datas = pin.StdVec_RigidConstraintData()
            for constraint in self.constraints:
                models.append(constraint)
                datas.append(constraint.createData())
            pin.initConstraintDynamics(self.model, data, models, datas)
            self._dynamics = (data, models, datas)
        data, models, datas = self._dynamics
        settings = pin.ProximalSettings(1e-14, mu, max_iter)
        ddq = pin.constraintDynamics(self.model, data, q, velocity, torque, models, datas, settings)
        gamma = self.acceleration_bias(q, velocity)
        violation = float(np.max(np.abs(closure.jacobian @ ddq + gamma), initial=0.0))
        scale = 1.0 + float(np.max(np.abs(gamma), initial=0.0))
        if not np.isfinite(violation) or violation > 1e-8 * scale:
            raise ConvergenceError(f"constraintDynamics left a loop acceleration residual of {violation:.2e}")
        return ddq[self.actuated].copy()

    # ------------------------------------------------------------------ constrained IK
    def solve(
        self,
        q: FloatArray,
        tasks: Sequence[Task],
        *,
        tol: float = 1e-12,
        max_iter: int = 50,
        max_step: float = 0.5,
    ) -> FloatArray:
        """Constrained IK: Gauss-Newton on all joints for the loop closures and the tasks together.

        Each iteration solves ``[J_loops; J_tasks] dq = -[r_loops; r_tasks]`` in the least-squares
        sense (minimum-norm, so redundant loop rows are harmless) and takes a damped step.

        Args:
            q: start configuration (nq,), ideally closed.
            tasks: what to reach (see :class:`FramePositionTask`, :class:`FrameAxisTask`).
            tol: stop when every residual component is at most this [m or rad, -].
            max_iter: iteration budget.
            max_step: largest step norm in v-space per iteration [rad or m].

        Raises:
            ConvergenceError: the tolerance was not reached.
        """
        q = np.array(q, dtype=float)
        error = np.inf
        for _ in range(max_iter):
            residual, jacobian = self._stacked(q, tasks)
            error = _max_abs(residual)
            if error <= tol:
                return q
            step = -np.linalg.lstsq(jacobian, residual, rcond=None)[0]
            norm = float(np.linalg.norm(step))
            if norm > max_step:
                step *= max_step / norm
            q = pin.integrate(self.model, q, step)
        residual, _ = self._stacked(q, tasks)
        error = _max_abs(residual)
        if error <= tol:
            return q
        raise ConvergenceError(f"constrained IK did not converge: residual {error:.3e} after {max_iter} iterations")

    def _stacked(self, q: FloatArray, tasks: Sequence[Task]) -> tuple[FloatArray, FloatArray]:
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        residuals = [self._residual_from_kinematics()]
        jacobians = [self._jacobian_from_kinematics()]
        for task in tasks:
            r, j = task.residual_and_jacobian(self.model, self.data)
            residuals.append(r)
            jacobians.append(j)
        return np.concatenate(residuals), np.vstack(jacobians)


def _full_column_rank_pinv(matrix: FloatArray, tolerance: float) -> FloatArray:
    """pinv of a tall matrix of full column rank by Householder QR (LAPACK: 4x cheaper than SVD here).

    Raises:
        SingularityError: a diagonal entry of R is below ``tolerance`` times the largest, i.e. the
            columns are (numerically) dependent.
    """
    rows, columns = matrix.shape
    if rows < columns:
        raise SingularityError(
            f"{columns} passive joints but only {rows} loop-closure rows: the chain is not determined"
        )
    factored, tau, _, info = lapack.dgeqrf(matrix)
    diagonal = np.abs(np.diag(factored)[:columns])
    if info != 0 or diagonal.min() < tolerance * diagonal.max():
        raise SingularityError(
            "singular configuration: the passive joints are not determined by the actuated ones "
            f"(passive constraint block: |R_ii| down to {diagonal.min():.2e} of {diagonal.max():.2e})"
        )
    orthogonal = lapack.dorgqr(factored, tau)[0][:, :columns]
    solution, info = lapack.dtrtrs(factored[:columns], orthogonal.T)  # reads the upper triangle only
    if info != 0:
        raise SingularityError("singular configuration: the passive constraint block's R is not invertible")
    return solution


def _frame_at(model: pin.Model, joint: int, placement: pin.SE3, name: str) -> int:
    """Id of a frame on ``joint`` at ``placement``; added to ``model`` (as OP_FRAME) if none is there."""
    for index, frame in enumerate(model.frames):
        if frame.parentJoint == joint and frame.placement.isApprox(placement, 1e-12):
            return index
    parent_frame = next(i for i, f in enumerate(model.frames) if f.parentJoint == joint)
    return int(model.addFrame(pin.Frame(name, joint, parent_frame, placement, pin.FrameType.OP_FRAME)))


def _max_abs(vector: FloatArray) -> float:
    if vector.size == 0:
        return 0.0
    value = float(np.abs(vector).max())
    if not math.isfinite(value):
        raise InputError("the loop-closure residual is not finite (NaN or infinite configuration)")
    return value
