"""The simulated robot's mechanics: closed-chain links behind compliant tendon drives and stops.

State: the links' full configuration q and velocity v (the cut-tree Pinocchio model, 15 joints,
no rotor armature), the motors' angles phi and speeds w (5, motor side). Each tendon drive couples
motor i to link axis i with a link-side torque

    tau_i = k_i (r_i phi_i - theta_i) + c_i (r_i w_i - dtheta_i)

(r the real gear ratio, k, c the tendon's stiffness and damping); the motor obeys
``J_m dw/dt = u - r tau - f(w)`` with f the drive friction (set-valued at rest: a motor sticks
while its drive torque stays below stiction); past a mechanical stop the link meets a compliant,
unilateral stop torque (:func:`obr_pin.sim._kernels.stops`); the links move by
``pin.constraintDynamics`` with these torques on their actuated joints (loop closures with
Baumgarte stabilisation, kept closed by :class:`~obr_pin.sim.closure.LoopKeeper`). Where the
native shim is built (``Mechanics.native``), that call, the constraint Jacobian and the needle tip
run in it (the same Pinocchio algorithms from compiled code), so that the compiled segments of
:mod:`obr_pin.sim.segment` and this Python stepping compute the same numbers.

Integration: velocity Verlet in kick-drift-kick form, ``substeps`` per control period, one
closed-loop dynamics evaluation per step; friction enters the motors' kicks as impulses (time
stepping, exact sticking, no stiff regularisation to resolve), which is what lets the step be as
long as the 1 ms control period (the default; the highest tendon mode, ~130 Hz, is then sampled at
w dt = 0.8, well inside Verlet's stability limit of 2, and its frequency comes out (w dt)^2 / 24 =
3 % high; ``substeps=4`` makes that 0.2 %). The costs of the 1 ms step (tendon-mode damping low,
the broadband energy balance) are pinned by ``tests/sim/test_mechanics.py``; below ~50 Hz the simulation
follows the continuous linearised plant to 0.2 % (tested); where the tendon modes themselves
matter, take ``substeps=4``.

A stop hit faster than its damage speed, a passive joint at its stop (rhombus opening, gimbal, the
needle's ends) or a diverging state is a crash: the mechanics refuse to go on.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from obr_pin.closed_loop.native import constraint_dynamics
from obr_pin.closed_loop.native_model import native_model
from obr_pin.errors import ModelError
from obr_pin.sim import _kernels
from obr_pin.sim._kernels.segment import needle_tip as _native_tip
from obr_pin.sim.closure import CHECK_PERIODS, LoopKeeper
from obr_pin.sim.parameters import PlantParameters

__all__ = ["PROXIMAL_SETTINGS", "Contact", "Mechanics"]

FloatArray = npt.NDArray[np.float64]
_SIDES = {-1: "lower", 1: "upper"}


#: (absolute accuracy, mu, iterations) of the plant's ``pin.ProximalSettings``: the redundant loop
#: rows need the proximal (mu > 0) solve; two iterations reproduce fifty to rounding
#: (``tests/sim/test_mechanics.py``), one leaves a relative 4e-9.
PROXIMAL_SETTINGS = (1e-12, 1e-8, 2)


class Contact(NamedTuple):
    """A stop contact that began."""

    axis: int  # 1-5
    side: int  # -1 lower, +1 upper
    speed: float  # link speed at contact [rad/s]
    t: float  # time since the placement [s]


class Mechanics:
    """The links, tendons, motors and stops of one simulated robot (see the module docstring).

    Args:
        params: the robot.
        period: the control period [s].
        substeps: integration steps per period.
        baumgarte: (Kp [1/s^2], Kd [1/s]) of the loop-closure stabilisation.
    """

    def __init__(
        self, params: PlantParameters, *, period: float, substeps: int, baumgarte: tuple[float, float]
    ) -> None:
        self.params = params
        self.period, self.substeps = period, substeps
        self.dt = period / substeps
        self.robot = params.robot()
        model = self.robot.model
        self.model = model
        self.data = model.createData()
        self._constraints = pin.StdVec_RigidConstraintModel()
        self._constraint_data = pin.StdVec_RigidConstraintData()
        for constraint in self.robot.constraint_models:
            copy = pin.RigidConstraintModel(constraint)
            copy.setBaumgarteCorrectorParameters(pin.BaumgarteCorrectorParameters(*baumgarte))
            self._constraints.append(copy)
            self._constraint_data.append(copy.createData())
        pin.initConstraintDynamics(model, self.data, self._constraints, self._constraint_data)
        layout = [(c.type, c.reference_frame) for c in self._constraints]
        local = pin.ReferenceFrame.LOCAL
        if layout != [(pin.ContactType.CONTACT_3D, local)] * 2 + [(pin.ContactType.CONTACT_6D, local)]:
            raise ModelError(f"the plant expects OBR's loops (two LOCAL points, one LOCAL weld), not {layout}")
        self._settings = pin.ProximalSettings(*PROXIMAL_SETTINGS)
        # the same model and constraints in the native shim (None where it is unavailable): the
        # dynamics call, the constraint Jacobian and the tip from compiled code, so that a period
        # run in Python and one run in the compiled segment loop (obr_pin.sim.segment) are the same
        self.native = native_model(model, list(self._constraints), proximal=PROXIMAL_SETTINGS)
        self.keeper = LoopKeeper(self.robot.loop, self._constraints, self._constraint_data, self.data, self.native)
        self.axes = self.robot.loop.actuated.astype(np.int64)
        self._tip_frame = model.getFrameId("needle_tip")
        # passive joints with stops that end a run: rhombus vertices (openings), gimbals, needle slide
        names = [n for n in model.names[1:] if n not in self.robot.axes and n != "needle_roll"]
        self._passive_names = names
        index = np.array([model.joints[model.getJointId(n)].idx_q for n in names], dtype=np.int64)
        self._passive_checked = (index, model.lowerPositionLimit[index].copy(), model.upperPositionLimit[index].copy())
        p = params
        # rows r, k, c, J_m, s: the drives' gear ratios, tendon stiffness and damping, rotor inertias, and
        # the tendons' slip on their capstans [rad, motor side] (zero unless a fault makes one slip)
        self.drive = np.ascontiguousarray(
            np.vstack(
                [
                    p.drive.gear_ratio,
                    p.drive.tendon_stiffness,
                    p.drive.tendon_damping,
                    p.drive.rotor_inertia,
                    np.zeros(5),
                ]
            )
        )
        self._friction = p.friction.packed
        self._stops = np.ascontiguousarray(
            np.vstack([p.stops.lower, p.stops.upper, p.stops.stiffness, p.stops.damping])
        )
        self._joint_torque = np.zeros(model.nv)
        self._work_links = np.zeros((3, model.nv))  # v_half, displacement, v_predicted
        self._work_motors = np.zeros((4, 5))  # angle, w_half, w_predicted, tendon at the end
        self._end_stop = np.zeros(5)
        self._end_contact = np.zeros(5, dtype=np.int64)
        # a view: constraintDynamics writes the accelerations there
        self._ddq = self.data.ddq if self.native is None else self.native.ddq
        tip = model.frames[self._tip_frame]
        self._tip_parent = int(tip.parentJoint)
        self._tip_placement = np.concatenate([tip.placement.rotation.ravel(order="F"), tip.placement.translation])
        # the state lives in fixed buffers (placements and corrections copy into them), so that the
        # compiled calls of a step take argument tuples built once (attribute lookups cost ~2 us a step)
        nv = model.nv
        self.q, self._q_next, self.v, self._link = np.zeros(nv), np.zeros(nv), np.zeros(nv), np.zeros(nv)
        self.motor_angle, self.motor_speed, self.tendon = np.zeros(5), np.zeros(5), np.zeros(5)
        self.stop_torque, self.contact = np.zeros(5), np.zeros(5, dtype=np.int64)
        self._torque = np.zeros(5)  # the applied motor torques of the period
        # (1 where _link, tendon, stop_torque and the start loss hold the forces at the state, else 0;
        # the dampers' power at the state [W])
        self._start = np.zeros(2)
        self.energy_book = np.zeros(3)  # input work, friction loss, damping loss (tendons and stops) [J]
        links, motors = self._work_links, self._work_motors
        self._v_predicted = links[2]
        self._begin_args = (
            self.q, self.v, self._link, self.motor_angle, self.motor_speed, self.tendon, self._torque, self.dt,
            self.drive, self._friction, self.axes, self._stops, links, motors, self.energy_book, self._q_next,
            self._joint_torque, self._end_stop, self._end_contact,
        )  # fmt: skip
        self._dynamics_args: tuple[object, ...] = (
            model, self.data, self._q_next, self._v_predicted, self._joint_torque, self._constraints,
            self._constraint_data, self._settings,
        )  # fmt: skip
        self._dynamics_call = pin.constraintDynamics
        if self.native is not None:
            self._dynamics_call = constraint_dynamics
            self._dynamics_args = (self.native.handle, self._q_next, self._v_predicted, self._joint_torque)
        self._end_head = (links, self._ddq, motors, self._torque, self.dt, self.drive, self._friction, self.energy_book)
        self._end_tail = (
            self.v, self._link, self.motor_angle, self.motor_speed, self.tendon, self.stop_torque, self._end_stop,
            self.contact, self._end_contact,
        )  # fmt: skip
        one_dof = all(model.joints[j].nq == 1 and model.joints[j].nv == 1 for j in range(1, model.njoints))
        q_probe, v_probe = np.linspace(0.1, 0.9, model.nq), np.linspace(-0.3, 0.4, model.nv)
        if not (one_dof and np.allclose(pin.integrate(model, q_probe, v_probe), q_probe + v_probe, rtol=0, atol=1e-15)):
            raise ModelError("the plant's fused step needs 1-DOF revolute or prismatic joints (q + v = integrate)")

    # ------------------------------------------------------------------ state
    def place(self, q: FloatArray, motor_angle: FloatArray) -> None:
        """Put the robot at rest at the closed ``q`` with the motors at ``motor_angle`` [rad] (faults undone)."""
        self.restore()
        self.q[:] = q
        self.v[:] = 0.0
        self.motor_angle[:] = motor_angle
        for buffer in (self.motor_speed, self.tendon, self.stop_torque, self.contact, self._link, self.energy_book):
            buffer[:] = 0
        self._start[:] = 0.0
        self.crash: str | None = None
        self.crash_axis: int | None = None  # 1-5 when an axis's stop was hit too fast
        self.contacts: list[Contact] = []  # contacts begun since the caller last emptied the list
        self.keeper.reset()
        self.tick = 0

    @property
    def slip(self) -> FloatArray:
        """How far each tendon has slipped on its capstan [rad, motor side] (a copy)."""
        return self.drive[4].copy()

    def slip_tendon(self, axis: int, angle: float) -> None:
        """Let the tendon of ``axis`` (0-4) slip by ``angle`` [rad, motor side] (a fault)."""
        self.drive[4, axis] += angle
        self._start[0] = 0.0

    def block(self, axis: int, lower: float, upper: float) -> None:
        """Stops for ``axis`` (0-4) at [lower, upper] [rad] (a fault: an obstacle blocking the link)."""
        self._stops[0, axis], self._stops[1, axis] = lower, upper
        self._start[0] = 0.0

    def restore(self) -> None:
        """Undo faults: the drawn stops, no tendon slip."""
        s = self.params.stops
        self._stops[0], self._stops[1] = s.lower, s.upper
        self.drive[4] = 0.0
        self._start[0] = 0.0

    @property
    def theta(self) -> FloatArray:
        """True link angles [rad] (a copy)."""
        return self.q[self.axes]

    @property
    def dtheta(self) -> FloatArray:
        """True link speeds [rad/s] (a copy)."""
        return self.v[self.axes]

    def energy(self) -> float:
        """Total mechanical energy [J]: links (kinetic + gravity), motors' kinetic, tendons' and stops' elastic."""
        links = pin.computeKineticEnergy(self.model, self.data, self.q, self.v)
        links += pin.computePotentialEnergy(self.model, self.data, self.q)
        d, s = self.params.drive, self.params.stops
        stretch = d.gear_ratio * (self.motor_angle - self.slip) - self.theta
        theta = self.theta
        past = np.maximum(s.lower - theta, 0.0) + np.maximum(theta - s.upper, 0.0)
        return float(
            links
            + 0.5 * d.rotor_inertia @ self.motor_speed**2
            + 0.5 * d.tendon_stiffness @ stretch**2
            + 0.5 * s.stiffness @ past**2
        )

    def needle_tip(self) -> FloatArray:
        """True needle tip [m, {B}]."""
        if self.native is not None:
            tip = np.empty(3)
            _native_tip(self.native.handle, self.q, self.native.placements, self._tip_parent, self._tip_placement, tip)
            return tip
        pin.forwardKinematics(self.model, self.data, self.q)
        return pin.updateFramePlacement(self.model, self.data, self._tip_frame).translation.copy()

    # ------------------------------------------------------------------ stepping
    def advance(self, torque: FloatArray) -> None:
        """One control period under the applied motor torques ``torque`` (5,) [N m]."""
        self._torque[:] = torque
        self.begin_period()
        for _ in range(self.substeps):
            self._substep()
            if self.crash is not None:
                return
        self.tick += 1
        if not _kernels.within(self.q, *self._passive_checked):
            self.crash = self._passive_crash()
            return
        self.end_period()

    def begin_period(self) -> None:
        """Before a period's steps: the loop keeper's pseudo-inverses refreshed at the state where due
        (every REFRESH_PERIODS periods; the dynamics call at the state fills the constraint data the
        refresh reads)."""
        if self.keeper.refresh_needed(self.tick):
            self._dynamics(self.q, self.v)
            self.keeper.refresh(self.q, self.tick)

    def end_period(self) -> None:
        """After a period (its tick counted): the loop check every CHECK_PERIODS periods."""
        if self.tick % CHECK_PERIODS == 0:
            q, changed = self.keeper.check(self.q, self.tick)
            if changed:
                self.q[:] = q
                self._start[0] = 0.0

    def segment_arguments(self) -> tuple[object, ...] | None:
        """The mechanics' arrays for :func:`obr_pin.sim._kernels.segment.run_segment` (its ``mech``
        tuple; live: the kernel advances this state), or None without the native shim."""
        if self.native is None:
            return None
        links, motors = self._work_links, self._work_motors
        return (
            self.native.handle, self.q, self.v, self._link, self.motor_angle, self.motor_speed, self.tendon,
            self.stop_torque, self.contact, self._torque, self.dt, self.substeps, self.drive, self._friction,
            self.axes, self._stops, links, motors, self.energy_book, self._q_next, self._joint_torque,
            self._end_stop, self._end_contact, self._ddq, self._start, *self._passive_checked,
        )  # fmt: skip

    def tip_arguments(self) -> tuple[object, ...] | None:
        """(placements, parent joint, placement in it) of the needle tip for the compiled loop, or None
        without the native shim."""
        if self.native is None:
            return None
        return self.native.placements, self._tip_parent, self._tip_placement

    def _forces(self, q: FloatArray, v: FloatArray, motor_angle: FloatArray, motor_speed: FloatArray,
                tendon: FloatArray, stop_torque: FloatArray, contact: npt.NDArray[np.int64]) -> float:  # fmt: skip
        """Tendon and stop torques at a state onto ``_joint_torque``; returns the dampers' power [W]."""
        lost = _kernels.tendons(q, v, motor_angle, motor_speed, self.axes, self.drive, self._joint_torque, tendon)
        return lost + _kernels.stops(q, v, self.axes, self._stops, self._joint_torque, stop_torque, contact)

    def accelerations(self, q: FloatArray, v: FloatArray, joint_torque: FloatArray) -> FloatArray:
        """The links' accelerations (nv,) at (q, v) under joint torques (nv,) [N m]: the plant's own
        closed-loop dynamics call (its settings, its Baumgarte gains; it fills the constraint data the
        loop keeper reads). Does not change the state."""
        np.copyto(self._joint_torque, joint_torque)
        return self._dynamics(q, v).copy()

    def _dynamics(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """The links' accelerations (nv,) under ``_joint_torque``: Pinocchio's closed-loop dynamics
        (a view of the dynamics' data)."""
        if self.native is not None:
            constraint_dynamics(self.native.handle, q, v, self._joint_torque)
            return self._ddq
        return pin.constraintDynamics(
            self.model, self.data, q, v, self._joint_torque, self._constraints, self._constraint_data, self._settings
        )

    def _substep(self) -> None:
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
        friction loss exactly (J/2 (w1^2 - w0^2) = impulse x mean speed); the dampers' losses are
        integrated by the trapezoidal rule. The arithmetic is compiled (:mod:`obr_pin.sim._kernels`).
        """
        start = self._start
        if start[0] == 0.0:
            start[1] = self._forces(
                self.q, self.v, self.motor_angle, self.motor_speed, self.tendon, self.stop_torque, self.contact
            )
            self._link[:] = self._dynamics(self.q, self.v)
            start[0] = 1.0
        end_loss = _kernels.begin_step(*self._begin_args)
        self._dynamics_call(*self._dynamics_args)
        changed = _kernels.end_step(*self._end_head, start[1], end_loss, *self._end_tail)
        start[1] = end_loss
        if changed:
            self._contact_changed()
        q, crash, projected = self.keeper.after_step(self._q_next, self.v, self.tick)
        self.q[:] = q  # the pulled-back positions (or a full projection's)
        if crash is not None:
            self.crash = crash
        if projected:
            self._start[0] = 0.0

    def _contact_changed(self) -> None:
        """Contacts that began this step: a crash if faster than the stops allow."""
        speeds = self.v[self.axes]
        limit = self.params.stops.damage_speed
        time = (self.tick + 1) * self.period
        for i in np.flatnonzero(self._end_contact != self.contact):
            side = int(self._end_contact[i])
            if side != 0 and self.contact[i] == 0:
                speed = float(speeds[i])
                self.contacts.append(Contact(int(i) + 1, side, speed, time))
                if abs(speed) > limit:
                    self.crash_axis = int(i) + 1
                    self.crash = (
                        f"axis {i + 1} hit its {_SIDES[side]} stop at {math.degrees(abs(speed)):.1f} deg/s "
                        f"(the stop and tendon are damaged above {math.degrees(limit):.1f} deg/s)"
                    )
        np.copyto(self.contact, self._end_contact)

    def _passive_crash(self) -> str:
        index, low, high = self._passive_checked
        values = self.q[index]
        if not np.all(np.isfinite(values)):
            return "the simulation diverged: a joint angle is not finite"
        outside = (values < low) | (values > high)
        i = int(np.argmax(outside))
        return (
            f"passive joint {self._passive_names[i]} reached its stop at {values[i]:.4f} "
            f"(range {low[i]:.4f}..{high[i]:.4f}; rad, or m for the needle slide)"
        )
