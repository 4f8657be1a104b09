"""The simulated OBR: closed-chain links behind compliant tendon drives, seen through a 1 kHz DAQ.

State: the links' full configuration q and velocity v (the cut-tree Pinocchio model, 15 joints,
no rotor armature), the motors' angles phi and speeds w (5, motor side). Each tendon drive couples
motor i to link axis i with a link-side torque

    tau_i = k_i (r_i phi_i - theta_i) + c_i (r_i w_i - dtheta_i)

(r the real gear ratio, k, c the tendon's stiffness and damping); the motor obeys
``J_m dw/dt = u - r tau - f(w)`` with f the drive friction (set-valued at rest: a motor sticks
while its drive torque stays below stiction), and the links move by ``pin.constraintDynamics``
with tau on their actuated joints (loop closures with Baumgarte stabilisation).

Integration: velocity Verlet in kick-drift-kick form, ``substeps`` per control period, one
closed-loop dynamics evaluation per step; friction enters the motors' kicks as impulses (time
stepping, exact sticking, no stiff regularisation to resolve), which is what lets the step be
as long as the 1 ms control period (the default; the highest tendon mode, ~130 Hz, is then
sampled at w dt = 0.8, well inside Verlet's stability limit of 2, and its frequency comes out
(w dt)^2 / 24 = 3 % high; ``substeps=4`` makes that 0.2 %). What the 1 ms step costs: the
~100 Hz tendon modes' damping comes out about 14 % low (zeta 0.043 for 0.050; 0.047 at 4 steps),
and under broadband excitation (a 7 Hz square wave of torque) the energy balance closes to 1.5 %
of the work at 1 ms without friction (0.2 % with it), 0.4 % at 2 steps, 0.1 % at 4 (0.05 % for
smooth motion at 1 ms). Below ~50 Hz the simulation follows the continuous linearised plant to
0.2 % (tested); where the tendon modes themselves matter, take ``substeps=4``.

Drift: after every step q is pulled back to the loops by a Newton step on the passive joints,
using the residual the dynamics call has just computed there (``step_excursion`` keeps the
largest: one step's own error, a few nm at 1 ms); every 10 periods the state's own loop residual
is measured by forward kinematics (``drift`` keeps the largest; below 1e-9 m over a minute of
motion, tested, in practice 1e-11 to 1e-10; both since the last ``reset``). The loops therefore never
open by more than one step's error,
and the state a controller or a log sees is closed to far below a nanometre.

The DAQ: motor commands are saturated at the drives' peak torque and applied one sample late (the
1 kHz loop's delay); the motors' nominal (continuous) torque is a thermal limit, checked on the RMS
of the applied torque over a run (``Log.over_nominal``, ``metadata["over_nominal_axes"]``);
encoders count ``encoder_counts`` per motor revolution from the homing pose
(home), optionally with noise. The controller sees link angles computed from the counts with the
*nominal* gear ratios, as the real software would.
"""

from __future__ import annotations

import math
import numbers
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, TextIO

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from threadpoolctl import threadpool_limits

from obr_pin.closed_loop import ClosureBasis
from obr_pin.errors import InputError, ModelError, ObrPinError, PlantCrashedError
from obr_pin.robot import Robot, load
from obr_pin.sim import _kernels
from obr_pin.sim.linear import LinearisedPlant, collocated_frf, linearise
from obr_pin.sim.log import Log
from obr_pin.sim.parameters import PlantParameters, as_built, nominal
from obr_pin.validation import finite_vector, positive_number

__all__ = ["Controller", "Plant"]

FloatArray = npt.NDArray[np.float64]


class Controller(Protocol):
    """Anything with ``update(t, measured_theta, reference) -> motor_torque`` (all (5,), SI)."""

    def update(self, t: float, measured_theta: FloatArray, reference: FloatArray) -> npt.ArrayLike:
        """Motor torques [N m] for time t [s], link angles from the encoders and the reference [rad]."""
        ...


@dataclass(frozen=True)
class _RunSetup:
    controller: Controller
    reference: Callable[[float], npt.ArrayLike] | npt.ArrayLike
    table: FloatArray | None
    samples: int
    log: Log
    nominal_robot: Robot
    tip_every: int
    checkpoint: int
    save_to: str | os.PathLike[str] | None


class Plant:
    """The simulated robot (see the module docstring).

    Args:
        params: the robot to simulate (default ``as_built(seed=seed)``).
        seed: seed of the plant's own randomness (encoder noise); also of ``as_built`` by default.
        control_period: the DAQ period [s] (thesis: 1 kHz).
        substeps: integration steps per control period.
        nominal_params: what the software believes (gear ratios for the encoder conversion,
            default :func:`nominal`).
        baumgarte: (Kp [1/s^2], Kd [1/s]) of the loop-closure stabilisation (chosen: a critically
            damped 20 rad/s correction, slow against the 1 ms step; the per-step Newton pull-back
            does the real work).
    """

    def __init__(
        self,
        params: PlantParameters | None = None,
        *,
        seed: int = 0,
        control_period: float = 1e-3,
        substeps: int = 1,
        nominal_params: PlantParameters | None = None,
        baumgarte: tuple[float, float] = (400.0, 40.0),
    ) -> None:
        self.control_period = positive_number(control_period, "control_period", "in seconds")
        self.substeps = _count(substeps, "substeps", low=1)
        self.seed = _count(seed, "seed", low=0)
        gains = np.asarray(baumgarte)
        if gains.shape != (2,) or gains.dtype.kind not in "iuf" or not np.all(np.isfinite(gains)) or np.any(gains < 0):
            raise InputError(f"baumgarte must be two finite gains >= 0 (Kp [1/s^2], Kd [1/s]), not {baumgarte!r}")
        self.params = params if params is not None else as_built(seed=seed)
        self.nominal_params = nominal_params if nominal_params is not None else nominal()
        self._substep_dt = self.control_period / self.substeps
        self.robot: Robot = load(rotor_as_armature=False, **dict[str, Any](self.params.model_overrides))
        model = self.robot.model
        self._model = model
        self._data = model.createData()
        self._constraints = pin.StdVec_RigidConstraintModel()
        self._constraint_data = pin.StdVec_RigidConstraintData()
        for constraint in self.robot.constraint_models:
            copy = pin.RigidConstraintModel(constraint)
            copy.setBaumgarteCorrectorParameters(pin.BaumgarteCorrectorParameters(*gains.astype(float)))
            self._constraints.append(copy)
            self._constraint_data.append(copy.createData())
        pin.initConstraintDynamics(model, self._data, self._constraints, self._constraint_data)
        # references to the data, in a list: iterating the StdVec itself costs ~5 us a time
        self._constraint_data_list = [self._constraint_data[i] for i in range(len(self._constraint_data))]
        layout = [(c.type, c.reference_frame) for c in self._constraints]
        local = pin.ReferenceFrame.LOCAL
        if layout != [(pin.ContactType.CONTACT_3D, local)] * 2 + [(pin.ContactType.CONTACT_6D, local)]:
            raise ModelError(f"the plant expects OBR's loops (two LOCAL points, one LOCAL weld), not {layout}")
        self._residual = np.zeros(12)
        # the redundant loop rows need the proximal (mu > 0) solve; two iterations reproduce fifty to
        # rounding (tested), one leaves a relative 4e-9
        self._settings = pin.ProximalSettings(1e-12, 1e-8, 2)
        self._axes = self.robot.loop.actuated
        self._tip_frame = model.getFrameId("needle_tip")
        self._home = self.robot.home
        self._count_per_rad = self.params.encoder_counts / (2 * np.pi)
        self._torque_full = np.zeros(model.nv)
        # passive joints with mechanical stops: rhombus vertices (openings), gimbals, needle slide
        names = [n for n in model.names[1:] if n not in self.robot.axes and n != "needle_roll"]
        self._passive_names = names
        self._passive_index = np.array([model.joints[model.getJointId(n)].idx_q for n in names])
        self._passive_limits = (
            model.lowerPositionLimit[self._passive_index],
            model.upperPositionLimit[self._passive_index],
        )
        self._theta_limits = (self.robot.theta_lower, self.robot.theta_upper)  # read once: the step is hot
        # (q indices, lower, upper) of the stops, axes then passive joints (all revolute/prismatic:
        # q index = v index), checked in one compiled pass
        self._checked = (
            np.concatenate([self._axes, self._passive_index]).astype(np.int64),
            np.concatenate([self._theta_limits[0], self._passive_limits[0]]),
            np.concatenate([self._theta_limits[1], self._passive_limits[1]]),
        )
        self._axes = self._axes.astype(np.int64)
        self._passive_v = self.robot.loop.passive.astype(np.int64)
        self._peak = np.ascontiguousarray(self.params.peak_torque, dtype=float)
        self._friction = self.params.friction.packed
        # work rows of a step: links (v_half, displacement, v_predicted), motors (angle, w_half,
        # w_predicted, tendon at the end)
        self._work_links = np.zeros((3, model.nv))
        self._work_motors = np.zeros((4, 5))
        self._pull = np.zeros(model.nv)  # the pull-back step (only its passive entries are written)
        p = self.params
        # rows r, k, c, J_m: the drives' gear ratios, tendon stiffness and damping, rotor inertias
        self._drive = np.ascontiguousarray(
            np.vstack([p.gear_ratio, p.tendon_stiffness, p.tendon_damping, p.rotor_inertia]), dtype=float
        )
        self.reset(self._home)

    # ------------------------------------------------------------------ state
    def reset(self, theta0: npt.ArrayLike, *, preload: bool = True) -> FloatArray:
        """Put the robot at rest at ``theta0`` [rad]; returns the encoder angles [rad, motor side].

        With ``preload`` the tendons are stretched to hold the links against gravity (the state a
        gravity-compensated robot is in); without, they are slack at theta0 and the links sag.
        """
        robot = self.robot
        q = robot.complete(theta0)
        theta = q[self._axes].copy()
        self._q, self._v = q, np.zeros(self._model.nv)
        self._start_valid = False  # whether _link, _tendon, _start_loss hold the forces at the current state
        self._link = np.zeros(self._model.nv)
        self._tendon = np.zeros(5)
        self._start_loss = 0.0
        self._closure: ClosureBasis | None = None
        self._closure_tick = 0
        stretch = robot.gravity_torque(theta) / self.params.tendon_stiffness if preload else np.zeros(5)
        self._motor_angle = (theta + stretch) / self.params.gear_ratio
        self._motor_speed = np.zeros(5)
        self._pending = np.zeros(5)
        self._pending_spare = np.zeros(5)
        self._applied = np.zeros(5)
        self._saturated = np.zeros(5, dtype=bool)  # whether the torque applied this period was clipped
        self._pending_saturated = np.zeros(5, dtype=bool)  # and the pending one
        self._zero = self._home / self.params.gear_ratio  # motor angles at the homing pose
        self.time = 0.0
        self._ticks = 0
        self.drift = 0.0  # largest loop residual of the state between periods [m] (checked every 10)
        self.step_excursion = 0.0  # largest loop residual within a step, before the pull-back [m]
        self._energy = np.zeros(3)  # input work, friction loss, tendon damping loss [J]
        self._crash: str | None = None
        self._rng = np.random.default_rng(self.seed)
        return self.encoder_angles()

    @property
    def theta(self) -> FloatArray:
        """True link angles [rad]."""
        return self._q[self._axes]  # fancy indexing copies

    @property
    def dtheta(self) -> FloatArray:
        """True link speeds [rad/s]."""
        return self._v[self._axes]

    @property
    def motor_angle(self) -> FloatArray:
        """True motor angles [rad] (motor side, absolute)."""
        return self._motor_angle.copy()

    @property
    def motor_speed(self) -> FloatArray:
        """True motor speeds [rad/s]."""
        return self._motor_speed.copy()

    @property
    def q(self) -> FloatArray:
        """True full configuration of the links (nq,)."""
        return self._q.copy()

    @property
    def v(self) -> FloatArray:
        """True joint velocities of the links (nv,)."""
        return self._v.copy()

    @property
    def work_in(self) -> float:
        """Work done by the motor commands since the reset [J]."""
        return float(self._energy[0])

    @property
    def dissipated(self) -> float:
        """Energy dissipated since the reset [J]: friction and tendon damping."""
        return float(self._energy[1] + self._energy[2])

    @property
    def crashed(self) -> str | None:
        """Why the robot crashed into a mechanical limit, or None."""
        return self._crash

    def tendon_torque(self) -> FloatArray:
        """Link-side tendon torques [N m] now."""
        p = self.params
        stretch = p.gear_ratio * self._motor_angle - self._q[self._axes]
        rate = p.gear_ratio * self._motor_speed - self._v[self._axes]
        return p.tendon_stiffness * stretch + p.tendon_damping * rate

    def energy(self) -> float:
        """Total mechanical energy [J]: links (kinetic + gravity), motors' kinetic, tendons' elastic."""
        links = pin.computeKineticEnergy(self._model, self._data, self._q, self._v)
        links += pin.computePotentialEnergy(self._model, self._data, self._q)
        p = self.params
        stretch = p.gear_ratio * self._motor_angle - self._q[self._axes]
        return float(links + 0.5 * p.rotor_inertia @ self._motor_speed**2 + 0.5 * p.tendon_stiffness @ stretch**2)

    def encoder_angles(self) -> FloatArray:
        """Encoder readings [rad, motor side, from the homing pose], quantised (and noisy if set)."""
        if self.params.encoder_noise_counts <= 0.0:
            angles = np.empty(5)
            _kernels.encode(self._motor_angle, self._zero, self._count_per_rad, angles)
            return angles
        counts = np.round((self._motor_angle - self._zero) * self._count_per_rad)
        counts += np.round(self._rng.normal(0.0, self.params.encoder_noise_counts, 5))
        return counts / self._count_per_rad

    def measured_theta(self, encoder: FloatArray) -> FloatArray:
        """Link angles [rad] the software computes from encoder angles, with the nominal gear ratios."""
        return self._home + self.nominal_params.gear_ratio * encoder

    def needle_tip(self) -> FloatArray:
        """True needle tip [m, {B}]."""
        pin.forwardKinematics(self._model, self._data, self._q)
        return pin.updateFramePlacement(self._model, self._data, self._tip_frame).translation.copy()

    def linearised(self, *, theta: npt.ArrayLike | None = None, gravity: bool = True) -> LinearisedPlant:
        """This plant linearised at rest at ``theta`` [rad] (default home): see :func:`linearise`."""
        return linearise(self.robot, self.params, theta=theta, gravity=gravity)

    def linearised_frf(
        self, frequencies: npt.ArrayLike, axis: int, *, theta: npt.ArrayLike | None = None, gravity: bool = True
    ) -> npt.NDArray[np.complex128]:
        """Collocated frequency response motor torque -> motor angle of ``axis`` (0-4) [rad/(N m)]
        of :meth:`linearised` (the other motors unforced); see :func:`collocated_frf`."""
        return collocated_frf(self.linearised(theta=theta, gravity=gravity), frequencies, axis)

    # ------------------------------------------------------------------ stepping
    def step(self, motor_torque: npt.ArrayLike) -> FloatArray:
        """Advance one control period; ``motor_torque`` (5,) [N m] is applied from the next period.

        Returns:
            The encoder angles at the end of the period [rad, motor side].

        Raises:
            InputError: the command is not 5 finite numbers.
            PlantCrashedError: the robot hit a mechanical limit in an earlier step.
        """
        if self._crash is not None:
            raise PlantCrashedError(f"the robot crashed at t = {self.time:.3f} s and must be reset: {self._crash}")
        return self._advance(_command(motor_torque))

    def _advance(self, command: FloatArray) -> FloatArray:
        """:meth:`step` for a checked command."""
        applied, pending = self._pending, self._pending_spare
        clipped, pending_clipped = self._pending_saturated, self._saturated
        _kernels.saturate(command, self._peak, pending, pending_clipped)  # the drives saturate (logged)
        self._pending, self._pending_spare, self._applied = pending, applied, applied
        self._pending_saturated, self._saturated = pending_clipped, clipped  # flags of what is applied now
        for _ in range(self.substeps):
            self._substep(applied)
        self._ticks += 1
        self.time = self._ticks * self.control_period  # no accumulated rounding
        if self._ticks % 10 == 0:
            self._check_closed()
        self._check_limits()
        return self.encoder_angles()

    def _dynamics(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """The links' accelerations (nv,) under ``self._torque_full`` (the tendon torques on the
        actuated joints): Pinocchio's closed-loop dynamics with Baumgarte stabilisation."""
        return pin.constraintDynamics(
            self._model, self._data, q, v, self._torque_full, self._constraints, self._constraint_data, self._settings
        )

    def _substep(self, torque: FloatArray) -> None:
        """One integration step: velocity Verlet in kick-drift-kick form.

        Half kick of the velocities with the forces at the start (links: the accelerations from the
        closed-loop dynamics; motors: command, tendon and friction), a drift of the positions over
        the full step (q by ``pin.integrate``, on the joint manifold), the forces at the new
        positions, the second half kick. Positions advance by dt v + dt^2 a / 2, so the loop residual
        gains no dt^2 term (J a = -gamma cancels the curvature term). One dynamics evaluation per
        step, at the new positions and a predicted end velocity (tendon dampers and Coriolis forces
        depend on it; they are not stiff), reused as the next step's start.

        Friction is set-valued, applied as impulses in the motors' kicks (time stepping, as in
        Moreau's sweeping process): the speed the other torques alone would reach in the half step
        is reduced by at most the friction impulse (the slip level at that speed, the stiction level
        near rest), never past zero, so a motor whose drive torque stays below stiction sticks
        exactly and friction never reverses a motion. The kicks book the input work and the
        friction loss exactly (J/2 (w1^2 - w0^2) = impulse x mean speed); tendon damping losses are
        integrated by the trapezoidal rule. The arithmetic is compiled (:mod:`obr_pin.sim._kernels`).
        """
        dt = self._substep_dt
        drive, friction, links, motors = self._drive, self._friction, self._work_links, self._work_motors
        if not self._start_valid:
            self._start_loss = _kernels.tendons(
                self._q, self._v, self._motor_angle, self._motor_speed, self._axes, drive, self._torque_full,
                self._tendon,
            )  # fmt: skip
            np.copyto(self._link, self._dynamics(self._q, self._v))
            self._start_valid = True
        _kernels.first_half(
            self._v, self._link, self._motor_angle, self._motor_speed, self._tendon, torque, dt, drive, friction,
            links, motors, self._energy,
        )  # fmt: skip
        q = pin.integrate(self._model, self._q, links[1])
        end_loss = _kernels.tendons(
            q, links[2], motors[0], motors[2], self._axes, drive, self._torque_full, motors[3]
        )  # fmt: skip
        link = self._dynamics(q, links[2])
        _kernels.second_half(
            links, link, motors, torque, dt, drive, friction, self._v, self._motor_speed, self._energy
        )  # fmt: skip
        self._energy[2] += 0.5 * dt * (self._start_loss + end_loss)
        np.copyto(self._link, link)
        np.copyto(self._motor_angle, motors[0])
        np.copyto(self._tendon, motors[3])
        self._start_loss = end_loss
        self._q = q
        self._keep_closed()

    def _keep_closed(self) -> None:
        """Pull q back to the loops with one Newton step on the passive joints, after every step.

        The residual at the new q comes for free from the constraint data of the dynamics just
        evaluated there (its largest value is kept in ``step_excursion``: the integration step's own
        error, ~dt^3, a few nanometres at 1 ms from the tendon modes near 100 Hz, ~1e-10 m at 0.25 ms).
        The Newton step uses the pseudo-inverse of the passive constraint block from a recent pose
        (refreshed every 50 periods, or when :meth:`_check_closed` finds it stale), which contracts
        the residual by orders of magnitude; the accelerations just computed at the unpulled q differ
        from those at the pulled one by that relative nanometre. A residual above 1e-6 m (a step the
        pull-back could not absorb) gets a full projection of q and v instead.
        """
        loop = self.robot.loop
        front, back, needle = self._constraint_data_list
        residual = self._residual  # = loop.residual(q) without another kinematics pass (tested)
        _kernels.loop_residual(
            front.oMc1.rotation, front.contact_placement_error.linear, back.oMc1.rotation,
            back.contact_placement_error.linear, needle.contact_placement_error.vector, residual,
        )  # fmt: skip
        if self._closure is None or self._ticks - self._closure_tick >= 50:
            self._refresh_closure()
        assert self._closure is not None
        size = _kernels.pull_step(residual, self._closure.pseudo_inverse, self._passive_v, self._pull)
        if size > self.step_excursion:
            self.step_excursion = size
        if size <= 1e-13:
            return
        if not math.isfinite(size):
            self._crash = "the simulation diverged: the loop residual is not finite"
            return
        if size > 1e-6:
            self._q = loop.project(self._q, tol=1e-14)
            self._refresh_closure()
            assert self._closure is not None
            self._v = self._closure.basis @ self._v[self._axes]
            self._start_valid = False
            return
        self._q = pin.integrate(self._model, self._q, self._pull)

    def _refresh_closure(self) -> None:
        closure = self.robot.loop.closure_basis(self._q)
        self._closure = closure._replace(pseudo_inverse=np.ascontiguousarray(closure.pseudo_inverse))
        self._closure_tick = self._ticks

    def _check_closed(self) -> None:
        """Measure the loop residual of the state itself (forward kinematics; every 10 periods):
        ``drift`` keeps its largest value. Should the pulled-back state still be open by more than
        1e-10 m (a stale pseudo-inverse), Newton steps with a fresh one close it."""
        loop = self.robot.loop
        for _ in range(3):
            residual = loop.residual(self._q)
            size = float(np.max(np.abs(residual)))
            if size > self.drift:
                self.drift = size
            if size <= 1e-10:
                return
            self._refresh_closure()
            assert self._closure is not None
            _kernels.pull_step(residual, self._closure.pseudo_inverse, self._passive_v, self._pull)
            self._q = pin.integrate(self._model, self._q, self._pull)
            self._start_valid = False

    def _check_limits(self) -> None:
        """A mechanical stop reached (an axis, a rhombus opening, a gimbal, the needle's ends) is a crash."""
        q = self._q
        if _kernels.within(q, *self._checked):
            return
        theta = q[self._axes]
        lower, upper = self._theta_limits
        for i in range(5):
            if not lower[i] <= theta[i] <= upper[i]:
                self._crash = (
                    f"axis {i + 1} hit its mechanical stop at {math.degrees(theta[i]):.2f} deg "
                    f"(limits {math.degrees(lower[i]):.1f}..{math.degrees(upper[i]):.1f} deg) "
                    f"at {math.degrees(self._v[self._axes][i]):.1f} deg/s"
                )
                return
        low, high = self._passive_limits
        values = q[self._passive_index]
        outside = (values < low) | (values > high)
        if np.any(outside):
            i = int(np.argmax(outside))
            self._crash = (
                f"passive joint {self._passive_names[i]} reached its stop at {values[i]:.4f} "
                f"(range {low[i]:.4f}..{high[i]:.4f}; rad, or m for the needle slide)"
            )

    # ------------------------------------------------------------------ running
    def run(
        self,
        controller: Controller,
        reference: Callable[[float], npt.ArrayLike] | npt.ArrayLike,
        duration: float,
        *,
        progress: bool = True,
        tip_every: int = 20,
        stream: TextIO | None = None,
        save_to: str | os.PathLike[str] | None = None,
        checkpoint_every: float = 10.0,
    ) -> Log:
        """Run ``controller`` against ``reference`` for ``duration`` [s] from the current state.

        Args:
            controller: ``update(t, measured_theta, reference) -> motor_torque``.
            reference: a function of t [s] returning theta_ref (5,) [rad], or an array (N, 5)
                sampled at the control period (held at its last row beyond its end).
            duration: robot time [s].
            progress: report progress (percent, real-time factor) on ``stream`` (stderr).
            tip_every: log the needle tips every this many samples (default: 50 Hz at 1 kHz; the
                measured tip needs the nominal robot's closure, ~45 us, a tenth of a period at
                every sample).
            stream: where progress goes (default stderr).
            save_to: if given, the log is saved there (``Log.save``) every ``checkpoint_every``
                seconds of robot time, at the end, and if the run is interrupted (Ctrl-C) or fails,
                so that a long run loses at most one checkpoint interval.
            checkpoint_every: robot time between checkpoints [s].

        Returns:
            The :class:`~obr_pin.sim.log.Log`; if the robot crashed, the log ends there and says why.
        """
        if self._crash is not None:
            raise PlantCrashedError(f"the robot crashed at t = {self.time:.3f} s and must be reset: {self._crash}")
        seconds = positive_number(duration, "duration", "in seconds")
        samples = math.floor(seconds / self.control_period + 0.5)
        if samples < 1:
            raise InputError(f"duration {seconds} s is shorter than one control period ({self.control_period} s)")
        table = None if callable(reference) else _reference_table(reference)
        nominal_robot = load(**dict[str, Any](self.nominal_params.model_overrides))
        log = Log.allocate(samples, tip_every=tip_every)
        self._describe_run(log)
        encoder = self.encoder_angles()
        out = stream if stream is not None else sys.stderr
        started = time.perf_counter()
        checkpoint = max(1, round(checkpoint_every / self.control_period))
        setup = _RunSetup(controller, reference, table, samples, log, nominal_robot, tip_every, checkpoint, save_to)
        try:
            # one BLAS thread: threads spinning up for 12 x 10 matrices cost milliseconds on a busy machine
            with threadpool_limits(1):
                self._run_loop(setup, encoder, progress, out, started)
        finally:
            if progress:
                out.write("\n")
        self._describe_run(log)
        if log.t.size:
            log.metadata["over_nominal_axes"] = [int(i) + 1 for i in np.flatnonzero(log.over_nominal())]
        if save_to is not None:
            log.save(save_to)
        return log

    def _describe_run(self, log: Log) -> None:
        log.metadata.update(
            {
                "parameters": self.params.name,
                "parameters_text": self.params.describe(),
                "model_overrides": dict(self.params.model_overrides),  # the robot, for Viewer.animate's check
                "seed": self.seed,
                "control_period": self.control_period,
                "substeps": self.substeps,
                "drift_max_m": self.drift,
                "step_excursion_max_m": self.step_excursion,
                "crash": self._crash,
                "peak_torque": self.params.peak_torque.tolist(),
                "nominal_torque": self.params.nominal_torque.tolist(),
            }
        )

    def _run_loop(self, setup: _RunSetup, encoder: FloatArray, progress: bool, out: TextIO, started: float) -> int:
        """The sampling loop of :meth:`run`; returns the number of samples done."""
        controller, reference, table, samples, log = (
            setup.controller,
            setup.reference,
            setup.table,
            setup.samples,
            setup.log,
        )
        nominal_robot, tip_every, checkpoint, save_to = (
            setup.nominal_robot,
            setup.tip_every,
            setup.checkpoint,
            setup.save_to,
        )
        duration = samples * self.control_period
        axes = self._axes
        k = 0
        try:
            for k in range(samples):
                t = self.time
                measured = self.measured_theta(encoder)
                if table is not None:
                    ref = table[min(k, len(table) - 1)]
                else:
                    ref = _command(reference(t), name="reference")  # type: ignore[operator]
                command = _command(controller.update(t, measured.copy(), ref.copy()))  # it may not edit the log
                log.record(k, t, ref, measured, self._q[axes], self._v[axes], self._motor_angle, command)
                if k % tip_every == 0:
                    try:
                        estimated = nominal_robot.needle_tip(measured, check_limits=False)
                    except ObrPinError:  # the encoders may show a pose the nominal model cannot close
                        estimated = np.full(3, np.nan)
                    log.record_tip(k // tip_every, t, self.needle_tip(), estimated)
                encoder = self._advance(command)  # checked above; a crash ends the loop below
                log.record_applied(k, self._applied, self._saturated)
                if self._crash is not None:
                    log.truncate(k + 1, crash=self._crash)
                    break
                if progress and (k + 1) % max(1, samples // 20) == 0:
                    elapsed = time.perf_counter() - started
                    factor = self.time / elapsed
                    out.write(f"\rsimulated {self.time:7.2f} s of {duration:.2f} s  real-time factor {factor:5.1f}x")
                    out.flush()
                if save_to is not None and (k + 1) % checkpoint == 0:
                    self._save_partial(log, k + 1, save_to, "checkpoint: the run went on")
        except BaseException as error:  # keep what was simulated, then let the error through
            if save_to is not None:
                self._save_partial(log, k, save_to, f"interrupted by {type(error).__name__}: {error}")
            raise
        return k + 1

    def _save_partial(self, log: Log, samples: int, path: str | os.PathLike[str], why: str) -> None:
        partial = log.head(samples)
        self._describe_run(partial)
        partial.metadata["partial"] = why
        partial.save(path)


def _count(value: object, name: str, *, low: int) -> int:
    """An integer (not a bool) of at least ``low``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or int(value) < low:
        raise InputError(f"{name} must be an integer >= {low}, not {value!r}")
    return int(value)


def _reference_table(value: object) -> FloatArray:
    """A reference given as samples: a finite real (N, 5) array [rad], N >= 1, copied (the
    controller may not change the caller's table)."""
    raw = np.asarray(value)
    if raw.dtype.kind not in "iuf" or raw.ndim != 2 or raw.shape[0] < 1 or raw.shape[1] != 5:
        raise InputError(
            f"reference must be a function of t or a real (N, 5) array with N >= 1, got {raw.dtype} {raw.shape}"
        )
    table = np.array(raw, dtype=float)
    if not np.all(np.isfinite(table)):
        raise InputError("reference must be finite (it has NaN or infinite entries)")
    return table


def _command(value: npt.ArrayLike, *, name: str = "motor_torque") -> FloatArray:
    return finite_vector(value, 5, name)
