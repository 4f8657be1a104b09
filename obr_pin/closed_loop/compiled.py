"""The compiled fast path of a :class:`~obr_pin.closed_loop.model.ClosedLoopModel`.

Per state, two Pinocchio calls and two compiled kernels (:mod:`obr_pin.closed_loop._kernels`):

1. ``pin.computeJointJacobians(q)``: placements and the world joint Jacobian; the kernel checks the
   loop residual, takes at most ``max_steps`` Gauss-Newton steps on the passive joints if it is
   above the tolerance (each followed by another ``computeJointJacobians``), and forms G (nv, na);
2. ``pin.computeAllTerms(q, G dtheta)``: M, nle, g and the joint accelerations at zero joint
   acceleration; the kernel forms gamma, the bias (dG/dt) dtheta, M_a, h_a, g_a and tau_a.

No BLAS, no allocation of results when the caller passes ``out`` buffers (:class:`ActuatedTerms`).
Where the native shim is built (:mod:`obr_pin.closed_loop.native`), Pinocchio runs on its copy of
the model from inside the kernels (:mod:`obr_pin.closed_loop._native_kernels`), one compiled call a
step: step 1 as above, step 2 as ``crba``, RNEA at zero acceleration and the generalized gravity
(the same quantities, three traversals of the tree); :attr:`CompiledClosure.fused_closure` and
:attr:`CompiledClosure.fused_terms` hand the bound arguments to callers that fuse more (the OBR
completion and dynamics, :mod:`obr_pin._fused_kernels`). ``tests/test_native.py`` compares the
two forms; without the shim the binding form runs.
A ``CompiledClosure`` owns its Pinocchio data and work buffers: it is not thread-safe (one per
thread), and the arrays it returns without ``out`` are fresh copies.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from obr_pin.closed_loop import _dynamics_kernels as dynamics_kernels
from obr_pin.closed_loop import _kernels as kernels
from obr_pin.closed_loop import _native_kernels as native_kernels
from obr_pin.closed_loop import native, native_model
from obr_pin.closed_loop._views import DataViews
from obr_pin.closed_loop.model import ClosedLoopModel
from obr_pin.errors import ConvergenceError, InputError, ModelError, SingularityError
from obr_pin.validation import count, finite_number, finite_vector

__all__ = ["ActuatedTerms", "CompiledClosure"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
#: (kinds, joints1, joints2, place1, place2, rows): the constraint arrays the kernels read.
LayoutArrays = tuple[IntArray, IntArray, IntArray, FloatArray, FloatArray, IntArray]


class ActuatedTerms(NamedTuple):
    """The dynamics in actuated coordinates at one state (units: [rad] axes give the brackets).

    Attributes:
        M: (na, na) M_a = G^T M G [kg m^2]: the closed chain's inertia.
        h: (na,) h_a = C_a dtheta + g_a [N m]: Coriolis, centrifugal and gravity torques.
        G: (na,) g_a = G^T g [N m]: gravity torques (those that hold the chain still).
    """

    M: FloatArray
    h: FloatArray
    G: FloatArray

    @classmethod
    def empty(cls, size: int) -> ActuatedTerms:
        """Buffers for ``size`` actuated axes, to pass as ``out`` (nothing allocated per call then)."""
        return cls(np.zeros((size, size)), np.zeros(size), np.zeros(size))


class CompiledClosure:
    """Loop closure, G, (dG/dt) dtheta and the actuated dynamics of ``loop`` in few calls.

    Args:
        loop: the closed-loop model (its constraints, actuated and passive indices).
        tolerance: loop closure tolerance of :meth:`polish` [m, rad] (> 0).
        use_native: run Pinocchio in the native shim: None where it is available, True requires it,
            False always through the binding. :attr:`native` says which was taken.

    Raises:
        ModelError: ``use_native=True`` where the shim is unavailable or cannot hold the model.
    """

    def __init__(self, loop: ClosedLoopModel, *, tolerance: float = 1e-12, use_native: bool | None = None) -> None:
        self.loop = loop
        self.model = loop.model
        self.tolerance = finite_number(tolerance, "tolerance", low=0.0, low_open=True, unit="m or rad")
        if use_native not in (None, True, False):
            raise InputError(f"use_native must be None, True or False, not {use_native!r}", argument="use_native")
        self.data = self.model.createData()  # the binding form's data (the native form keeps its own)
        shim = native_model.native_model(self.model) if use_native is not False else None
        if use_native and shim is None:
            why = native.unavailable_reason() or native_model.last_refusal or "it refused the model"
            raise ModelError(f"the native shim cannot run this model: {why}")
        self.native = shim is not None  # whether Pinocchio runs in the native shim
        self._shim = shim
        self._handle = shim.handle if shim is not None else 0
        self.views: DataViews | native_model.NativeModel = (
            shim if shim is not None else DataViews(self.model, self.data)
        )
        # persistent numpy views of J, M, nle, g (allocated once)
        source = shim if shim is not None else self.data
        self._jacobian, self._mass, self._nle, self._gravity = source.J, source.M, source.nle, source.g
        layout = loop.layout
        self._layout: LayoutArrays = (
            layout.kinds,
            layout.joints1,
            layout.joints2,
            layout.place1,
            layout.place2,
            layout.rows,
        )
        self._masks = layout.masks
        m, nv, na = loop.residual_size, self.model.nv, loop.actuated.size
        self.residual = np.zeros(m)
        self.constraint_jacobian = np.zeros((m, nv))
        self._factored = np.zeros((m, loop.passive.size))
        self._tau = np.zeros(loop.passive.size)
        self.basis = np.zeros((nv, na))
        self.velocity = np.zeros(nv)
        self.bias = np.zeros(nv)
        self.gamma = np.zeros(m)
        self._step = np.zeros(nv)
        self._torque = np.zeros(na)
        self._no_acceleration = np.zeros(na)
        self._closed_at = np.full(self.model.nq, np.nan)  # the q that basis/factored belong to
        # the closure kernel's arrays, bound once (polish() and closes() pass them)
        self._closure_head = (
            self.views.placements,
            self._jacobian,
            self._masks,
            *self._layout,
            loop.actuated,
            loop.passive,
        )
        self._closure_tail = (
            self.residual,
            self.constraint_jacobian,
            self._factored,
            self._tau,
            self.basis,
            self._step,
        )
        # the dynamics kernel's leading arrays, bound once (both forms of _terms pass them)
        # (the native form's nle is rnea's tau at zero acceleration: _native_kernels)
        self._terms_head = (
            self.views.placements, self.views.velocities, self.views.accelerations, *self._layout, loop.passive,
            self._factored, self._tau, self.gamma, self.basis, self.bias, self._mass,
            shim.tau if shim is not None else self._nle, self._gravity,
        )  # fmt: skip
        self.steps = 0  # Newton steps taken by polish() since construction (0 on the OBR's closed forms)

    # ------------------------------------------------------------------ closure and G
    @property
    def jacobian(self) -> FloatArray:
        """The world joint Jacobian (6, nv) of the last kinematics call (a live view)."""
        return self._jacobian

    @property
    def fused_closure(self) -> tuple[object, ...]:
        """For callers that fuse the closure into their own kernels (native shim only): (handle,
        the closure kernel's arguments after q, closed_at). A kernel that forms G in these buffers
        writes its q into ``closed_at`` (NaN when it did not)."""
        if not self._handle:
            raise ModelError("fused_closure needs the native shim (this closure runs through the binding)")
        return (
            self._handle, *self._closure_head, self.tolerance, self.loop.singular_tolerance, *self._closure_tail,
            self._closed_at,
        )  # fmt: skip

    @property
    def fused_terms(self) -> tuple[tuple[object, ...], FloatArray, FloatArray, FloatArray]:
        """(the dynamics kernel's leading arguments, then work buffers: the joint velocity (nv,), zero
        actuated acceleration (na,), torque (na,)), for the callers of :attr:`fused_closure`."""
        return self._terms_head, self.velocity, self._no_acceleration, self._torque

    @property
    def residual_arguments(self) -> tuple[object, ...]:
        """For compiled callers of the residual (native shim only): (handle, placements, the layout's
        six arrays, the residual buffer, the q its G belongs to): ``native.forward_kinematics(handle, q)``,
        ``closed_at[:] = nan`` and ``_kernels.residual(placements, *layout, residual)`` are
        :meth:`residual_at` without its checks."""
        if not self._handle:
            raise ModelError("residual_arguments needs the native shim (this closure runs through the binding)")
        return (self._handle, self.views.placements, *self._layout, self.residual, self._closed_at)

    def forward(self, q: FloatArray) -> None:
        """``pin.forwardKinematics`` at the checked ``q`` (nq,) into :attr:`views` (G not formed)."""
        if self._handle:
            native.forward_kinematics(self._handle, q)
        else:
            pin.forwardKinematics(self.model, self.data, q)
            self.views.refresh()
        self._closed_at[:] = np.nan

    @property
    def layout(self) -> LayoutArrays:
        """The constraint arrays (kinds, joints1, joints2, place1, place2, rows) the kernels read."""
        return self._layout

    def residual_at(self, q: FloatArray) -> float:
        """The largest loop residual [m, rad] at ``q`` (nq,) from one ``pin.forwardKinematics``
        (:attr:`views` then holds the placements of q; G is not formed: see :meth:`polish`).

        Raises:
            InputError: q not finite.
        """
        q = self._configuration(q)
        self.forward(q)
        largest = kernels.residual(self.views.placements, *self._layout, self.residual)
        if not largest < np.inf:
            raise InputError(
                "the loop-closure residual at q is not finite (q is NaN, infinite or too large)", argument="q"
            )
        return float(largest)

    def polish(self, q: FloatArray, *, max_steps: int = 1) -> float:
        """Check the loop residual at ``q`` (nq,) on Pinocchio's kinematics, and take at most
        ``max_steps`` Gauss-Newton steps on the passive joints (in place on ``q``) while it is above
        :attr:`tolerance`. Returns the largest residual left [m, rad].

        When it returns at most the tolerance, :attr:`basis` holds G at ``q`` and :attr:`views` (and
        :attr:`jacobian`) its kinematics; the caller decides what a residual above it means.

        Raises:
            InputError: q not finite.
            SingularityError: the passive constraint block loses rank at q.
        """
        if type(max_steps) is not int or not 0 <= max_steps <= 100:
            max_steps = count(max_steps, "max_steps", 0, 100)  # raises the typed error
        if not (type(q) is np.ndarray and q.dtype == np.float64 and q.shape == (self.model.nq,) and q.flags.writeable):
            raise InputError(
                f"q must be a writeable float64 array of shape ({self.model.nq},) (polish works in place)", argument="q"
            )
        loop, model, data = self.loop, self.model, self.data
        for taken in range(max_steps + 1):
            if self._handle:
                status, largest, ratio = native_kernels.closes(
                    self._handle, q, *self._closure_head, self.tolerance, loop.singular_tolerance, *self._closure_tail
                )
            else:
                pin.computeJointJacobians(model, data, q)
                self.views.refresh()
                status, largest, ratio = kernels.closure(
                    *self._closure_head, self.tolerance, loop.singular_tolerance, *self._closure_tail
                )
            if status == kernels.NOT_FINITE:
                raise InputError(
                    "the loop-closure residual at q is not finite (q is NaN, infinite or too large)", argument="q"
                )
            if status == kernels.SINGULAR:
                raise SingularityError(
                    "singular configuration: the passive joints are not determined by the actuated ones "
                    f"(passive constraint block: min |R_ii| / max |R_ii| = {ratio:.2e})"
                )
            if status == kernels.CLOSED:
                self._closed_at[:] = q
                return float(largest)
            if taken == max_steps:
                self._closed_at[:] = np.nan
                return float(largest)
            self.steps += 1
            if model.nq == model.nv:
                q += self._step  # every joint is 1-dof revolute or prismatic here: integrate is addition
            else:
                q[:] = pin.integrate(model, q, self._step)
        raise AssertionError("unreachable")  # pragma: no cover

    def closes(self, q: FloatArray) -> bool:
        """Whether ``q`` (nq,), float64 and checked by the caller, closes the loops to the tolerance
        on one ``pin.computeJointJacobians``: then G and the QR are formed at q, as after
        :meth:`polish`. False forms nothing (:meth:`polish` decides then: a Newton step, or the
        errors). The lean first check of the closed-form completion's usual path."""
        if self._handle:
            status, _, _ = native_kernels.closes(
                self._handle, q, *self._closure_head, self.tolerance, self.loop.singular_tolerance, *self._closure_tail
            )
        else:
            pin.computeJointJacobians(self.model, self.data, q)
            self.views.refresh()
            status, _, _ = kernels.closure(
                *self._closure_head, self.tolerance, self.loop.singular_tolerance, *self._closure_tail
            )
        if status == kernels.CLOSED:
            self._closed_at[:] = q
            return True
        self._closed_at[:] = np.nan
        return False

    def _configuration(self, q: object) -> FloatArray:
        return finite_vector(q, self.model.nq, "q")  # type: ignore[arg-type]

    def _require_closed(self, q: FloatArray) -> None:
        if not kernels.same(self._closed_at, q):
            largest = self.polish(np.array(q), max_steps=0)
            if largest > self.tolerance:
                raise ConvergenceError(
                    f"q is not closed: loop residual {largest:.2e} above {self.tolerance:.1e}",
                    residual=largest,
                    tolerance=self.tolerance,
                )

    # ------------------------------------------------------------------ dynamics
    def terms(
        self,
        q: FloatArray,
        dtheta: FloatArray,
        *,
        ddtheta: FloatArray | None = None,
        out: ActuatedTerms | None = None,
        torque: FloatArray | None = None,
    ) -> ActuatedTerms:
        """M_a, h_a, g_a at the closed ``q`` (nq,) and ``dtheta`` (na,); with ``ddtheta``, also
        tau_a = M_a ddtheta + h_a into ``torque`` (na,). ``out`` buffers are filled and returned.
        Sizes and finiteness are checked first (a float64 array of the right shape costs ~0.3 us).

        Raises:
            ConvergenceError: ``q`` is not closed to the tolerance.
            SingularityError: the passive constraint block loses rank at q.
            InputError: the speeds are so large that the result overflows float64.
        """
        q = self._configuration(q)
        na = self.loop.actuated.size
        dtheta = finite_vector(dtheta, na, "dtheta")
        if ddtheta is not None:
            ddtheta = finite_vector(ddtheta, na, "ddtheta")
        for name, buffer, shape in (
            ("torque", torque, (na,)),
            ("out.M", None if out is None else out.M, (na, na)),
            ("out.h", None if out is None else out.h, (na,)),
            ("out.G", None if out is None else out.G, (na,)),
        ):
            if buffer is not None and not (
                isinstance(buffer, np.ndarray)
                and buffer.dtype == np.float64
                and buffer.shape == shape
                and buffer.flags.writeable
            ):
                raise InputError(f"{name} must be a writeable float64 array of shape {shape}", argument=name)
        return self._terms(q, dtheta, ddtheta, out, torque)

    def _terms(
        self,
        q: FloatArray,
        dtheta: FloatArray,
        ddtheta: FloatArray | None,
        out: ActuatedTerms | None,
        torque: FloatArray | None,
    ) -> ActuatedTerms:
        """:meth:`terms` for arguments already checked (the Robot's validated fast path)."""
        self._require_closed(q)
        loop = self.loop
        result = out if out is not None else ActuatedTerms.empty(loop.actuated.size)
        acceleration = ddtheta if ddtheta is not None else self._no_acceleration
        torque_out = torque if torque is not None else self._torque
        if self._handle:
            finite = native_kernels.terms(
                self._handle, q, dtheta, acceleration, ddtheta is not None, self.velocity, self._terms_head,
                result.M, result.h, result.G, torque_out,
            )  # fmt: skip
        else:
            kernels.matvec(self.basis, dtheta, self.velocity)
            pin.computeAllTerms(self.model, self.data, q, self.velocity)
            self.views.refresh()
            finite = dynamics_kernels.dynamics_terms(*self._terms_head, acceleration, ddtheta is not None, True,
                                                     result.M, result.h, result.G, torque_out)  # fmt: skip
        # computeAllTerms recomputed the kinematics and Jacobians at the same q: G and the QR stay valid
        if not finite:
            raise InputError(
                "the dynamics overflow float64: dtheta or ddtheta is too large (finite but not representable "
                "once squared); use physical magnitudes",
                argument="dtheta",
            )
        return result
