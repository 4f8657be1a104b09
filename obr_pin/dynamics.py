"""The dynamics of :class:`obr_pin.Robot` in the thesis coordinates (link-side torques, N m).

All from Pinocchio's CRBA/RNEA on the cut tree and the loop constraints, projected on the actuated
coordinates with the actuated basis G (v = G dtheta) and the analytic bias (dG/dt) dtheta
(:mod:`obr_pin.closed_loop.compiled`): per state one completion, one ``computeJointJacobians``
and one ``computeAllTerms``, the arithmetic compiled. Where the native shim is built, a state's
completion and dynamics are one compiled call (:mod:`obr_pin._fused_kernels`: the seed, ``crba``,
the closure kernel, RNEA at zero acceleration, the gravity, the projection) and a batch one compiled
loop; a state off the usual path (a limit, a singularity, an overflow) goes to the Python path,
which raises its typed error or decides as before. :meth:`RobotDynamics.dynamics` returns M, h
and G together (for a 1 kHz computed-torque law), :meth:`RobotDynamics.dynamics_batch` over many
states; ``tests/test_fast_paths.py`` compares them with the per-call reference
(:class:`~obr_pin.closed_loop.ClosedLoopModel`'s methods, finite differences for dG/dt) at 1000
seeded states, ``benchmarks/dynamics.py`` times them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from obr_pin import _fused_kernels as fused_kernels
from obr_pin.closed_loop.compiled import ActuatedTerms
from obr_pin.errors import InputError, ObrPinError
from obr_pin.validation import finite_matrix, finite_vector, flag

if TYPE_CHECKING:
    from obr_pin.closed_loop import ClosedLoopModel
    from obr_pin.completion import Completed, Completion
    from obr_pin.parameters import ObrParameters

__all__ = ["MAX_BATCH", "RobotDynamics"]

FloatArray = npt.NDArray[np.float64]
#: Most states one :meth:`RobotDynamics.dynamics_batch` call takes (its result is ~270 MB then).
MAX_BATCH = 1_000_000


class RobotDynamics:
    """Dynamics methods of :class:`obr_pin.Robot` (a mixin; see the module docstring)."""

    if TYPE_CHECKING:
        axes: tuple[str, ...]
        params: ObrParameters
        model: pin.Model
        loop: ClosedLoopModel
        _completion: Completion
        _axis_numbers: npt.NDArray[np.int64]

        def _complete(self, theta: npt.ArrayLike, check_limits: object) -> Completed: ...

    def _init_dynamics(self) -> None:
        n = len(self.axes)
        self._terms = ActuatedTerms.empty(n)
        self._torque = np.zeros(n)
        self._zero = np.zeros(n)
        self._checked_out: ActuatedTerms | None = None  # the last out buffers that passed _check_out
        self._q_work = np.zeros(self.model.nq)
        fused = self._completion.fused  # the fused kernel's bound arguments between the state's and the outputs
        self._fused_bound: tuple[Any, ...] | None = None
        if fused is not None:
            neutral, seed_head, seed_tail, closure, passive = fused[:5]
            terms = self._completion.compiled.fused_terms
            self._fused_bound = (neutral, self._q_work, seed_head, seed_tail, closure, passive, terms)

    def _fused(
        self, theta: FloatArray, velocity: FloatArray, acceleration: FloatArray | None, checked: bool,
        out: ActuatedTerms, torque: FloatArray,
    ) -> bool:  # fmt: skip
        """One state's closure and dynamics in one compiled call where the native shim runs
        (:mod:`obr_pin._fused_kernels`): True when it took the usual path (results in ``out`` and
        ``torque``), False where the Python path must decide (or without the shim)."""
        bound = self._fused_bound
        if bound is None:
            return False
        done = fused_kernels.state_terms(  # type: ignore[call-arg]
            theta, velocity, self._zero if acceleration is None else acceleration, acceleration is not None, True,
            checked, *bound, out.M, out.h, out.G, torque,
        )  # fmt: skip
        return bool(done)  # (the completion's frame buffers are untouched: no bookkeeping there)

    def fused_dynamics(self) -> tuple[FloatArray, tuple[Any, ...], FloatArray] | None:
        """For compiled callers of :meth:`dynamics` at ``check_limits=False`` (a rig's compiled loop:
        :mod:`obr_pin._law_kernels`): (zero acceleration, the fused kernel's bound arguments, the
        torque buffer) of ``_fused_kernels.state_terms``, or None without the native shim. They are
        this robot's own buffers: one caller at a time, as for the robot itself."""
        if self._fused_bound is None:
            return None
        return self._zero, self._fused_bound, self._torque

    def _velocity(self, value: npt.ArrayLike, name: str = "dtheta") -> FloatArray:
        return finite_vector(value, len(self.axes), name)

    def _closed(self, theta: npt.ArrayLike, check_limits: object) -> FloatArray:
        """The closed q at theta, with G formed in the compiled closure: the cached completion when
        it holds theta, else the lean path (no reported points, one computeJointJacobians)."""
        checked = flag(check_limits, "check_limits")
        completion = self._completion
        theta = finite_vector(theta, len(self.axes), "theta")
        cached = completion.cached(theta, checked)
        if cached is not None:
            completion.closed(cached.q)
            return cached.q
        return completion.close(theta, checked, with_basis=True)

    def _state_terms(self, theta: npt.ArrayLike, velocity: FloatArray, check_limits: object) -> ActuatedTerms:
        """M_a, h_a, g_a at a state into the robot's own buffers (fused where it can be)."""
        checked = flag(check_limits, "check_limits")
        theta = finite_vector(theta, len(self.axes), "theta")
        if self._fused(theta, velocity, None, checked, self._terms, self._torque):
            return self._terms
        q = self._closed(theta, checked)
        return self._completion.compiled._terms(q, velocity, None, self._terms, None)

    # ------------------------------------------------------------------ one call
    def dynamics(
        self,
        theta: npt.ArrayLike,
        dtheta: npt.ArrayLike,
        *,
        check_limits: bool = True,
        out: ActuatedTerms | None = None,
    ) -> ActuatedTerms:
        """M(theta) [kg m^2], h(theta, dtheta) = C dtheta + G [N m] and G(theta) [N m] together (eq. 24).

        Args:
            theta, dtheta: (n,) [rad, rad/s].
            out: buffers to fill (``obr_pin.Dynamics.empty(n)``); with them a call allocates no
                result arrays. Without, fresh arrays are returned.

        Raises:
            InputError: malformed input, or speeds so large that h overflows float64.
            SingularityError, JointLimitError, NeedleDisengagedError: as :meth:`complete`.
        """
        checked = flag(check_limits, "check_limits")
        theta = finite_vector(theta, len(self.axes), "theta")
        velocity = self._velocity(dtheta)
        if out is None:
            out = ActuatedTerms.empty(len(self.axes))
        elif out is not self._checked_out:  # the same buffers again: checked already (a tuple is immutable)
            _check_out(out, len(self.axes))
            self._checked_out = out
        if self._fused(theta, velocity, None, checked, out, self._torque):
            return out
        q = self._closed(theta, checked)
        return self._completion.compiled._terms(q, velocity, None, out, None)

    def dynamics_batch(
        self, thetas: npt.ArrayLike, dthetas: npt.ArrayLike, *, check_limits: bool = True
    ) -> ActuatedTerms:
        """:meth:`dynamics` at N states: M (N, n, n) [kg m^2], h (N, n) and G (N, n) [N m].

        Args:
            thetas, dthetas: (N, n) [rad, rad/s], 1 <= N <= :data:`MAX_BATCH`.

        Raises:
            InputError: malformed arrays or N out of range; a state's own errors name its row.
        """
        n = len(self.axes)
        thetas = finite_matrix(thetas, (None, n), "thetas")
        dthetas = finite_matrix(dthetas, (None, n), "dthetas")
        count = thetas.shape[0]
        if dthetas.shape[0] != count:
            raise InputError(f"thetas has {count} rows but dthetas {dthetas.shape[0]}", argument="dthetas")
        if count > MAX_BATCH:
            raise InputError(f"a batch holds at most {MAX_BATCH} states, not {count}", argument="thetas")
        checked = flag(check_limits, "check_limits")
        result = ActuatedTerms(np.empty((count, n, n)), np.empty((count, n)), np.empty((count, n)))
        compiled = self._completion.compiled
        thetas, dthetas = np.ascontiguousarray(thetas), np.ascontiguousarray(dthetas)
        completion = self._completion
        i = 0
        while i < count:
            if completion.fused is not None:  # the usual path in one compiled loop, up to a state it does not take
                neutral, seed_head, seed_tail, closure, passive = completion.fused[:5]
                i = fused_kernels.dynamics_batch(
                    thetas, dthetas, i, checked, neutral, self._q_work, seed_head, seed_tail, closure, passive,
                    compiled.fused_terms, result.M, result.h, result.G,
                )  # fmt: skip
                if i == count:
                    break
            try:
                q = completion.close(thetas[i], checked, with_basis=True)
            except ObrPinError as error:
                error.args = (f"state {i}: {error}",)
                raise
            compiled._terms(q, dthetas[i], None, ActuatedTerms(result.M[i], result.h[i], result.G[i]), None)
            i += 1
        return result

    # ------------------------------------------------------------------ one quantity each
    def mass_matrix(self, theta: npt.ArrayLike, *, check_limits: bool = True) -> FloatArray:
        """M(theta) (n, n) [kg m^2], n the actuated axes (5 on the full robot): the closed chain's
        inertia in thesis coordinates (eq. 24).

        G^T M G from Pinocchio's CRBA on the cut tree; with ``rotor_as_armature`` (the default) it
        includes the motors' rotor inertias reflected to the links (``params.armature``), which the
        thesis's M (eqs. 33, 40) leaves out.
        """
        return self._state_terms(theta, self._zero, check_limits).M.copy()

    def gravity_torque(self, theta: npt.ArrayLike, *, check_limits: bool = True) -> FloatArray:
        """G(theta) (n,) [N m, link side]: the torques that hold the robot still (eq. 24)."""
        return self._state_terms(theta, self._zero, check_limits).G.copy()

    def nonlinear_effects(
        self, theta: npt.ArrayLike, dtheta: npt.ArrayLike, *, check_limits: bool = True
    ) -> FloatArray:
        """C(theta, dtheta) dtheta + G(theta) (n,) [N m, link side]: Coriolis, centrifugal, gravity."""
        return self._state_terms(theta, self._velocity(dtheta), check_limits).h.copy()

    def coriolis_matrix(self, theta: npt.ArrayLike, dtheta: npt.ArrayLike, *, check_limits: bool = True) -> FloatArray:
        """C(theta, dtheta) (n, n) [N m s]: with it dM/dt - 2 C is skew and C dtheta + G = h."""
        q = self._complete(theta, check_limits).q
        return self.loop.coriolis_matrix(q, self._velocity(dtheta))

    def inverse_dynamics(
        self, theta: npt.ArrayLike, dtheta: npt.ArrayLike, ddtheta: npt.ArrayLike, *, check_limits: bool = True
    ) -> FloatArray:
        """tau (n,) [N m at the links]: the actuator torques for the motion (eq. 24), by virtual work
        (``G^T rnea(q, v, G ddtheta + (dG/dt) dtheta)``, here M_a ddtheta + h_a from one call).

        ``motor_torque(tau)`` converts them to the motor shafts.
        """
        checked = flag(check_limits, "check_limits")
        theta = finite_vector(theta, len(self.axes), "theta")
        velocity, acceleration = self._velocity(dtheta), self._velocity(ddtheta, "ddtheta")
        if not self._fused(theta, velocity, acceleration, checked, self._terms, self._torque):
            q = self._closed(theta, checked)
            self._completion.compiled._terms(q, velocity, acceleration, self._terms, self._torque)
        return self._torque.copy()

    def forward_dynamics(
        self, theta: npt.ArrayLike, dtheta: npt.ArrayLike, tau: npt.ArrayLike, *, check_limits: bool = True
    ) -> FloatArray:
        """ddtheta (n,) [rad/s^2] under link-side torques ``tau`` [N m], by ``pin.constraintDynamics``."""
        q = self._complete(theta, check_limits).q
        torque = self._velocity(tau, "tau")
        return self.loop.constraint_forward_dynamics(q, self._velocity(dtheta), torque)

    def energy(self, theta: npt.ArrayLike, dtheta: npt.ArrayLike, *, check_limits: bool = True) -> tuple[float, float]:
        """(kinetic, potential) energy [J]: 1/2 dtheta^T M dtheta (rotor armature included) and the
        potential in gravity (zero at the origin of {B})."""
        velocity = self._velocity(dtheta)
        mass = self.mass_matrix(theta, check_limits=check_limits)
        with np.errstate(over="ignore", invalid="ignore"):  # checked below
            kinetic = 0.5 * float(velocity @ mass @ velocity)
        if not np.isfinite(kinetic):
            raise InputError("the kinetic energy overflows float64: dtheta is too large", argument="dtheta")
        q = self._complete(theta, check_limits).q
        return kinetic, float(pin.computePotentialEnergy(self.model, self.loop.data, q))

    def motor_torque(self, tau_link: npt.ArrayLike) -> FloatArray:
        """Torque at the motor shafts [N m] for link-side torques [N m]: tau_m = r tau (Table 3 ratio r)."""
        return self.params.gear_ratio[self._axis_numbers] * finite_vector(tau_link, len(self.axes), "tau_link")

    def link_torque(self, tau_motor: npt.ArrayLike) -> FloatArray:
        """Link-side torque [N m] from motor-shaft torques [N m]: tau = tau_m / r."""
        motor = finite_vector(tau_motor, len(self.axes), "tau_motor")
        with np.errstate(over="ignore"):  # checked below
            torque = motor / self.params.gear_ratio[self._axis_numbers]
        if not np.all(np.isfinite(torque)):
            raise InputError("tau_motor / r overflows float64", argument="tau_motor")
        return torque


def _check_out(out: object, n: int) -> None:
    if not isinstance(out, ActuatedTerms) or any(
        not isinstance(a, np.ndarray) or a.dtype != np.float64 or a.shape != s or not a.flags.c_contiguous
        for a, s in zip(out, ((n, n), (n,), (n,)), strict=True)
    ):
        raise InputError(f"out must be obr_pin.Dynamics.empty({n}) (C-contiguous float64 buffers)", argument="out")
