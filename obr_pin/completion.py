"""Completion: every passive joint of OBR from theta, loops closed to 1e-12 on the Pinocchio model.

The fast path (:meth:`Completion.complete`): the closed forms of thesis eqs. 12-17 (corrected,
:mod:`obr_pin._completion_kernels`) seed the configuration; one ``pin.computeJointJacobians`` gives
Pinocchio's own loop residual there, and at most one Newton step on the passive joints polishes it
(:class:`~obr_pin.closed_loop.compiled.CompiledClosure`). If the residual were still above the
tolerance, the reference projection (:meth:`ClosedLoopModel.project`, Newton with a line search)
takes over and :attr:`Completion.fallbacks` counts it; ``tests/test_completion.py`` checks, at 1000
seeded states, that the fast path never falls back and agrees with the reference.

A one-entry cache keeps the last completion (theta, whether limits were checked): repeated queries
at one pose (tip, then direction, then Jacobian) cost one completion.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from obr_pin import _completion_kernels as ck
from obr_pin import _fused_kernels as fused
from obr_pin.closed_loop import ClosedLoopModel, CompiledClosure
from obr_pin.closed_loop._kernels import all_finite, same
from obr_pin.errors import (
    ConvergenceError,
    InputError,
    JointLimitError,
    ModelError,
    NeedleDisengagedError,
    SingularityError,
)
from obr_pin.layout import Layout
from obr_pin.limits import Violation, wrap_angle
from obr_pin.parameters import ObrParameters
from obr_pin.validation import finite_vector

__all__ = ["CLOSURE_TOLERANCE", "Completed", "Completion", "FusedArguments", "joint_limit_error"]

FloatArray = npt.NDArray[np.float64]

#: [m, rad] loop-closure tolerance of the completion (the library promises 1e-12).
CLOSURE_TOLERANCE = 1e-13
#: [rad] a rhombus opening this close to 0 or pi is treated as singular.
SINGULAR_MARGIN = 1e-6
_NO_POINT = np.full(3, np.nan)  # a one-stage build has only one end-effector (never returned)


class FusedArguments(NamedTuple):
    """The arguments the fused kernels (:mod:`obr_pin._fused_kernels`) take from a completion, bound once."""

    neutral: FloatArray  # (nq,) the configuration the seed writes into
    seed_head: tuple[Any, ...]
    seed_tail: tuple[Any, ...]
    closure: tuple[Any, ...]  # CompiledClosure.fused_closure
    passive: tuple[Any, ...]  # slide index (-1: none), needle length [m], gimbal indices, lower, upper [rad]
    after_head: tuple[Any, ...]  # after_forward's arguments before q,
    after_limits: tuple[Any, ...]  # between q and check_limits,
    after_frames: tuple[Any, ...]  # and after it


class Completed(NamedTuple):
    """One completion (arrays owned by the caller).

    Attributes:
        q: (nq,) the closed configuration [rad, m].
        p_f, p_b: front and back end-effectors (gimbal centres) in the root frame [m].
        tip: needle tip [m]; direction: unit needle direction, hub to tip [-].
    """

    q: FloatArray
    p_f: FloatArray
    p_b: FloatArray
    tip: FloatArray
    direction: FloatArray


def joint_limit_error(violation: Violation, hint: str = "") -> JointLimitError | NeedleDisengagedError:
    """The typed error of a limit :class:`~obr_pin.limits.Violation`, its fields set."""
    if violation.kind == "needle":
        return NeedleDisengagedError(
            violation.describe(), value=violation.value, lower=violation.lower, upper=violation.upper
        )
    return JointLimitError(
        violation.describe() + hint,
        axis=violation.axis,
        value=violation.value,
        lower=violation.lower,
        upper=violation.upper,
    )


class Completion:
    """The completion of one robot build, with its own Pinocchio data and cache (not thread-safe).

    Args:
        model: the cut-tree model; params: its thesis symbols; layout: its indices;
        loop: the generic closed-loop model (the reference projection).
    """

    def __init__(self, model: pin.Model, params: ObrParameters, layout: Layout, loop: ClosedLoopModel) -> None:
        self.model, self.params, self.layout, self.loop = model, params, layout, loop
        self.compiled = CompiledClosure(loop, tolerance=CLOSURE_TOLERANCE)
        p = params
        self._geometry = np.array([p.l_f, p.l_b, p.l_fg, p.d_fg, p.l_bg, p.d_bg, p.l_s, p.theta_g, SINGULAR_MARGIN])
        transform = p.transform_front_to_back
        self.rotation_front = np.ascontiguousarray(transform.rotation)
        self.origin_front = np.ascontiguousarray(transform.translation)
        #: the geometry for the compiled closed-form IK (obr_pin._ik_kernels): GEOMETRY_FIELDS, then l_n
        self.ik_geometry = np.concatenate([self._geometry, [p.l_n]])
        #: midpoints of the present axes' travel [rad] (the turn results are wrapped into)
        self.middle = np.ascontiguousarray(0.5 * (layout.limits.theta_lower + layout.limits.theta_upper))
        frames = layout.frames
        socket = model.frames[frames["needle_cut_a"]].placement if "needle_cut_a" in frames else pin.SE3.Identity()
        self._mounting = np.ascontiguousarray(socket.rotation)
        self._neutral = pin.neutral(model)
        names = [n for n in ("front_end_effector", "back_end_effector", "needle_tip") if n in frames]
        self._slots = tuple(
            names.index(n) if n in names else -1 for n in ("front_end_effector", "back_end_effector", "needle_tip")
        )
        self._frame_joints = np.array([model.frames[frames[n]].parentJoint for n in names], dtype=np.int64)
        self._frame_places = np.array(
            [
                np.concatenate([model.frames[frames[n]].placement.rotation.ravel(order="F"), p_.translation])
                for n in names
                for p_ in [model.frames[frames[n]].placement]
            ]
        ).reshape(-1, 12)
        self._points = np.zeros((len(names), 3))
        self._axes = np.zeros((len(names), 3))
        tip_joint = model.frames[frames["needle_tip"]].parentJoint if "needle_tip" in frames else 0
        self.tip_mask = np.ascontiguousarray(loop.layout.masks[tip_joint])
        self._lower, self._upper = layout.limits.theta_lower, layout.limits.theta_upper
        self._cache_theta = np.full(len(layout.axes), np.nan)
        self._cache_checked = False
        self._cache: Completed | None = None
        self._last_theta = np.full(len(layout.axes), np.nan)  # the last close(): theta, q, checked
        self._last_q = self._neutral.copy()
        self._last_checked = False
        self._placed_at = np.full(model.nq, np.nan)  # the q whose frames the buffers hold (checks passed)
        self._placed_checked = False  # whether those checks included the gimbal limits
        self._slide_index = int(layout.v_needle[2]) if layout.v_needle.size else -1
        self.fallbacks = 0  # completions that needed the reference projection (0 in the tests)
        self._seed_head = (
            self._geometry, self.rotation_front, self.origin_front, self._mounting, layout.v_axes, layout.rhombus_a,
            layout.rhombus_b, layout.v_passive4, layout.v_passive3, layout.v_needle,
        )  # fmt: skip
        self._seed_tail = (self._lower, self._upper, layout.limits.opening_min, layout.limits.opening_max)
        # the usual path in one compiled call where Pinocchio runs in the native shim
        self.fused: FusedArguments | None = None
        if self.compiled.native:
            limits = layout.limits
            passive = (self._slide_index, float(limits.needle_length), layout.v_gimbals, limits.gimbal_lower,
                       limits.gimbal_upper)  # fmt: skip
            after_head = (self.compiled.views.placements, *self.compiled.layout, self.compiled.residual)
            after_limits = (layout.v_needle, float(limits.needle_length), layout.v_gimbals, limits.gimbal_lower,
                            limits.gimbal_upper)  # fmt: skip
            after_frames = (self._frame_joints, self._frame_places, self._points, self._axes)
            self.fused = FusedArguments(
                self._neutral, self._seed_head, self._seed_tail, self.compiled.fused_closure, passive, after_head,
                after_limits, after_frames,
            )  # fmt: skip
        self._check_seed()

    def _check_seed(self) -> None:
        """The closed forms must close the loops of this model (same parameters): checked at home."""
        q = self._neutral.copy()
        home = np.deg2rad([225.0, 315.0, 0.0, 225.0, 315.0])[self.layout.axis_numbers]
        status, _ = self._run_seed(home, False, q)
        residual = np.max(np.abs(self.loop.residual(q)), initial=0.0) if status == ck.OK else math.inf
        if not residual <= 1e-9:
            raise ModelError(
                f"the closed-form completion does not close this model's loops at home (residual {residual:.2e}): "
                "the model and its ObrParameters disagree"
            )

    def close_fast(self, theta: FloatArray, check_limits: bool) -> FloatArray | None:
        """:meth:`close` with G for a validated ``theta``, on its usual path alone: the closed forms
        close the loops at the first check (the OBR's always do). None where :meth:`close` must
        decide: the last pose again, a singular or limit verdict, a Newton step, an overflow."""
        if same(self._last_theta, theta):
            return None
        q = self._neutral.copy()
        if self.fused is not None:
            neutral, seed_head, seed_tail, closure, passive = self.fused[:5]
            if not fused.close_fast(theta, check_limits, neutral, q, seed_head, seed_tail, closure, passive):
                return None
            self._remember(theta, q, check_limits)
            return q
        status, _ = self._run_seed(theta, check_limits, q)
        if status != ck.OK or not all_finite(q) or not self.compiled.closes(q):
            return None
        self.check_passive(q, check_limits)
        self._remember(theta, q, check_limits)
        return q

    def _run_seed(self, theta: FloatArray, check_limits: bool, q: FloatArray) -> tuple[int, int]:
        return ck.seed(theta, *self._seed_head, check_limits, *self._seed_tail, q)

    def complete(self, theta: npt.ArrayLike, check_limits: bool, *, with_basis: bool = False) -> Completed:
        """The closed configuration and the reported points at ``theta`` (n,) [rad] (cached); with
        ``with_basis`` G is formed too where the native shim lets it be in the same compiled call
        (one ``computeJointJacobians`` serves both; :meth:`closed` forms it otherwise).

        Raises:
            InputError: theta of the wrong shape, not finite.
            SingularityError: a rhombus fully extended or folded.
            JointLimitError: an axis, opening or gimbal beyond its limit (when ``check_limits``).
            NeedleDisengagedError: the needle out of the front gimbal (always).
            ConvergenceError: neither the fast path nor the reference projection closed the loops.
        """
        theta = finite_vector(theta, len(self.layout.axes), "theta")
        cache = self._cache
        if cache is not None and same(self._cache_theta, theta) and (self._cache_checked or not check_limits):
            return cache
        q = self._complete_fused(theta, check_limits, with_basis=True) if with_basis and self.fused else None
        if q is None:
            q = self.close(theta, check_limits)
        completed = self._report(q)
        self._cache_theta[:] = theta
        self._cache_checked = check_limits
        self._cache = completed
        return completed

    def cached(self, theta: FloatArray, check_limits: bool) -> Completed | None:
        """The cached completion if it holds the validated ``theta`` (checked as asked), else None."""
        cache = self._cache
        if cache is not None and same(self._cache_theta, theta) and (self._cache_checked or not check_limits):
            return cache
        return None

    def clear(self) -> None:
        """Forget the cached completion (the next query completes again)."""
        self._cache = None
        self._cache_theta[:] = np.nan
        self._last_theta[:] = np.nan

    def close(self, theta: FloatArray, check_limits: bool, *, with_basis: bool = False) -> FloatArray:
        """The closed q (nq,) for a validated ``theta`` (no cache): the step of :meth:`complete` and
        of the dynamics. Afterwards the compiled closure's data holds the placements of q and the
        reported frames are in this object's buffers; with ``with_basis`` also G (one
        ``computeJointJacobians`` checks the residual and forms G, first on :meth:`close_fast`'s lean
        path), else one ``forwardKinematics`` and one compiled call check the residual and the
        passive limits and place the frames."""
        if with_basis:
            fast = self.close_fast(theta, check_limits)  # the usual path, lean
            if fast is not None:
                return fast
        elif self.fused is not None and not same(self._last_theta, theta):
            q = self._complete_fused(theta, check_limits)  # the usual path, in one compiled call
            if q is not None:
                return q
        if same(self._last_theta, theta) and (self._last_checked or not check_limits):
            q = self._last_q.copy()  # the last pose again (a controller holding still)
            if with_basis:
                self.closed(q)
            elif not (same(self._placed_at, q) and (self._placed_checked or not check_limits)):
                self.compiled.forward(q)
                self._after(q, check_limits)
            return q
        q = self._neutral.copy()
        status, which = self._run_seed(theta, check_limits, q)
        if status == ck.SINGULAR:
            raise self._singular(theta, which)
        if status == ck.LIMIT:
            violation = self.layout.limits.violation_from_code(which, theta)
            raise joint_limit_error(violation, " (pass check_limits=False to allow it)")
        if not all_finite(q):
            raise InputError(
                f"theta = {theta.tolist()} is too large: its rhombus openings overflow float64", argument="theta"
            )
        if status != ck.OK:
            q = self._reference(theta, q)
        elif with_basis:
            if not self.compiled.polish(q, max_steps=1) <= CLOSURE_TOLERANCE:  # at most one Newton step
                q = self._reference(theta, q)
            else:  # closed, G formed: only the passive limits remain to check (no frames needed)
                self.check_passive(q, check_limits)
                self._remember(theta, q, check_limits)
                return q
        else:
            self.compiled.forward(q)
            if self._after(q, check_limits) <= CLOSURE_TOLERANCE:  # closed, limits kept, frames placed
                self._remember(theta, q, check_limits)
                return q
            if not self.compiled.polish(q, max_steps=1) <= CLOSURE_TOLERANCE:  # at most one Newton step
                q = self._reference(theta, q)
        if not (same(self._placed_at, q) and (self._placed_checked or not check_limits)):
            self._after(q, check_limits)
        self._remember(theta, q, check_limits)
        return q

    def _complete_fused(self, theta: FloatArray, check_limits: bool, *, with_basis: bool = False) -> FloatArray | None:
        """:meth:`close` on the usual path in one compiled call (the native shim), with G formed when
        ``with_basis``; None where the Python path must decide."""
        f = self.fused
        assert f is not None
        q = self._neutral.copy()
        if with_basis:
            done = fused.complete_fast(
                theta, check_limits, f.neutral, q, f.seed_head, f.seed_tail, f.closure, CLOSURE_TOLERANCE,
                f.after_head, f.after_limits, f.after_frames,
            )  # fmt: skip
        else:
            done = fused.place_fast(
                theta, check_limits, f.neutral, q, f.seed_head, f.seed_tail, f.closure[0], f.closure[-1],
                CLOSURE_TOLERANCE, f.after_head, f.after_limits, f.after_frames,
            )  # fmt: skip
        if not done:
            self._placed_at[:] = np.nan
            return None
        self._placed_at[:] = q
        self._placed_checked = check_limits
        self._remember(theta, q, check_limits)
        return q

    def _remember(self, theta: FloatArray, q: FloatArray, check_limits: bool) -> None:
        self._last_theta[:] = theta
        self._last_q[:] = q
        self._last_checked = check_limits

    def _after(self, q: FloatArray, check_limits: bool) -> float:
        """The compiled check after forward kinematics at q: returns the loop residual; when it is
        closed, raises on a passive limit (the needle always, the gimbals when ``check_limits``)."""
        layout, limits = self.layout, self.layout.limits
        largest, code, _ = ck.after_forward(
            self.compiled.views.placements,
            *self.compiled.layout,
            self.compiled.residual,
            q,
            layout.v_needle,
            limits.needle_length,
            layout.v_gimbals,
            limits.gimbal_lower,
            limits.gimbal_upper,
            check_limits,
            self._frame_joints,
            self._frame_places,
            self._points,
            self._axes,
        )
        self._placed_at[:] = np.nan  # set again below only when q passed every check
        if not largest <= CLOSURE_TOLERANCE:
            if not largest < math.inf:
                raise InputError("the loop-closure residual at q is not finite: theta is too large", argument="theta")
            return float(largest)  # not closed yet: the caller polishes, then checks again
        if code == ck.NEEDLE_OUT:
            violation = limits.needle(float(q[layout.v_needle[2]]))
            assert violation is not None
            raise joint_limit_error(violation)
        if code == ck.GIMBAL_OUT:
            violation = limits.gimbals(np.ascontiguousarray(q[layout.v_gimbals]))
            assert violation is not None
            raise joint_limit_error(violation)
        self._placed_at[:] = q
        self._placed_checked = check_limits
        return float(largest)

    def _reference(self, theta: FloatArray, q: FloatArray) -> FloatArray:
        """The reference projection from the seed (or from the rhombi alone when the seed failed)."""
        self.fallbacks += 1
        start = q if np.all(np.isfinite(q)) else self._neutral.copy()
        try:
            closed = self.loop.project(start, tol=CLOSURE_TOLERANCE)
        except ConvergenceError as error:
            raise ConvergenceError(
                f"no closed configuration at theta = {np.rad2deg(theta).round(4).tolist()} deg: {error}",
                residual=error.residual,
                tolerance=CLOSURE_TOLERANCE,
            ) from None
        residual = self.compiled.polish(closed, max_steps=0)
        if not residual <= CLOSURE_TOLERANCE:  # pragma: no cover - project() closed it on the same model
            raise ConvergenceError(f"loop residual {residual:.2e} after projection", residual=residual)
        return closed

    def _singular(self, theta: FloatArray, k: int) -> SingularityError:
        stage = self.layout.stages[k]
        opening = float(wrap_angle(theta[self.layout.rhombus_b[k]] - theta[self.layout.rhombus_a[k]], 0.0))
        kind = "folded" if abs(opening - math.pi) < SINGULAR_MARGIN else "fully extended"
        p = self.params
        return SingularityError(
            f"{stage} rhombus is {kind}: opening theta_b - theta_a = {math.degrees(opening):.6f} deg "
            f"(singular at 0 and 180 deg; the mechanism allows {math.degrees(p.opening_min):.1f} "
            f"to {math.degrees(p.opening_max):.1f} deg)",
            stage=stage,
            opening=opening,
        )

    def check_passive(self, q: FloatArray, check_limits: bool) -> None:
        """The needle engaged (always) and the gimbals within travel (when ``check_limits``) at ``q``.

        Raises:
            NeedleDisengagedError, JointLimitError: with their fields.
        """
        layout = self.layout
        if self._slide_index >= 0:
            violation = layout.limits.needle(float(q[self._slide_index]))
            if violation is not None:
                raise joint_limit_error(violation)
        if check_limits and layout.v_gimbals.size:
            violation = layout.limits.gimbals(q[layout.v_gimbals])
            if violation is not None:
                raise joint_limit_error(violation)

    def _report(self, q: FloatArray) -> Completed:
        """The completion from the frame buffers that :meth:`close` filled at q."""
        points, axes = self._points.copy(), self._axes.copy()  # one copy each: the rows are views
        front, back, tip = self._slots
        return Completed(
            q,
            points[front] if front >= 0 else _NO_POINT,
            points[back] if back >= 0 else _NO_POINT,
            points[tip] if tip >= 0 else _NO_POINT,
            axes[tip] if tip >= 0 else _NO_POINT,
        )

    def closed(self, q: FloatArray) -> None:
        """Make the compiled closure hold the kinematics and G of the completed ``q`` (a no-op
        right after :meth:`complete`; one ``computeJointJacobians`` after dynamics ran)."""
        if not same(self.compiled._closed_at, q):
            residual = self.compiled.polish(q, max_steps=0)
            if not residual <= CLOSURE_TOLERANCE:  # pragma: no cover - q came from complete()
                raise ConvergenceError(f"loop residual {residual:.2e} at a completed q", residual=residual)

    def reference(self, theta: npt.ArrayLike) -> FloatArray:
        """The reference completion (the seed of the rhombi and a zero-offset needle line, then the
        Newton projection), without limits: what the fast path is tested against."""
        theta = finite_vector(theta, len(self.layout.axes), "theta")
        q = self._neutral.copy()
        status, which = self._run_seed(theta, False, q)
        if status == ck.SINGULAR:
            raise self._singular(theta, which)
        layout = self.layout
        if layout.v_needle.size:  # perturb the needle joints off the closed form: Newton must do the work
            q[layout.v_needle] += 1e-3
        return self.loop.project(q, tol=CLOSURE_TOLERANCE)
