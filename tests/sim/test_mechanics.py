"""The simulated robot's mechanics: equilibrium, power balance, friction, tendon resonances, the
linearisation, loop closure in position and velocity."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy import signal
from sim_helpers import gravity_hold, hold_pd

from obr_pin.experiment import HeldReference
from obr_pin.sim import Plant
from obr_pin.sim.parameters import THESIS_ANTIRESONANCE_HZ


def test_static_equilibrium_under_gravity_feed_forward(built) -> None:
    plant = Plant(built, seed=1)
    theta0 = plant.robot.home + np.deg2rad([3.0, -2.0, -4.0, 2.0, -3.0])
    hold = gravity_hold(plant, theta0)
    plant.reset(theta0, held_command=hold)  # the DAQ already holds the torque (one-sample delay)
    for _ in range(500):
        plant.step(hold)
    np.testing.assert_allclose(plant.theta, theta0, atol=1e-9)  # equilibrium kept to rounding
    assert np.max(np.abs(plant.dtheta)) < 1e-8


def test_power_balance(built) -> None:
    """Input work = energy change + dissipation (dampers, friction), over 1 s of motion."""
    plant = Plant(built, seed=1)
    hold = gravity_hold(plant, plant.robot.home)
    plant.reset(plant.robot.home, held_command=hold)
    start = plant.energy()
    for k in range(1000):
        plant.step(hold + 0.01 * np.sin(2 * np.pi * 3 * k * 1e-3) * np.array([1, -1, 1, 1, -1]))
    balance = plant.work_in - (plant.energy() - start) - plant.dissipated
    # velocity Verlet at 1 ms, friction impulses booked exactly, damping by the trapezoidal rule:
    # measured 4e-4 of the work done
    assert abs(balance) < 2e-3 * abs(plant.work_in)
    assert plant.dissipated > 0.1 * plant.work_in


def test_power_balance_under_broadband_excitation(built) -> None:
    """A 7 Hz square wave of torque rings the ~100 Hz tendon modes: with 4 steps a period the
    balance closes to 0.1 % of the work (0.2 % without friction); at the default 1 ms step to 1.5 %
    (the modes' damping is 14 % low there)."""
    for params, substeps, bound in ((built, 4, 1e-3), (built.without_friction(), 4, 2e-3), (built, 1, 1.5e-2)):
        plant = Plant(params, seed=1, substeps=substeps)
        hold = gravity_hold(plant, plant.robot.home)
        plant.reset(plant.robot.home, held_command=hold)
        start = plant.energy()
        for k in range(1000):
            square = 0.01 * np.sign(np.sin(2 * np.pi * 7 * k * 1e-3 + 0.1))
            plant.step(hold + square * np.array([1, -1, 1, 1, -1]))
        balance = plant.work_in - (plant.energy() - start) - plant.dissipated
        assert abs(balance) < bound * plant.work_in, (substeps, balance / plant.work_in)


def test_friction_sticks_below_stiction_and_slips_above(built) -> None:
    """Set-valued friction: a motor whose extra torque stays below its stiction level does not move
    at all (exact sticking, not a slow creep), one above it accelerates; the other motors, loaded
    only through the links, stay stuck."""
    plant = Plant(built, seed=1)
    home = plant.robot.home
    hold = gravity_hold(plant, home)
    for fraction, moves in ((0.8, False), (1.3, True)):
        plant.reset(home, held_command=hold)
        start = plant.motor_angle
        push = hold + fraction * built.friction.stiction[0, 0] * np.eye(5)[0]
        for _ in range(200):
            plant.step(push)
        moved = plant.motor_angle - start
        assert np.all(moved[1:] == 0.0)
        assert (moved[0] > 0.1) if moves else (moved[0] == 0.0)


def test_sliding_friction_is_the_law_at_the_sliding_speed(built) -> None:
    """A motor sliding at w under a constant drive torque equal to its friction f(w) keeps w through
    a kick: the impulse is taken at the speed after it (backward Euler), so steady sliding shows the
    law itself, with no bias from the step size."""
    from obr_pin.sim import _kernels

    plant = Plant(built, seed=1)
    half_step = 0.5 * plant.control_period
    for w in (0.5, 2.0, -3.0, 40.0, -60.0):  # motor side [rad/s]
        speed = np.full(5, w)
        torque = np.array([np.sign(w) * built.friction.axis_level(i, w) for i in range(5)])
        after, energy = np.zeros(5), np.zeros(2)
        drive = plant.mechanics.drive
        _kernels.motor_kick(speed, torque, np.zeros(5), half_step, drive, built.friction.packed, after, energy)
        np.testing.assert_allclose(after, speed, rtol=1e-10)  # the slide solver's 1e-12, with margin


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_kick_solves_backward_euler_near_the_stiction_threshold_too(built, seed: int) -> None:
    """Kicks whose free speed lies just past the stiction impulse (where the slip level at a slow
    slide exceeds the stiction level by the viscous part, and a plain fixed-point iteration
    overshoots past rest) and far past it: the motor sticks exactly when |free| <= h F_s / J,
    otherwise its new speed w1, of free's sign, solves J (w1 - free) = -h f(w1) to the solver's
    1e-12 relative."""
    from obr_pin.sim import _kernels

    rng = np.random.default_rng(seed)
    plant = Plant(built, seed=1)
    drive, packed, friction = plant.mechanics.drive, built.friction.packed, built.friction
    half_step = 0.5 * plant.control_period
    compliance = half_step / drive[3]  # h / J per axis
    for _ in range(400):
        side = rng.choice([1.0, -1.0], 5)
        threshold = compliance * np.where(side > 0, friction.stiction[:, 0], friction.stiction[:, 1])
        margin = np.where(rng.random(5) < 0.5, rng.uniform(-0.02, 0.05, 5), rng.uniform(0.0, 50.0, 5))
        free = side * threshold * (1.0 + margin)
        speed = rng.normal(0.0, 5.0, 5)
        torque = drive[3] * (free - speed) / half_step  # no tendon torque: free is w0 + h u / J
        after, energy = np.zeros(5), np.zeros(2)
        _kernels.motor_kick(speed, torque, np.zeros(5), half_step, drive, packed, after, energy)
        np.testing.assert_allclose(speed + half_step * torque / drive[3], free, rtol=1e-12)
        for i in range(5):
            if abs(free[i]) <= threshold[i] * (1 + 1e-12):
                assert after[i] == 0.0 or abs(abs(free[i]) - threshold[i]) < 1e-12 * threshold[i]
                continue
            assert np.sign(after[i]) == side[i] and after[i] != 0.0
            residual = after[i] - free[i] + side[i] * compliance[i] * friction.axis_level(i, after[i])
            assert abs(residual) <= 1e-12 * abs(free[i]) + 1e-13, (i, free[i], after[i], residual)


def test_friction_levels_off_with_speed(built) -> None:
    friction = built.friction
    slow, fast, faster = (friction.torque(np.full(5, w)) for w in (5.0, 200.0, 400.0))
    assert np.all(fast > slow)
    assert np.all(faster - fast < 0.1 * (fast - slow))  # grows little beyond saturation
    assert np.all(friction.torque(np.full(5, -200.0)) < 0.0)
    fast_w = np.array([0.5, -0.8, 3.0, -20.0, 60.0])
    levels = [friction.axis_level(i, w) for i, w in enumerate(fast_w)]
    assert np.all(np.abs(fast_w) >= 10 * friction.regularisation_speed)  # tanh(10) = 1 - 4e-9
    np.testing.assert_allclose(np.abs(friction.torque(fast_w)), levels, rtol=1e-8)
    assert all(friction.axis_level(i, 0.0) == friction.stiction[i, 0] for i in range(5))


def test_linearised_tendon_resonances_are_where_drawn(built) -> None:
    plant = Plant(built, seed=1)
    frequencies = np.linspace(1.0, 150.0, 3000)
    for axis in range(5):
        drawn = np.sqrt(built.drive.tendon_stiffness[axis] / np.diag(plant.robot.mass_matrix(plant.robot.home))[axis])
        target = drawn / (2 * np.pi)
        response = np.abs(plant.linearised_frf(frequencies, axis, gravity=False))
        normalised = response * (2 * np.pi * frequencies) ** 2  # 1 / J for a pure inertia
        minimum = frequencies[np.argmin(normalised[frequencies < 2.5 * target])]
        assert minimum == pytest.approx(target, rel=0.05), axis  # the one-axis rule, coupling ignored
        assert abs(minimum / THESIS_ANTIRESONANCE_HZ[axis] - 1.0) < 0.2  # around the thesis's 30/12 Hz
        low = normalised[frequencies < 0.3 * target]
        assert np.max(low) / np.min(low) < 1.4  # within 3 dB of pure inertia well below it


def test_the_simulated_plant_matches_its_linearisation(built) -> None:
    """A small 1-40 Hz chirp on each motor from rest (frictionless drives): the motor angle of the
    1 ms simulation follows the continuous linearised model (exact ZOH response, scipy) to 0.5 % RMS
    (integration error at 1 ms plus the nonlinearity at this amplitude)."""
    params = built.without_friction()
    plant = Plant(params, seed=1)
    home = plant.robot.home
    hold = gravity_hold(plant, home)
    linear = plant.linearised()
    n = 10
    state = np.block(
        [
            [np.zeros((n, n)), np.eye(n)],
            [-np.linalg.solve(linear.inertia, linear.stiffness), -np.linalg.solve(linear.inertia, linear.damping)],
        ]
    )
    steps = 600
    t = np.arange(steps) * plant.control_period
    for axis in range(5):
        plant.reset(home, held_command=hold)
        chirp = (1e-4 if axis < 2 else 2e-4) * signal.chirp(t, 1.0, t[-1], 40.0)  # [N m], motor side
        start = plant.motor_angle
        simulated = [np.zeros(5)]
        for k in range(steps - 1):
            plant.step(hold + chirp[k] * np.eye(5)[axis])
            simulated.append(plant.motor_angle - start)
        force = np.zeros((steps, n))
        force[1:, 5 + axis] = chirp[:-1]  # command k acts during period k + 1 (the DAQ's delay)
        output = np.zeros((5, 2 * n))
        output[:, 5:n] = np.eye(5)
        model = signal.StateSpace(
            state, np.vstack([np.zeros((n, n)), np.linalg.inv(linear.inertia)]), output, np.zeros((5, n))
        )
        _, expected, _ = signal.lsim(model, force, t, interp=False)
        error = np.array(simulated)[:, axis] - expected[:, axis]
        assert np.sqrt(np.mean(error**2) / np.mean(expected[:, axis] ** 2)) < 5e-3, axis


@pytest.mark.parametrize("frictionless", [False, True])
def test_loops_stay_closed_in_position_and_velocity(built, design_robot, frictionless: bool) -> None:
    """20 s of motion (5 deg sines on all axes), with and without friction: the state's loops never
    open by 1e-9 m and the velocity never leaves the loops' tangent space by 1e-9 m/s (the velocity
    projection after every step; without it |J v| reached 1e-3 m/s and a frictionless run drifted
    to 3e-8 m). Each 1 ms step's own error (a few nm, from the ~100 Hz tendon modes) is pulled back
    at once."""
    params = built.without_friction() if frictionless else built
    plant = Plant(params, seed=1)
    home = plant.design_conversion().theta(plant.counts)
    reference = _Sines(home)
    plant.run(hold_pd(plant, design_robot), reference, 20.0)
    truth = plant.last_truth
    assert truth is not None and truth.crash is None
    assert truth.facts["drift_max_m"] < 1e-9  # the state, measured every 50 periods (CHECK_PERIODS)
    assert truth.facts["step_excursion_max_m"] < 2e-8  # within a step, before the pull-back
    # what one step leaves before its projection: its own error (the end kick uses accelerations at a
    # predicted velocity), ~1e-6 m/s at 1 ms, removed at once rather than accumulated
    assert truth.facts["velocity_error_max"] < 1e-5
    q, v = plant.q, plant.v
    residual, jacobian = plant.robot.loop.residual_and_jacobian(q)
    assert np.max(np.abs(residual)) < 1e-10
    assert np.max(np.abs(jacobian @ v)) < 1e-9  # the final state's velocity, projected


class _Sines:
    """5 deg sines about a pose (picklable, unlike a lambda)."""

    def __init__(self, centre: np.ndarray) -> None:
        self.centre = centre

    def __call__(self, t: float) -> np.ndarray:
        return self.centre + np.deg2rad(5) * np.sin(2 * t)


def test_the_loop_residual_is_read_as_the_model_defines_it(built) -> None:
    """The compiled residual from the constraint data equals ClosedLoopModel.residual, off the loops."""
    plant = Plant(built, seed=1)
    mechanics, rng = plant.mechanics, np.random.default_rng(5)
    for _ in range(5):
        q = plant.q + rng.normal(0.0, 1e-4, plant.q.size)
        mechanics.accelerations(q, rng.normal(0.0, 0.1, plant.v.size), np.zeros(plant.v.size))
        np.testing.assert_allclose(
            mechanics.keeper.residual_from_dynamics(), plant.robot.loop.residual(q), rtol=0, atol=1e-15
        )


def test_two_proximal_iterations_solve_the_closed_loop_dynamics(built) -> None:
    """The plant's constraintDynamics settings (2 proximal iterations) against 50, on random states of
    the loops: equal to rounding (relative 1e-12: the KKT solve in double precision)."""
    plant = Plant(built, seed=1)
    robot, rng, mechanics = plant.robot, np.random.default_rng(11), plant.mechanics
    converged = pin.ProximalSettings(1e-14, 1e-8, 50)
    constraints = pin.StdVec_RigidConstraintModel()
    for c in robot.constraint_models:  # the plant's loops with its Baumgarte gains (Plant's default)
        copy = pin.RigidConstraintModel(c)
        copy.setBaumgarteCorrectorParameters(pin.BaumgarteCorrectorParameters(400.0, 40.0))
        constraints.append(copy)
    data = robot.model.createData()
    constraint_data = pin.StdVec_RigidConstraintData()
    for c in constraints:
        constraint_data.append(c.createData())
    pin.initConstraintDynamics(robot.model, data, constraints, constraint_data)
    for _ in range(20):
        q = robot.complete(robot.home + rng.uniform(-0.1, 0.1, 5))
        v = robot.loop.closure_basis(q).basis @ rng.normal(0.0, 1.0, 5)
        torque = rng.normal(0.0, 0.3, plant.v.size)
        fast = mechanics.accelerations(q, v, torque).copy()
        reference = pin.constraintDynamics(robot.model, data, q, v, torque, constraints, constraint_data, converged)
        np.testing.assert_allclose(fast, reference, rtol=0, atol=1e-12 * np.max(np.abs(reference)))


def test_a_held_plant_stays_put(built, design_robot) -> None:
    """Under the design PD the robot holds its power-up pose within its friction band."""
    plant = Plant(built, seed=2)
    conversion = plant.design_conversion()
    start = plant.theta
    plant.run(hold_pd(plant, design_robot, kp=10.0, kd=0.15), HeldReference(conversion.theta(plant.counts)), 1.0)
    assert np.rad2deg(np.max(np.abs(plant.theta - start))) < 1.0  # sag onto the tendons and the PD's band
