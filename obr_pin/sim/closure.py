"""Loop-closure upkeep of the simulated robot: positions pulled back, velocities projected.

Pinocchio's constraint dynamics keep the loops closed in acceleration (with Baumgarte
stabilisation); integration leaves a small residual each step. After every step:

* **positions**: one Newton step on the passive joints pulls q back to the loops, using the
  residual the dynamics call has just computed at the new q (:func:`obr_pin.sim._kernels.loop_residual`,
  tested equal to ``ClosedLoopModel.residual``) and the pseudo-inverse of the passive block of the
  constraint Jacobian from a recent pose (refreshed at the state before a period, every
  :data:`REFRESH_PERIODS` periods: ``Mechanics.begin_period``); the
  largest residual before the pull-back is kept as ``step_excursion``. A residual above 1e-6 m (a
  step the pull-back cannot absorb) gets a full projection of q and v instead.
* **velocities**: v is projected onto the constraints' tangent space, v_p <- v_p - P (J v), with J
  the constraint Jacobian at the new q (in the constraints' local frames, as the dynamics call left
  it) and P the pseudo-inverse of its passive block from the same recent pose; this contracts
  |J v| by orders of magnitude a step, so the loops' velocity error stays at rounding level instead
  of drifting (it reached 1e-3 m/s without it).
* every :data:`CHECK_PERIODS` periods the state's own residual is measured by forward kinematics
  (``drift`` keeps the largest) and closed by fresh Newton steps should it exceed 1e-10 m.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from obr_pin.closed_loop import ClosedLoopModel
from obr_pin.closed_loop.compiled import CompiledClosure
from obr_pin.closed_loop.model import full_column_rank_pinv
from obr_pin.closed_loop.native import constraints_jacobian
from obr_pin.closed_loop.native_model import NativeModel
from obr_pin.errors import InputError
from obr_pin.sim import _kernels
from obr_pin.sim._kernels.refresh import REFRESHED
from obr_pin.sim._kernels.refresh import refresh as refresh_kernel

__all__ = ["CHECK_PERIODS", "REFRESH_PERIODS", "LoopKeeper"]

FloatArray = npt.NDArray[np.float64]

#: Periods between refreshes of the passive pseudo-inverses (chosen: their staleness over 100 ms of
#: motion changes the pull-back's contraction, not its fixed point; a refresh costs ~100 us).
REFRESH_PERIODS = 100
#: Periods between measurements of the state's own loop residual (forward kinematics, ~15 us).
CHECK_PERIODS = 50
_FULL_PROJECTION_ABOVE = 1e-6  # [m] a residual the Newton step cannot be trusted with
_STATE_TOLERANCE = 1e-10  # [m] what the periodic check closes the state to
_NEVER = -(10**9)  # the refresh tick of pseudo-inverses not formed yet


class LoopKeeper:
    """Keeps one simulated state (q, v) on the loop constraints (see the module docstring).

    Args:
        loop: the links' closed-loop model.
        constraints, constraint_data: the plant's own Pinocchio constraint models and data (the
            ones its dynamics call fills).
        data: the Pinocchio data of the plant's dynamics call.
        native: the plant's model in the native shim, if its dynamics call is the shim's: the
            constraint data and Jacobian are then read from there.
    """

    def __init__(
        self,
        loop: ClosedLoopModel,
        constraints: pin.StdVec_RigidConstraintModel,
        constraint_data: pin.StdVec_RigidConstraintData,
        data: pin.Data,
        native: NativeModel | None = None,
    ) -> None:
        self.loop = loop
        self._model, self._data = loop.model, data
        self._constraints, self._constraint_data = constraints, constraint_data
        self._data_list = [constraint_data[i] for i in range(len(constraint_data))]  # StdVec iteration costs ~5 us
        self._passive = loop.passive.astype(np.int64)
        self._residual = np.zeros(loop.residual_size)
        self._step = np.zeros(loop.model.nv)
        self._velocity_error = np.zeros(loop.residual_size)
        self._sizes = np.zeros(2)
        self._jacobian_args = (loop.model, data, constraints, constraint_data)
        self.native = native
        # the loop's kinematics for the refreshes and checks: the residual and its Jacobian at a
        # state from one compiled call (the shim's, where the dynamics are the shim's)
        self._closure = CompiledClosure(loop, tolerance=_FULL_PROJECTION_ABOVE, use_native=native is not None)
        # the pseudo-inverses (refreshed in place: the kernels' argument tuples stay valid), the QR's
        # work arrays, and the tick of the last refresh (an array: the compiled segments refresh too)
        rows, passive = loop.residual_size, self._passive.size
        self._position_pinv = np.zeros((passive, rows))
        self._velocity_pinv = np.zeros((passive, rows))
        self._factored, self._tau = np.zeros((rows, passive)), np.zeros(passive)
        self._refreshed_at = np.zeros(1, dtype=np.int64)
        # views into the constraint data the dynamics call fills (they share its memory: read once)
        front, back, needle = self._data_list
        self._views: tuple[FloatArray, ...] = (
            front.oMc1.rotation,
            front.contact_placement_error.linear,
            back.oMc1.rotation,
            back.contact_placement_error.linear,
            needle.contact_placement_error.vector,
        )
        if native is not None:  # the shim's: rotations column-major, errors (linear, angular)
            frames, errors = native.constraint_frames, native.placement_errors
            self._views = (
                frames[0][:9].reshape((3, 3), order="F"), errors[0][:3],
                frames[1][:9].reshape((3, 3), order="F"), errors[1][:3], errors[2],
            )  # fmt: skip
        self.reset()

    def reset(self) -> None:
        """Forget the pseudo-inverses and the figures (a new state follows)."""
        self._keep_args: tuple[tuple[object, ...], tuple[object, ...]] | None = None
        self._refreshed_at[0] = _NEVER
        # largest residual within a step, before the pull-back [m]; largest |J v| a step left before its
        # projection [m/s, rad/s] (an array: the compiled segment loop updates it too)
        # and the largest residual of the state between periods [m] (checked every CHECK_PERIODS)
        self.figures = np.zeros(3)

    @property
    def step_excursion(self) -> float:
        """The largest loop residual within a step, before its pull-back [m]."""
        return float(self.figures[0])

    @property
    def drift(self) -> float:
        """The largest loop residual of the state between periods [m] (checked every CHECK_PERIODS)."""
        return float(self.figures[2])

    @property
    def velocity_error(self) -> float:
        """The largest |J v| a step left before its projection [m/s, rad/s]."""
        return float(self.figures[1])

    def refresh(self, q: FloatArray, tick: int) -> None:
        """Recompute both pseudo-inverses at the closed ``q``: the position one at ``q``, the velocity
        one from the constraint Jacobian of the last dynamics call (at ``q`` from ``begin_period``;
        within a step of it after a check's or a projection's correction). With the shim, one
        compiled call (:func:`obr_pin.sim._kernels.refresh.refresh`, the segments' own); a state it
        cannot take goes through the per-call route, which raises the typed error.

        Raises:
            InputError: q not finite.
            SingularityError: a passive constraint block loses rank at q.
        """
        if self.native is not None:  # (the shim reads q as a C-contiguous float64 array: no copy when it is one)
            at = np.ascontiguousarray(q, dtype=np.float64)
            status = refresh_kernel(self.native.handle, at, *self._refresh_arguments())  # type: ignore[arg-type]
            if status == REFRESHED:
                self._refreshed_at[0] = tick
                return
        self._closure.polish(np.array(q), max_steps=0)  # the residual Jacobian at q (SingularityError)
        jacobian = self._closure.constraint_jacobian
        self._position_pinv[:] = full_column_rank_pinv(jacobian[:, self._passive], self.loop.singular_tolerance)
        local = self.constraint_jacobian()
        self._velocity_pinv[:] = full_column_rank_pinv(local[:, self._passive], self.loop.singular_tolerance)
        self._refreshed_at[0] = tick

    def _refresh_arguments(self) -> tuple[object, ...]:
        """The refresh kernel's arguments after the shim handle and q (native shim only)."""
        assert self.native is not None
        return (
            self._closure.fused_closure, self._closure.constraint_jacobian, self._passive,
            self.loop.singular_tolerance, self._factored, self._tau, self._position_pinv,
            self.native.constraint_jacobian, self._velocity_pinv,
        )  # fmt: skip

    def refresh_due(self) -> int | None:
        """The tick from which a period refreshes the pseudo-inverses first (None: the next does)."""
        if self._refreshed_at[0] == _NEVER:
            return None
        return int(self._refreshed_at[0]) + REFRESH_PERIODS

    def refresh_needed(self, tick: int) -> bool:
        """Whether a period starting at ``tick`` refreshes the pseudo-inverses first."""
        due = self.refresh_due()
        return due is None or tick >= due

    def segment_arguments(self) -> tuple[object, ...] | None:
        """The keeper's arrays for :func:`obr_pin.sim._kernels.segment.run_segment` (its ``keep``
        tuple: the pull-back's, the check's, then the refresh's: its kernel's arguments after q, the
        last refresh tick (1,) and REFRESH_PERIODS), or None without the native shim."""
        if self.native is None:
            return None
        return (
            *self._views, self._residual, self._position_pinv, self._passive, self.native.constraint_jacobian,
            self._velocity_pinv, self._velocity_error, _FULL_PROJECTION_ABOVE, self._sizes, self.figures,
            *self._closure.residual_arguments, _STATE_TOLERANCE,
            (self._refresh_arguments(), self._refreshed_at, REFRESH_PERIODS),
        )  # fmt: skip

    def constraint_jacobian(self) -> FloatArray:
        """The constraint Jacobian (rows, nv) at the state of the last dynamics call (LOCAL frames;
        the shim's live view where the dynamics are the shim's)."""
        if self.native is not None:
            constraints_jacobian(self.native.handle)
            return self.native.constraint_jacobian
        return pin.getConstraintsJacobian(*self._jacobian_args)

    def residual_from_dynamics(self) -> FloatArray:
        """The loop residual (12,) at the configuration of the last dynamics call, read from the
        constraint data it filled (``ClosedLoopModel.residual``'s convention; no kinematics pass)."""
        residual = np.empty(self.loop.residual_size)
        _kernels.loop_residual(*self._views, residual)  # type: ignore[call-arg]
        return residual

    def after_step(self, q: FloatArray, v: FloatArray, tick: int) -> tuple[FloatArray, str | None, bool]:
        """Pull ``q`` back and project ``v`` (both in place) after a step whose dynamics call was made
        at ``q``.

        Returns:
            (q, crash, projected): q (the same array, or a new one after a full projection), a reason
            if the state diverged, and whether a full projection replaced the Newton step (the
            caller's cached forces are then stale).
        """
        if self._refreshed_at[0] == _NEVER:  # a caller that did not refresh before the period
            self.refresh(q, tick)
        if self._keep_args is None or self._keep_args[0][8] is not q or self._keep_args[1][1] is not v:
            self._keep_args = (
                (*self._views, self._residual, self._position_pinv, self._passive, q),
                (self._velocity_pinv, v, self._velocity_error, _FULL_PROJECTION_ABOVE, self._sizes),
            )
        jacobian = self.constraint_jacobian()
        _kernels.keep_closed(*self._keep_args[0], jacobian, *self._keep_args[1])  # type: ignore[call-arg, arg-type]
        size, velocity = self._sizes
        figures = self.figures
        if size > figures[0]:
            figures[0] = size
        if velocity > figures[1]:
            figures[1] = velocity
        if size <= _FULL_PROJECTION_ABOVE:
            return q, None, False
        if not math.isfinite(size):
            return q, "the simulation diverged: the loop residual is not finite", False
        q = self.loop.project(q, tol=1e-14)
        self.refresh(q, tick)
        basis = self.loop.closure_basis(q).basis
        v[:] = basis @ v[self.loop.actuated]
        return q, None, True

    def check(self, q: FloatArray, tick: int) -> tuple[FloatArray, bool]:
        """Measure the state's own residual (forward kinematics); close it if above 1e-10 m.

        Returns the (possibly corrected) q and whether it changed."""
        changed = False
        figures = self.figures
        for _ in range(3):
            try:
                size = self._closure.residual_at(q)
            except InputError:  # not finite: the next step's pull-back ends the run
                return q, changed
            residual = self._closure.residual.copy()
            if size > figures[2]:
                figures[2] = size
            if size <= _STATE_TOLERANCE:
                return q, changed
            self.refresh(q, tick)
            _kernels.pull_step(residual, self._position_pinv, self._passive, self._step)
            q = pin.integrate(self._model, q, self._step)
            changed = True
        return q, changed
