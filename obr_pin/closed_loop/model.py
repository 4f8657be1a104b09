"""A cut-tree Pinocchio model closed by loop constraints: residuals, Jacobians, projection, G, IK.

The reference (per-call) implementation: each method runs its own Pinocchio kinematics, and the
compiled fast path (:class:`~obr_pin.closed_loop.compiled.CompiledClosure`) is tested against it.
Small dense solves use :mod:`obr_pin.closed_loop._linalg` (compiled, no BLAS thread pool).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from obr_pin.closed_loop import _linalg as linalg
from obr_pin.closed_loop.reduced import ActuatedState, ClosureBasis, ReducedDynamics
from obr_pin.closed_loop.solvers import Solvers
from obr_pin.errors import InputError, ModelError, SingularityError
from obr_pin.validation import finite_number, finite_vector

__all__ = ["ClosedLoopModel", "constraint_from_frames"]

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
        ModelError: a frame is missing, or the contact type is neither.
    """
    if not isinstance(contact_type, pin.ContactType) or contact_type not in (
        pin.ContactType.CONTACT_3D,
        pin.ContactType.CONTACT_6D,
    ):
        raise ModelError(f"contact_type must be pin.ContactType.CONTACT_3D or CONTACT_6D, not {contact_type!r}")
    if not isinstance(model, pin.Model):
        raise ModelError(f"model must be a pinocchio.Model, not {type(model).__name__}")
    ids = []
    for frame in (frame_a, frame_b):
        if not isinstance(frame, str) or not model.existFrame(frame):
            raise ModelError(f"model {model.name!r} has no frame {frame!r} to close a loop with")
        ids.append(model.getFrameId(frame))
    fa, fb = (model.frames[i] for i in ids)
    constraint = pin.RigidConstraintModel(
        contact_type, model, fa.parentJoint, fa.placement, fb.parentJoint, fb.placement, _LOCAL
    )
    constraint.name = name or f"{frame_a}~{frame_b}"
    return constraint


class ConstraintLayout(NamedTuple):
    """The constraint arrays the compiled kernels read (see :mod:`obr_pin.closed_loop._kernels`).

    Attributes:
        masks: (njoints, nv) 1.0 where velocity k moves joint j (Pinocchio's supports).
        kinds: (nc,) 0 point, 1 weld; joints1, joints2: (nc,) the constraints' joints;
        place1, place2: (nc, 12) their frames in those joints (column-major rotation, translation);
        rows: (nc,) each constraint's first residual row.
    """

    masks: FloatArray
    kinds: npt.NDArray[np.int64]
    joints1: npt.NDArray[np.int64]
    joints2: npt.NDArray[np.int64]
    place1: FloatArray
    place2: FloatArray
    rows: npt.NDArray[np.int64]


def _placement_row(placement: pin.SE3) -> FloatArray:
    return np.concatenate([placement.rotation.ravel(order="F"), placement.translation])


class ClosedLoopModel(Solvers, ReducedDynamics):
    """A cut-tree Pinocchio model, its loop constraints and its actuated velocity indices.

    Args:
        model: the cut-tree model.
        constraints: the loop closures (3D or 6D ``pin.RigidConstraintModel``).
        actuated: indices in v-space of the actuated joints, in the order of the actuated
            coordinates (distinct, in [0, nv); negative indices are refused, not wrapped).
        singular_tolerance: the passive constraint block counts as rank deficient (a singular
            configuration) when the smallest |R_ii| of its QR is below this fraction of the largest;
            in (0, 1).

    Raises:
        ModelError: not a ``pin.Model``, a constraint that is not a 3D/6D rigid constraint on this
            model's joints, or bad actuated indices.
        InputError: a singular_tolerance that is not a number in (0, 1).
    """

    def __init__(
        self,
        model: pin.Model,
        constraints: Sequence[pin.RigidConstraintModel],
        actuated: npt.ArrayLike,
        *,
        singular_tolerance: float = 1e-10,
    ) -> None:
        if not isinstance(model, pin.Model):
            raise ModelError(f"model must be a pinocchio.Model, not {type(model).__name__}")
        self.model = model
        if isinstance(constraints, (str, bytes, pin.RigidConstraintModel)) or not hasattr(constraints, "__iter__"):
            raise ModelError(f"constraints must be a sequence of pinocchio.RigidConstraintModel, not {constraints!r}")
        self.constraints = list(constraints)
        for c in self.constraints:
            if not isinstance(c, pin.RigidConstraintModel):
                raise ModelError(f"constraints must be pinocchio.RigidConstraintModel s, not {type(c).__name__}")
            if c.type not in (pin.ContactType.CONTACT_3D, pin.ContactType.CONTACT_6D):
                raise ModelError(f"constraint {c.name!r} is neither CONTACT_3D nor CONTACT_6D")
            if not (0 <= c.joint1_id < model.njoints and 0 <= c.joint2_id < model.njoints):
                raise ModelError(f"constraint {c.name!r} names joints outside model {model.name!r}")
        try:
            raw = np.asarray(actuated)
        except (TypeError, ValueError):
            raw = np.zeros((0, 0))
        if raw.ndim != 1 or (raw.size and raw.dtype.kind not in "iu"):
            raise ModelError(f"actuated must be a 1-D array of integer v-indices, not {actuated!r}")
        self.actuated = raw.astype(np.int64)
        values = self.actuated.tolist()
        if len(set(values)) != len(values) or any(not 0 <= i < model.nv for i in values):
            raise ModelError(f"actuated indices {values} are not distinct v-indices in [0, {model.nv})")
        self.singular_tolerance = finite_number(
            singular_tolerance, "singular_tolerance", low=0.0, high=1.0, low_open=True, high_open=True
        )
        mask = np.ones(model.nv, dtype=bool)
        mask[self.actuated] = False
        self.passive = np.flatnonzero(mask).astype(np.int64)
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
        self.layout = self._layout()
        self.data = model.createData()
        self._dynamics: tuple[pin.Data, pin.StdVec_RigidConstraintModel, pin.StdVec_RigidConstraintData] | None = None

    def _layout(self) -> ConstraintLayout:
        """The constraint arrays the compiled kernels read (``obr_pin.closed_loop._kernels``)."""
        model = self.model
        masks = np.zeros((model.njoints, model.nv))
        for joint in range(1, model.njoints):
            for support in model.supports[joint]:
                if support > 0:
                    start, size = model.joints[support].idx_v, model.joints[support].nv
                    masks[joint, start : start + size] = 1.0
        rows = np.cumsum([0] + [3 if c.type == pin.ContactType.CONTACT_3D else 6 for c in self.constraints])[:-1]
        return ConstraintLayout(
            masks=masks,
            kinds=np.array([0 if c.type == pin.ContactType.CONTACT_3D else 1 for c in self.constraints], np.int64),
            joints1=np.array([c.joint1_id for c in self.constraints], dtype=np.int64),
            joints2=np.array([c.joint2_id for c in self.constraints], dtype=np.int64),
            place1=np.array([_placement_row(c.joint1_placement) for c in self.constraints]).reshape(-1, 12),
            place2=np.array([_placement_row(c.joint2_placement) for c in self.constraints]).reshape(-1, 12),
            rows=rows.astype(np.int64),
        )

    @property
    def residual_size(self) -> int:
        """Number of residual rows (3 per point constraint, 6 per weld)."""
        return self._residual_size

    def configuration(self, q: npt.ArrayLike, name: str = "q") -> FloatArray:
        """``q`` checked: nq finite real numbers (a copy where it had to be converted).

        Raises:
            InputError: another size or type, NaN or inf.
        """
        return finite_vector(q, self.model.nq, name)

    # ------------------------------------------------------------------ residual and Jacobian
    def residual(self, q: npt.ArrayLike) -> FloatArray:
        """Loop-closure residual at ``q`` (runs forward kinematics on ``self.data``).

        Raises:
            InputError: q is not nq finite numbers.
        """
        q = self.configuration(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return _finite_of_q(self._residual_from_kinematics(), "the loop residual")

    def residual_and_jacobian(self, q: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Residual and its exact Jacobian ``dr/dq`` (residual_size, nv) at ``q``."""
        q = self.configuration(q)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        residual = _finite_of_q(self._residual_from_kinematics(), "the loop residual")
        return residual, _finite_of_q(self._jacobian_from_kinematics(), "the constraint Jacobian")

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

    # ------------------------------------------------------------------ actuated coordinates
    def actuated_basis(self, q: npt.ArrayLike) -> FloatArray:
        """``G`` (nv, na) with ``v = G dtheta`` on the constraint manifold at ``q`` (closed).

        Raises:
            SingularityError: the passive joints are not determined by the actuated ones (the
                passive block of the constraint Jacobian loses rank).
        """
        return self.closure_basis(q).basis

    def closure_basis(self, q: npt.ArrayLike) -> ClosureBasis:
        """G, J and pinv(J_passive) at a closed ``q`` (reuse it for several states at the same q).

        Raises:
            InputError: q is not nq finite numbers.
            SingularityError: as :meth:`actuated_basis`.
        """
        q = self.configuration(q)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        jacobian = _finite_of_q(self._jacobian_from_kinematics(), "the constraint Jacobian")
        pseudo_inverse = full_column_rank_pinv(jacobian[:, self.passive], self.singular_tolerance)
        basis = np.zeros((self.model.nv, self.actuated.size))
        basis[self.actuated] = np.eye(self.actuated.size)
        product = np.empty((self.passive.size, self.actuated.size))
        linalg.matmul(pseudo_inverse, np.ascontiguousarray(jacobian[:, self.actuated]), product)
        basis[self.passive] = -product
        return ClosureBasis(basis, jacobian, pseudo_inverse)

    def acceleration_bias(self, q: npt.ArrayLike, v: npt.ArrayLike) -> FloatArray:
        """gamma = (dJ/dt) v: the residual's second derivative at zero joint acceleration.

        Valid on the manifold with a velocity that keeps it (``J v = 0``): then the residual's
        acceleration is ``J dv + gamma``. Raises InputError where v is so large that gamma
        overflows float64. 3D rows: difference of the points' classical accelerations
        (world); 6D rows: ``a2 - Ad(M2^-1 M1) a1``, spatial accelerations in the frames' own axes.
        """
        model, data = self.model, self.data
        q, v = self.configuration(q), finite_vector(v, model.nv, "v")
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        gamma = np.empty(self.residual_size)
        row = 0
        with np.errstate(over="ignore", invalid="ignore"):  # checked below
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
        if not np.all(np.isfinite(gamma)):
            raise InputError(
                "the acceleration bias overflows float64: the joint speeds v (G dtheta) are too large", argument="v"
            )
        return gamma

    def actuated_state(
        self, q: npt.ArrayLike, dtheta: npt.ArrayLike, *, closure: ClosureBasis | None = None
    ) -> ActuatedState:
        """G, the joint velocity v = G dtheta, and the bias acceleration (dG/dt) dtheta at closed ``q``.

        Args:
            q: closed configuration (nq,).
            dtheta: actuated velocities (na,).
            closure: :meth:`closure_basis` at ``q`` if already computed.

        Raises:
            InputError: q or dtheta malformed.
            SingularityError: as :meth:`actuated_basis`.
        """
        q = self.configuration(q)
        dtheta = finite_vector(dtheta, self.actuated.size, "dtheta")
        closure = closure if closure is not None else self.closure_basis(q)
        velocity = closure.basis @ dtheta
        _finite(velocity, "the joint velocity G dtheta")
        bias = np.zeros(self.model.nv)
        bias[self.passive] = -closure.pseudo_inverse @ self.acceleration_bias(q, velocity)
        _finite(bias, "the bias acceleration (dG/dt) dtheta")
        return ActuatedState(closure.basis, velocity, bias, closure.jacobian, closure.pseudo_inverse)


def full_column_rank_pinv(matrix: FloatArray, tolerance: float) -> FloatArray:
    """pinv of a tall matrix of full column rank by Householder QR (compiled, no LAPACK).

    Raises:
        SingularityError: a diagonal entry of R is below ``tolerance`` times the largest, i.e. the
            columns are (numerically) dependent.
    """
    rows, columns = matrix.shape
    if rows < columns:
        raise SingularityError(
            f"{columns} passive joints but only {rows} loop-closure rows: the chain is not determined"
        )
    factored = np.array(matrix, dtype=float, order="C")
    tau = np.empty(columns)
    ratio = linalg.householder_qr(factored, tau)
    if not ratio >= tolerance:
        diagonal = np.abs(np.diag(factored)[:columns])
        raise SingularityError(
            "singular configuration: the passive joints are not determined by the actuated ones "
            f"(passive constraint block: |R_ii| down to {diagonal.min():.2e} of {diagonal.max():.2e})"
        )
    solution = np.empty((columns, rows))
    linalg.qr_pseudo_inverse(factored, tau, solution)
    return solution


def _frame_at(model: pin.Model, joint: int, placement: pin.SE3, name: str) -> int:
    """Id of a frame on ``joint`` at ``placement``; added to ``model`` (as OP_FRAME) if none is there."""
    for index, frame in enumerate(model.frames):
        if frame.parentJoint == joint and frame.placement.isApprox(placement, 1e-12):
            return index
    parent_frame = next(i for i, f in enumerate(model.frames) if f.parentJoint == joint)
    return int(model.addFrame(pin.Frame(name, joint, parent_frame, placement, pin.FrameType.OP_FRAME)))


def _finite_of_q(value: FloatArray, what: str) -> FloatArray:
    """``value`` if finite; else an InputError: q is finite but too large for the kinematics."""
    if not np.all(np.isfinite(value)):
        raise InputError(f"{what} is not finite: q is too large for float64 kinematics", argument="q")
    return value


def _finite(vector: FloatArray, what: str) -> None:
    if not np.all(np.isfinite(vector)):
        raise InputError(f"{what} is not finite: the speeds are too large for float64 arithmetic")
