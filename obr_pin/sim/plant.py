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
(w dt)^2 / 24 = 3 % high; ``substeps=4`` makes that 0.2 %).

Drift: after every step q is pulled back to the loops by a Newton step on the passive joints,
using the residual the dynamics call has just computed there (``step_excursion`` keeps the
largest: one step's own error, a few nm at 1 ms); every 10 periods the state's own loop residual
is measured by forward kinematics (``drift`` keeps the largest; below 1e-9 m over a minute of
motion, tested, in practice ~1e-12). The loops therefore never open by more than one step's error,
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
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol, TextIO

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from threadpoolctl import threadpool_limits

from obr_pin.closed_loop import ClosureBasis
from obr_pin.errors import InputError, PlantCrashedError
from obr_pin.robot import Robot, load
from obr_pin.sim.log import Log
from obr_pin.sim.parameters import PlantParameters, as_built, nominal
from obr_pin.validation import finite_vector

__all__ = ["Controller", "LinearisedPlant", "Plant"]

FloatArray = npt.NDArray[np.float64]


class Controller(Protocol):
    """Anything with ``update(t, measured_theta, reference) -> motor_torque`` (all (5,), SI)."""

    def update(self, t: float, measured_theta: FloatArray, reference: FloatArray) -> npt.ArrayLike:
        """Motor torques [N m] for time t [s], link angles from the encoders and the reference [rad]."""
        ...


class LinearisedPlant(NamedTuple):
    """``inertia x'' + damping x' + stiffness x = force`` (10 x 10 each; x = link angles, motor
    angles [rad]; see :meth:`Plant.linearised`)."""

    inertia: FloatArray
    damping: FloatArray
    stiffness: FloatArray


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
            damped 20 rad/s correction, slow against the 0.5 ms step; the per-step Newton pull-back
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
        if not (control_period > 0 and math.isfinite(control_period)) or substeps < 1:
            raise InputError(f"control_period must be > 0 and substeps >= 1, not {control_period}, {substeps}")
        self.params = params if params is not None else as_built(seed=seed)
        self.nominal_params = nominal_params if nominal_params is not None else nominal()
        self.seed = seed
        self.control_period = float(control_period)
        self.substeps = int(substeps)
        self._substep_dt = self.control_period / self.substeps
        self.robot: Robot = load(rotor_as_armature=False, **dict[str, Any](self.params.model_overrides))
        model = self.robot.model
        self._model = model
        self._data = model.createData()
        self._constraints = pin.StdVec_RigidConstraintModel()
        self._constraint_data = pin.StdVec_RigidConstraintData()
        for constraint in self.robot.constraint_models:
            copy = pin.RigidConstraintModel(constraint)
            copy.setBaumgarteCorrectorParameters(pin.BaumgarteCorrectorParameters(*baumgarte))
            self._constraints.append(copy)
            self._constraint_data.append(copy.createData())
        pin.initConstraintDynamics(model, self._data, self._constraints, self._constraint_data)
        # references to the data, in a list: iterating the StdVec itself costs ~5 us a time
        self._constraint_data_list = [self._constraint_data[i] for i in range(len(self._constraint_data))]
        self._settings = pin.ProximalSettings(1e-12, 1e-8, 3)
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
        # the limit check reads q once: axes then passive joints (all revolute/prismatic: q index = v index)
        # (q index, lower, upper) on plain floats: a Python loop beats numpy's fancy indexing here
        self._checked = list(
            zip(
                np.concatenate([self._axes, self._passive_index]).tolist(),
                np.concatenate([self._theta_limits[0], self._passive_limits[0]]).tolist(),
                np.concatenate([self._theta_limits[1], self._passive_limits[1]]).tolist(),
                strict=True,
            )
        )
        self._passive_v = self.robot.loop.passive
        self._pull = np.zeros(model.nv)  # the pull-back step (only its passive entries are written)
        p = self.params
        self._drive = (
            p.gear_ratio.tolist(),
            p.tendon_stiffness.tolist(),
            p.tendon_damping.tolist(),
            p.rotor_inertia.tolist(),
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
        self._start: tuple[FloatArray, list[float], float] | None = None  # forces at the current state
        self._closure: ClosureBasis | None = None
        self._closure_tick = 0
        stretch = robot.gravity_torque(theta) / self.params.tendon_stiffness if preload else np.zeros(5)
        self._motor_angle = (theta + stretch) / self.params.gear_ratio
        self._motor_speed = np.zeros(5)
        self._pending = np.zeros(5)
        self._applied = np.zeros(5)
        self._saturated = np.zeros(5, dtype=bool)
        self._zero = self._home / self.params.gear_ratio  # motor angles at the homing pose
        self.time = 0.0
        self._ticks = 0
        self.drift = 0.0  # largest loop residual of the state between periods [m] (checked every 10)
        self.step_excursion = 0.0  # largest loop residual within a step, before the pull-back [m]
        self.work_in = 0.0
        self.dissipated = 0.0
        self._crash: str | None = None
        self._rng = np.random.default_rng(self.seed)
        return self.encoder_angles()

    @property
    def theta(self) -> FloatArray:
        """True link angles [rad]."""
        return self._q[self._axes].copy()

    @property
    def dtheta(self) -> FloatArray:
        """True link speeds [rad/s]."""
        return self._v[self._axes].copy()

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
        counts = np.round((self._motor_angle - self._zero) * self._count_per_rad)
        if self.params.encoder_noise_counts > 0.0:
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
        """The plant linearised at rest at ``theta`` [rad] (default home), friction left out.

        Coordinates x = (theta - theta0, phi - phi0) (links, then motors; rad), forces
        (link torques, motor torques) [N m]: ``inertia x'' + damping x' + stiffness x = force``, with
        the links' mass matrix M and, if ``gravity``, gravity's stiffness dG/dtheta, the motors' J_m,
        and the tendons (k, c) between r phi and theta.
        """
        p, robot = self.params, self.robot
        theta0 = robot.home if theta is None else finite_vector(theta, 5, "theta")
        mass = robot.mass_matrix(theta0)
        step = 1e-6
        gravity_stiffness = np.zeros((5, 5))
        if gravity:
            gravity_stiffness = np.column_stack(
                [
                    (
                        robot.gravity_torque(theta0 + step * e, check_limits=False)
                        - robot.gravity_torque(theta0 - step * e, check_limits=False)
                    )
                    / (2 * step)
                    for e in np.eye(5)
                ]
            )
        r, k, c = np.diag(p.gear_ratio), np.diag(p.tendon_stiffness), np.diag(p.tendon_damping)
        inertia = np.block([[mass, np.zeros((5, 5))], [np.zeros((5, 5)), np.diag(p.rotor_inertia)]])
        stiffness = np.block([[gravity_stiffness + k, -k @ r], [-r @ k, r @ k @ r]])
        damping = np.block([[c, -c @ r], [-r @ c, r @ c @ r]])
        return LinearisedPlant(inertia, damping, stiffness)

    def linearised_frf(
        self, frequencies: npt.ArrayLike, axis: int, *, theta: npt.ArrayLike | None = None, gravity: bool = True
    ) -> npt.NDArray[np.complex128]:
        """Collocated frequency response motor torque -> motor angle of ``axis`` (0-4) [rad/(N m)].

        Of :meth:`linearised` (the other motors unforced). Between the hanging links' pendulum modes
        (1-3 Hz, gone without gravity) and the first antiresonance sqrt(k / J_link) it is close to a
        pure inertia, -1 / (J w^2).
        """
        if axis not in range(5):
            raise InputError(f"axis must be 0-4, not {axis}")
        linear = self.linearised(theta=theta, gravity=gravity)
        force = np.zeros(10)
        force[5 + axis] = 1.0
        omegas = 2 * np.pi * np.asarray(frequencies, dtype=float)
        return np.array(
            [
                np.linalg.solve(-(w**2) * linear.inertia + 1j * w * linear.damping + linear.stiffness, force)[5 + axis]
                for w in omegas
            ]
        )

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
        command = _command(motor_torque)
        peak = self.params.peak_torque
        applied = self._pending
        self._pending = np.clip(command, -peak, peak)  # the drives saturate (flagged in the log)
        self._saturated = np.abs(command) > peak
        self._applied = applied
        applied_list = applied.tolist()
        for _ in range(self.substeps):
            self._substep(applied_list)
        self._ticks += 1
        self.time = self._ticks * self.control_period  # no accumulated rounding
        if self._ticks % 10 == 0:
            self._check_closed()
        self._check_limits()
        return self.encoder_angles()

    def _tendons(
        self, theta: list[float], dtheta: list[float], motor_angle: list[float], motor_speed: list[float]
    ) -> tuple[list[float], float]:
        """Link-side tendon torques [N m] and the power their dampers dissipate [W] at a state.

        On plain floats: for 5 axes that is cheaper than numpy's ~1 us a call."""
        tendon = [0.0] * 5
        lost = 0.0
        for i, (r, k, c) in enumerate(zip(*self._drive[:3], strict=True)):
            rate = r * motor_speed[i] - dtheta[i]
            tendon[i] = k * (r * motor_angle[i] - theta[i]) + c * rate
            lost += c * rate * rate
        return tendon, lost

    def _motor_kick(self, speed: list[float], torque: list[float], tendon: list[float], h: float) -> list[float]:
        """Motor speeds after a half step ``h`` [s] of command, tendon reaction and friction.

        Friction is set-valued (time stepping with impulses, as in Moreau's sweeping process): the
        speed the other torques alone would reach is reduced by at most the friction impulse ``h F``
        (F: the slip level at that speed, the stiction level near rest), and never past zero, so a
        motor whose drive torque stays below stiction sticks exactly and a moving one cannot be
        reversed by friction. Updates the input work and the friction dissipation of the kick
        (the kinetic energy balance J/2 (w1^2 - w0^2) = impulse x mean speed, exactly).
        """
        friction = self.params.friction
        after = [0.0] * 5
        work = lost = 0.0
        for i, (r, inertia) in enumerate(zip(self._drive[0], self._drive[3], strict=True)):
            w0 = speed[i]
            free = w0 + h * (torque[i] - r * tendon[i]) / inertia
            if free != 0.0:
                stop = h * friction.axis_level(i, free) / inertia  # speed the friction impulse can take away
                w1 = free - stop if free > stop else (free + stop if free < -stop else 0.0)
            else:
                w1 = 0.0
            mean = 0.5 * (w0 + w1)
            work += h * torque[i] * mean
            lost += inertia * (free - w1) * mean
            after[i] = w1
        self.work_in += work
        self.dissipated += lost
        return after

    def _link_acceleration(self, q: FloatArray, v: FloatArray, tendon: list[float]) -> FloatArray:
        """The links' accelerations (nv,) under the tendon torques: closed-loop dynamics (Baumgarte)."""
        self._torque_full[self._axes] = tendon
        return pin.constraintDynamics(
            self._model, self._data, q, v, self._torque_full, self._constraints, self._constraint_data, self._settings
        ).copy()

    def _substep(self, torque: list[float]) -> None:
        """One integration step: velocity Verlet in kick-drift-kick form.

        Half kick of the velocities with the forces at the start (links: the accelerations from the
        closed-loop dynamics; motors: command, tendon and friction, :meth:`_motor_kick`), a drift of
        the positions over the full step (q by ``pin.integrate``, on the joint manifold), the forces
        at the new positions, the second half kick. Positions advance by dt v + dt^2 a / 2, so the
        loop residual gains no dt^2 term (J a = -gamma cancels the curvature term). One dynamics
        evaluation per step, at the new positions and a predicted end velocity (the tendon dampers
        and Coriolis forces depend on it; they are not stiff), reused as the next step's start.
        Tendon damping losses are integrated by the trapezoidal rule.
        """
        dt = self._substep_dt
        h = 0.5 * dt
        if self._start is None:
            self._start = self._forces_at(self._q, self._v, self._motor_angle.tolist(), self._motor_speed.tolist())
        link, tendon, damping_loss = self._start
        speed0 = self._motor_speed.tolist()
        half = self._motor_kick(speed0, torque, tendon, h)
        v_half = self._v + h * link
        q = pin.integrate(self._model, self._q, dt * v_half)
        angle = [a + dt * w for a, w in zip(self._motor_angle.tolist(), half, strict=True)]
        predicted_w = [2.0 * b - a for a, b in zip(speed0, half, strict=True)]
        end = self._forces_at(q, v_half + h * link, angle, predicted_w)
        self._v = v_half + h * end[0]
        self._motor_speed = np.array(self._motor_kick(half, torque, end[1], h))
        self.dissipated += h * (damping_loss + end[2])
        self._q, self._motor_angle = q, np.array(angle)
        self._start = end
        self._keep_closed()

    def _forces_at(
        self, q: FloatArray, v: FloatArray, motor_angle: list[float], motor_speed: list[float]
    ) -> tuple[FloatArray, list[float], float]:
        """(link accelerations, tendon torques, tendon damping power) at a state."""
        axes = self._axes
        tendon, lost = self._tendons(q[axes].tolist(), v[axes].tolist(), motor_angle, motor_speed)
        return self._link_acceleration(q, v, tendon), tendon, lost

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
        residual = loop.residual_from_constraint_data(self._constraint_data_list)
        size = float(np.max(np.abs(residual)))
        if size > self.step_excursion:
            self.step_excursion = size
        if size <= 1e-13:
            return
        if size > 1e-6:
            self._q = loop.project(self._q, tol=1e-14)
            self._closure = loop.closure_basis(self._q)
            self._closure_tick = self._ticks
            self._v = self._closure.basis @ self._v[self._axes]
            self._start = None
            return
        if self._closure is None or self._ticks - self._closure_tick >= 50:
            self._refresh_closure()
        assert self._closure is not None
        self._pull[self._passive_v] = -self._closure.pseudo_inverse @ residual
        self._q = pin.integrate(self._model, self._q, self._pull)

    def _refresh_closure(self) -> None:
        self._closure = self.robot.loop.closure_basis(self._q)
        self._closure_tick = self._ticks

    def _check_closed(self) -> None:
        """Measure the loop residual of the state itself (forward kinematics; every 10 periods):
        ``drift`` keeps its largest value. Should the pulled-back state still be open by more than
        1e-11 m (a stale pseudo-inverse), Newton steps with a fresh one close it."""
        loop = self.robot.loop
        for _ in range(3):
            residual = loop.residual(self._q)
            size = float(np.max(np.abs(residual)))
            if size > self.drift:
                self.drift = size
            if size <= 1e-11:
                return
            self._refresh_closure()
            assert self._closure is not None
            self._pull[self._passive_v] = -self._closure.pseudo_inverse @ residual
            self._q = pin.integrate(self._model, self._q, self._pull)
            self._start = None

    def _check_limits(self) -> None:
        """A mechanical stop reached (an axis, a rhombus opening, a gimbal, the needle's ends) is a crash."""
        q = self._q
        values = q.tolist()
        if all(lower <= values[i] <= upper for i, lower, upper in self._checked):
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
        tip_every: int = 10,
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
            tip_every: log the needle tips every this many samples (the measured tip needs the
                nominal robot's closure, ~60 us).
            stream: where progress goes (default stderr).
            save_to: if given, the log is saved there (``Log.save``) every ``checkpoint_every``
                seconds of robot time, at the end, and if the run is interrupted (Ctrl-C) or fails,
                so that a long run loses at most one checkpoint interval.
            checkpoint_every: robot time between checkpoints [s].

        Returns:
            The :class:`~obr_pin.sim.log.Log`; if the robot crashed, the log ends there and says why.
        """
        if not (duration > 0 and math.isfinite(duration)):
            raise InputError(f"duration must be a positive number of seconds, not {duration}")
        samples = round(duration / self.control_period)
        table = None if callable(reference) else np.asarray(reference, dtype=float)
        if table is not None and (table.ndim != 2 or table.shape[1] != 5 or not np.all(np.isfinite(table))):
            raise InputError(f"reference must be a function of t or a finite (N, 5) array, got shape {table.shape}")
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
        k = 0
        try:
            for k in range(samples):
                t = self.time
                measured = self.measured_theta(encoder)
                if table is not None:
                    ref = table[min(k, len(table) - 1)]
                else:
                    ref = _command(reference(t), name="reference")  # type: ignore[operator]
                command = _command(controller.update(t, measured, ref))
                log.record(k, t, ref, measured, self.theta, self.dtheta, self._motor_angle, command)
                if k % tip_every == 0:
                    try:
                        estimated = nominal_robot.needle_tip(measured, check_limits=False)
                    except Exception:  # the encoders may show a pose the nominal model cannot close
                        estimated = np.full(3, np.nan)
                    log.record_tip(k // tip_every, t, self.needle_tip(), estimated)
                encoder = self.step(command)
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


def _command(value: npt.ArrayLike, *, name: str = "motor_torque") -> FloatArray:
    return finite_vector(value, 5, name)
