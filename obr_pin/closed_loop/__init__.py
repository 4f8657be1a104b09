"""Closed kinematic chains on Pinocchio: a cut tree plus loop-closure constraints.

Generic machinery for any Pinocchio model whose loops were cut into a tree and are closed by
``pin.RigidConstraintModel`` s (``CONTACT_3D``: two points coincide; ``CONTACT_6D``: two frames
coincide), with a chosen set of actuated joints. Nothing here knows about OBR (an import contract
in ``pyproject.toml`` holds it to ``obr_pin.errors`` and ``obr_pin.validation``).

Conventions (v-space is Pinocchio's tangent space, of size ``model.nv``):

* constraint residual ``r(q)``: for a 3D constraint the world-frame vector from point 1 to point 2
  [m]; for a 6D constraint ``log6(oM1^-1 oM2)`` [m, rad]. The loop is closed when ``r = 0``.
* constraint Jacobian ``J = dr/dq`` (derivative along ``pin.integrate``), exact, not only at closure.
* actuated basis ``G`` (nv x na) spans the velocities that keep the loops closed, normalised so that
  its actuated rows are the identity: ``v = G dtheta``.

The model gets an operational frame at each constraint placement that has none (frames made by
:func:`constraint_from_frames` are reused); create ``pin.Data`` after building a ClosedLoopModel.

A planar loop closed by a 3D constraint has a residual row that vanishes identically; every solver
here tolerates such rank deficiency.

Modules: :mod:`~obr_pin.closed_loop.model` (:class:`ClosedLoopModel`, the per-call reference),
:mod:`~obr_pin.closed_loop.solvers` (its projection and constrained IK),
:mod:`~obr_pin.closed_loop.reduced` (its dynamics), :mod:`~obr_pin.closed_loop.tasks` (IK tasks),
:mod:`~obr_pin.closed_loop.compiled` (:class:`CompiledClosure`, the fast path), and private
compiled arithmetic without BLAS: ``_kernels`` (residual, Jacobian, G), ``_dynamics_kernels``
(gamma, bias, the projected dynamics), ``_linalg`` (QR, Cholesky, LU, damped least squares),
``_views`` (numpy views on ``pin.Data``); where it is built, the native shim calls Pinocchio from
those kernels: :mod:`~obr_pin.closed_loop.native` (the library and the compiled calls),
:mod:`~obr_pin.closed_loop.native_model` (a model rebuilt there), ``_native_kernels``.
"""

from obr_pin.closed_loop.compiled import ActuatedTerms, CompiledClosure
from obr_pin.closed_loop.model import ClosedLoopModel, constraint_from_frames
from obr_pin.closed_loop.reduced import ActuatedState, ClosureBasis
from obr_pin.closed_loop.solvers import MAX_ITERATIONS
from obr_pin.closed_loop.tasks import FrameAxisTask, FramePositionTask, Task

__all__ = [
    "MAX_ITERATIONS",
    "ActuatedState",
    "ActuatedTerms",
    "ClosedLoopModel",
    "ClosureBasis",
    "CompiledClosure",
    "FrameAxisTask",
    "FramePositionTask",
    "Task",
    "constraint_from_frames",
]
