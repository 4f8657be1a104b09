"""A ``pin.Model`` rebuilt in the native shim, its Pinocchio results as live numpy views.

:class:`NativeModel` rebuilds a ``pin.Model`` of 1-DOF revolute and prismatic joints (types,
parents, placements, inertias, armature, gravity) and optionally its loop constraints (LOCAL points
and welds with their Baumgarte gains) in the shim (:mod:`obr_pin.closed_loop.native`), then checks
its kinematics, Jacobians, M, nle, g, rnea and constraint dynamics against the binding's at a
random state (to 1e-12 relative). Its arrays are live views into the shim's data, in the layouts of
:class:`~obr_pin.closed_loop._views.DataViews`. The shim reads the model's inertias, joint
placements, armature and gravity from the ``pin.Model``'s own memory at every call (and copies them
in where they changed): edits of the model in place (an identified inertia, a new armature) are
followed as the binding follows them, as long as they keep their sizes: the shim holds the
addresses of those arrays, so resizing or replacing them on a built model (another armature
length, appended inertias, added joints) is not supported, as a built robot's Pinocchio data and
layout are not either. The joint structure and the constraints are fixed at construction.

Where the shim is unavailable or the model unsupported, :func:`native_model` returns None and says
why (:func:`~obr_pin.closed_loop.native.unavailable_reason`, :data:`last_refusal`).
:func:`live_models` counts the shim models alive (each freed with the last view or NativeModel
referring to it). A NativeModel is not thread-safe (one per thread, like a pin.Data).
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from obr_pin.closed_loop import native
from obr_pin.closed_loop.native import (
    all_terms,
    constraint_dynamics,
    constraints_jacobian,
    crba,
    crba_terms,
    forward_kinematics,
    gravity,
    joint_jacobians,
    rnea,
    velocity_terms,
)
from obr_pin.errors import InputError, ModelError
from obr_pin.validation import count, finite_number

__all__ = ["NativeModel", "last_refusal", "live_models", "native_model"]

FloatArray = npt.NDArray[np.float64]

_JOINT_TYPES = {
    "JointModelRX": 0,
    "JointModelRY": 1,
    "JointModelRZ": 2,
    "JointModelRevoluteUnaligned": 3,
    "JointModelPX": 4,
    "JointModelPY": 5,
    "JointModelPZ": 6,
    "JointModelPrismaticUnaligned": 7,
}
_AGREEMENT = 1e-12  # relative: the two builds of the same templates differ by rounding only
# relative, for the constraint dynamics at the check's random state: the loops are open there and
# the proximal solve amplifies the rounding of the two builds (seen: 1e-11)
_DYNAMICS_AGREEMENT = 1e-9

#: Why :func:`native_model` last returned None for a model the shim could not hold (None after a success).
last_refusal: str | None = None
_live = [0]  # shim models alive


def live_models() -> int:
    """How many shim models are alive in this process (a diagnostic: each robot holds one or two)."""
    return _live[0]


class _Handle:
    """Owns one shim handle (and keeps the source pin.Model alive, whose memory the shim reads):
    frees it when the last view or NativeModel referring to it goes. It refers to nothing that
    refers back, so reference counting frees it (numpy arrays are not tracked by the cycle
    collector: a view -> NativeModel -> view cycle would never be freed)."""

    def __init__(self, library: ctypes.CDLL, handle: int, model: pin.Model) -> None:
        self.library, self.value, self.model = library, handle, model
        self._live = _live  # held: at interpreter exit the module's globals may be gone first
        _live[0] += 1

    def __del__(self) -> None:
        if self.value:
            self.library.obr_shim_free(self.value)
            self.value = 0
            self._live[0] -= 1


class _Memory:
    """A float64 block owned by ``owner`` (a shim's _Handle, a pin.Model), for numpy (the array's
    base keeps the owner alive)."""

    def __init__(self, owner: object, address: int, shape: tuple[int, ...]) -> None:
        self.owner = owner
        self.__array_interface__ = {"data": (address, False), "shape": shape, "typestr": "<f8", "version": 3}


class NativeModel:
    """A ``pin.Model`` (and optionally its loop constraints) rebuilt in the native shim.

    Args:
        model: 1-DOF revolute and prismatic joints only (a URDF's revolute, prismatic joints).
        constraints: LOCAL ``CONTACT_3D`` / ``CONTACT_6D`` constraints, as the closed-loop model's.
        proximal: (absolute accuracy, mu, iterations) of the constraint dynamics' proximal solve.

    Attributes (live views into the shim's data, SI; what the last call filled):
        handle: the shim's handle, for the compiled calls of this module.
        placements (njoints, 12), velocities (njoints, 6), accelerations (njoints, 6): as
            :class:`~obr_pin.closed_loop._views.DataViews`; J (6, nv); M (nv, nv); nle, g, ddq, tau (nv,);
            constraint_jacobian (rows, nv); constraint_frames[i] (12,): oMc1 of constraint i;
            placement_errors[i] (6,): its contact placement error (linear, angular).

    Raises:
        ModelError: the shim unavailable (see ``native.unavailable_reason``), a joint type it does
            not hold, a constraint it cannot express, or results that disagree with the binding's.
    """

    def __init__(
        self,
        model: pin.Model,
        constraints: Sequence[pin.RigidConstraintModel] = (),
        *,
        proximal: tuple[float, float, int] = (1e-12, 1e-8, 2),
    ) -> None:
        if not isinstance(model, pin.Model):
            raise InputError(f"model must be a pinocchio.Model, not {type(model).__name__}", argument="model")
        library = native.library()
        if library is None:
            raise ModelError(f"the native shim is not available: {native.unavailable_reason()}")
        if not (isinstance(proximal, tuple) and len(proximal) == 3):
            raise InputError(f"proximal must be (accuracy, mu, iterations), not {proximal!r}", argument="proximal")
        accuracy = finite_number(proximal[0], "proximal accuracy", low=0.0, low_open=True)
        mu = finite_number(proximal[1], "proximal mu", low=0.0, low_open=True)
        iterations = count(proximal[2], "proximal iterations", 1, 10_000)
        self._library = library
        self.handle = 0
        n = model.njoints
        parents = np.array(model.parents, dtype=np.int32)
        kinds = np.zeros(n, dtype=np.int32)
        axes, placements, inertias = np.zeros((n, 3)), np.zeros((n, 12)), np.zeros((n, 10))
        for i in range(1, n):
            joint = model.joints[i]
            name = joint.shortname()
            if name not in _JOINT_TYPES:
                raise ModelError(f"the native shim holds 1-DOF revolute and prismatic joints, not {name} (joint {i})")
            kinds[i] = _JOINT_TYPES[name]
            if kinds[i] in (3, 7):
                axes[i] = np.asarray(joint.extract().axis, dtype=float)
            placements[i] = _flat(model.jointPlacements[i])
            inertias[i] = _inertia_row(model.inertias[i])
        armature = np.ascontiguousarray(model.armature, dtype=float)
        gravity = np.ascontiguousarray(model.gravity.linear, dtype=float)
        handle = library.obr_shim_new(
            n, *(a.ctypes.data for a in (parents, kinds, axes, placements, inertias, armature, gravity))
        )
        if not handle:
            raise ModelError("the native shim could not build the model (a parent after its child, or no memory)")
        # the owner of the handle: the views' bases and this object refer to it, it to neither
        self._owner = _Handle(library, int(handle), model)
        self.handle = int(handle)
        self.nq, self.nv, self.njoints = model.nq, model.nv, n
        library.obr_shim_bind(self.handle, *_parameter_addresses(model))
        rows = 0
        for c in constraints:
            rows += self._add(c)
        if library.obr_shim_init_constraints(self.handle, accuracy, mu, iterations) != 0:
            raise ModelError(f"Pinocchio refused the constraint dynamics' settings {proximal} or the constraints")
        nv = model.nv
        self.placements = self._view(0, (n, 12))
        self.velocities = self._view(1, (n, 6))
        self.accelerations = self._view(2, (n, 6))
        self.J = self._view(3, (nv, 6)).T  # column-major 6 x nv, as pin.Data.J
        self.M = self._view(4, (nv, nv)).T
        self.nle, self.g, self.ddq, self.tau = (self._view(k, (nv,)) for k in (5, 6, 7, 9))
        self.constraint_jacobian = self._view(8, (nv, rows)).T if rows else np.zeros((0, nv))
        self.constraint_frames = tuple(self._constraint_view(i, 0, 12) for i in range(len(constraints)))
        self.placement_errors = tuple(self._constraint_view(i, 2, 6) for i in range(len(constraints)))
        self.direct = True  # DataViews' interface: the arrays are live
        self._check(model, constraints, proximal)

    def refresh(self) -> None:
        """DataViews' interface: nothing to copy (the arrays are live views)."""

    def _add(self, constraint: pin.RigidConstraintModel) -> int:
        dimension = {pin.ContactType.CONTACT_3D: 3, pin.ContactType.CONTACT_6D: 6}.get(constraint.type)
        if dimension is None or constraint.reference_frame != pin.ReferenceFrame.LOCAL:
            raise ModelError(f"the native shim takes LOCAL 3D and 6D constraints, not {constraint.name!r}")
        first, second = _flat(constraint.joint1_placement), _flat(constraint.joint2_placement)
        gains = constraint.m_baumgarte_parameters
        index = self._library.obr_shim_add_constraint(
            self.handle, dimension, int(constraint.joint1_id), int(constraint.joint2_id),
            first.ctypes.data, second.ctypes.data, float(gains.Kp), float(gains.Kd),
        )  # fmt: skip
        if index < 0:
            raise ModelError(f"the native shim refused constraint {constraint.name!r} (its joints)")
        return dimension

    def _view(self, which: int, shape: tuple[int, ...]) -> FloatArray:
        address = self._library.obr_shim_array(self.handle, which)
        return np.asarray(_Memory(self._owner, int(address), shape))

    def _constraint_view(self, index: int, which: int, size: int) -> FloatArray:
        address = self._library.obr_shim_constraint_array(self.handle, index, which)
        return np.asarray(_Memory(self._owner, int(address), (size,)))

    def _check(
        self, model: pin.Model, constraints: Sequence[pin.RigidConstraintModel], proximal: tuple[float, float, int]
    ) -> None:
        """Every algorithm of the shim against the binding's at one random state (each compared
        right after its call: the views are overwritten by the next)."""
        rng = np.random.default_rng(0)
        data = model.createData()
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        v, a = rng.normal(size=model.nv), rng.normal(size=model.nv)
        h, n = self.handle, self.njoints
        all_terms(h, q, v)
        pin.computeAllTerms(model, data, q, v)
        _agree("computeAllTerms", [(self.M, data.M), (self.nle, data.nle), (self.g, data.g), (self.J, data.J)])
        _agree("placements", [(self.placements[j], _flat(data.oMi[j])) for j in range(n)])
        rnea(h, q, v, a)
        _agree("rnea", [(self.tau, pin.rnea(model, data, q, v, a))])
        crba(h, q)
        _agree("crba", [(self.M, pin.crba(model, data, q)), (self.J, data.J)])
        velocity_terms(h, q, v)
        pin.computeAllTerms(model, data, q, v)
        _agree("velocity terms", [(self.tau, data.nle)])
        _agree("velocity terms' motions", [(self.velocities[j], data.v[j].vector) for j in range(n)])
        _agree("velocity terms' motions", [(self.accelerations[j], data.a[j].vector) for j in range(n)])
        gravity(h, q)
        _agree("gravity", [(self.g, pin.computeGeneralizedGravity(model, data, q))])
        crba(h, q)
        if crba_terms(h, v, True):
            pin.computeAllTerms(model, data, q, v)
            _agree("crba terms", [(self.tau, data.nle), (self.g, data.g)])
            _agree("crba terms' motions", [(self.velocities[j], data.v[j].vector) for j in range(n)])
            _agree("crba terms' motions", [(self.accelerations[j], data.a[j].vector) for j in range(n)])
        joint_jacobians(h, q)
        _agree("computeJointJacobians", [(self.J, pin.computeJointJacobians(model, data, q))])
        forward_kinematics(h, q)
        pin.forwardKinematics(model, data, q)
        _agree("forwardKinematics", [(self.placements[j], _flat(data.oMi[j])) for j in range(n)])
        if not constraints:
            return
        models, datas = pin.StdVec_RigidConstraintModel(), pin.StdVec_RigidConstraintData()
        for c in constraints:
            models.append(c)
            datas.append(c.createData())
        pin.initConstraintDynamics(model, data, models, datas)
        tau = rng.normal(size=model.nv)
        constraint_dynamics(h, q, v, tau)
        ddq = pin.constraintDynamics(model, data, q, v, tau, models, datas, pin.ProximalSettings(*proximal))
        _agree("constraintDynamics", [(self.ddq, ddq)], _DYNAMICS_AGREEMENT)
        constraints_jacobian(h)
        expected = pin.getConstraintsJacobian(model, data, models, datas)
        _agree("getConstraintsJacobian", [(self.constraint_jacobian, expected)])
        _agree("constraint frames", [(self.constraint_frames[i], _flat(datas[i].oMc1)) for i in range(len(datas))])
        errors = [(self.placement_errors[i], datas[i].contact_placement_error.vector) for i in range(len(datas))]
        _agree("placement errors", errors)


def native_model(
    model: pin.Model,
    constraints: Sequence[pin.RigidConstraintModel] = (),
    *,
    proximal: tuple[float, float, int] = (1e-12, 1e-8, 2),
) -> NativeModel | None:
    """A :class:`NativeModel`, or None where the shim is unavailable (why: ``native.unavailable_reason``)
    or cannot hold the model (why: :data:`last_refusal`): callers fall back to the binding."""
    global last_refusal
    if native.library() is None:
        return None
    try:
        shim = NativeModel(model, constraints, proximal=proximal)
    except ModelError as error:
        last_refusal = str(error)
        return None
    last_refusal = None
    return shim


def _address(array: FloatArray) -> int:
    return int(array.__array_interface__["data"][0])


def _parameter_addresses(model: pin.Model) -> tuple[int, int, int, int]:
    """Where ``model`` keeps its inertias (njoints x 10: mass, lever, the Symmetric3's six), joint
    placements (njoints x 12), armature (nv) and gravity (linear, angular), checked value by value
    against the binding's accessors: the shim then follows edits of the model (an identified
    inertia, a new armature) without being told.

    Raises:
        ModelError: the memory is not laid out so (another Pinocchio build): the shim is not used.
    """
    n = model.njoints
    inertia_base = _address(model.inertias[0].lever) - 8
    placement_base = _address(model.jointPlacements[0].rotation)
    armature, gravity = _address(model.armature), _address(model.gravity.linear)
    layout = (
        all(
            _address(model.inertias[j].lever) == inertia_base + 80 * j + 8
            and _address(model.jointPlacements[j].rotation) == placement_base + 96 * j
            and _address(model.jointPlacements[j].translation) == placement_base + 96 * j + 72
            for j in range(n)
        )
        and _address(model.gravity.angular) == gravity + 24
    )
    if layout:
        owner = _Memory(model, inertia_base, (n, 10))
        inertias = np.asarray(owner)
        placements = np.asarray(_Memory(model, placement_base, (n, 12)))
        expected_inertias = np.array([_inertia_row(model.inertias[j]) for j in range(n)])
        expected_placements = np.array([_flat(model.jointPlacements[j]) for j in range(n)])
        layout = (
            np.array_equal(inertias, expected_inertias)
            and np.array_equal(placements, expected_placements)
            and np.array_equal(np.asarray(_Memory(model, armature, (model.nv,))), model.armature)
            and np.array_equal(np.asarray(_Memory(model, gravity, (6,))), model.gravity.vector)
        )
    if not layout:
        raise ModelError("this Pinocchio build lays out a model's parameters differently: the native shim is not used")
    return inertia_base, placement_base, armature, gravity


def _inertia_row(inertia: pin.Inertia) -> FloatArray:
    """mass, lever, and the rotational inertia about the centre of mass as xx, xy, yy, xz, yz, zz."""
    r = inertia.inertia
    return np.array([inertia.mass, *inertia.lever, r[0, 0], r[0, 1], r[1, 1], r[0, 2], r[1, 2], r[2, 2]])


def _agree(what: str, pairs: list[tuple[FloatArray, FloatArray]], tolerance: float = _AGREEMENT) -> None:
    for mine, theirs in pairs:
        scale = max(1.0, float(np.max(np.abs(theirs), initial=0.0)))
        if not np.max(np.abs(mine - theirs), initial=0.0) <= tolerance * scale:
            raise ModelError(f"the native shim's {what} disagrees with the Pinocchio binding's on this model")


def _flat(placement: pin.SE3) -> FloatArray:
    """An SE3 as 12 doubles: the rotation column-major, then the translation."""
    return np.concatenate([placement.rotation.ravel(order="F"), placement.translation])
