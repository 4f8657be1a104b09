"""The simulated OBR: equilibrium, power balance, tendon resonances, DAQ effects, determinism, errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy import signal

import obr_pin
from obr_pin.control import JointPD
from obr_pin.errors import InputError, PlantCrashedError
from obr_pin.sim import Log, MotionCapture, Plant, _kernels, as_built, nominal
from obr_pin.sim.parameters import ANTIRESONANCE_HZ


def hold_pd(plant: Plant) -> JointPD:
    """PD on the raw encoder rate with nominal-model gravity feed-forward (what a user would write)."""
    model = obr_pin.load(**dict(plant.nominal_params.model_overrides))
    return JointPD(model, plant.nominal_params.gear_ratio, kp=3.0, kd=0.08, rate_cutoff=None)


@pytest.fixture(scope="module")
def built():
    return as_built(seed=3)


def test_as_built_differs_from_nominal_as_documented(built) -> None:
    design = nominal()
    np.testing.assert_allclose(built.gear_ratio, [0.0874, 0.0877, 0.0752, 0.0917, 0.0878])
    np.testing.assert_allclose(design.gear_ratio, [0.0923, 0.0923, 0.08, 0.0923, 0.0923])
    assert built.model_overrides["stage_z"] == pytest.approx(0.246)
    assert design.model_overrides["stage_z"] == pytest.approx(0.250)
    assert 0.0 < abs(built.model_overrides["needle_offset_x"]) <= np.deg2rad(0.5)
    assert np.all(design.friction.coulomb == 0.0) and np.all(built.friction.coulomb > 0.0)
    # asymmetric in sign
    assert np.all(built.friction.coulomb[:, 0] != built.friction.coulomb[:, 1])
    assert as_built(seed=3).describe() == built.describe()
    assert as_built(seed=4).describe() != built.describe()


def test_friction_levels_off_with_speed(built) -> None:
    slow, fast, faster = (built.friction.torque(np.full(5, w)) for w in (5.0, 200.0, 400.0))
    assert np.all(fast > slow)
    assert np.all(faster - fast < 0.1 * (fast - slow))  # grows little beyond saturation
    assert np.all(built.friction.torque(np.full(5, -200.0)) < 0.0)
    # the plant's slip branch is the law without its ramp: equal to it well beyond w_reg
    fast_w = np.array([0.5, -0.8, 3.0, -20.0, 60.0])
    levels = [built.friction.axis_level(i, w) for i, w in enumerate(fast_w)]
    assert np.all(np.abs(fast_w) >= 10 * built.friction.regularisation_speed)  # tanh(10) = 1 - 4e-9
    np.testing.assert_allclose(np.abs(built.friction.torque(fast_w)), levels, rtol=1e-8)
    assert all(built.friction.axis_level(i, 0.0) == built.friction.stiction[i, 0] for i in range(5))


def test_static_equilibrium_under_gravity_feed_forward(built) -> None:
    plant = Plant(built, seed=1)
    theta0 = plant.robot.home + np.deg2rad([3.0, -2.0, -4.0, 2.0, -3.0])
    plant.reset(theta0)
    hold = built.gear_ratio * plant.robot.gravity_torque(theta0)  # true model, true ratios
    plant.step(hold)  # the first period runs the DAQ's previous (zero) command: start from here
    plant.reset(theta0)
    plant._pending = hold.copy()  # the DAQ already holds the torque (one-sample delay)
    for _ in range(500):
        plant.step(hold)
    np.testing.assert_allclose(plant.theta, theta0, atol=1e-9)
    assert np.max(np.abs(plant.dtheta)) < 1e-8


def test_power_balance(built) -> None:
    """Input work = energy change + dissipation (tendon damping, friction), over 1 s of motion."""
    plant = Plant(built, seed=1)
    plant.reset(plant.robot.home)
    start = plant.energy()
    hold = built.gear_ratio * plant.robot.gravity_torque(plant.robot.home)
    for k in range(1000):
        plant.step(hold + 0.01 * np.sin(2 * np.pi * 3 * k * 1e-3) * np.array([1, -1, 1, 1, -1]))
    balance = plant.work_in - (plant.energy() - start) - plant.dissipated
    # velocity Verlet at 1 ms, friction impulses booked exactly, tendon damping by the trapezoidal
    # rule: measured 4.8e-4 of the work done (1.5e-4 with 2 steps a period, 3.5e-5 with 4)
    assert abs(balance) < 2e-3 * abs(plant.work_in)
    assert plant.dissipated > 0.1 * plant.work_in


def test_friction_sticks_below_stiction_and_slips_above(built) -> None:
    """Set-valued friction: a motor whose extra torque stays below its stiction level does not
    move at all (exact sticking, not a slow creep), one above it accelerates; the other motors,
    loaded only through the links, stay stuck."""
    plant = Plant(built, seed=1)
    home = plant.robot.home
    hold = built.gear_ratio * plant.robot.gravity_torque(home)
    for fraction, moves in ((0.8, False), (1.3, True)):
        plant.reset(home)
        plant._pending = hold.copy()  # the DAQ already holds the gravity torque
        start = plant.motor_angle
        push = hold + fraction * built.friction.stiction[0, 0] * np.eye(5)[0]
        for _ in range(200):
            plant.step(push)
        moved = plant.motor_angle - start
        assert np.all(moved[1:] == 0.0)
        assert (moved[0] > 0.1) if moves else (moved[0] == 0.0)


def test_linearised_tendon_resonances_are_where_chosen(built) -> None:
    plant = Plant(built, seed=1)
    frequencies = np.linspace(1.0, 150.0, 3000)
    for axis in range(5):
        response = np.abs(plant.linearised_frf(frequencies, axis, gravity=False))
        # inertia-like at low frequency: |FRF| ~ 1 / (J w^2); the first antiresonance is a minimum
        normalised = response * (2 * np.pi * frequencies) ** 2
        minimum = frequencies[np.argmin(normalised[frequencies < 2.5 * ANTIRESONANCE_HZ[axis]])]
        assert minimum == pytest.approx(ANTIRESONANCE_HZ[axis], rel=0.2), axis
        low = normalised[frequencies < 0.3 * ANTIRESONANCE_HZ[axis]]
        assert np.max(low) / np.min(low) < 1.4  # within 3 dB of pure inertia well below it
        # with gravity, the hanging links add pendulum modes, all below 3 Hz
        hanging = np.abs(plant.linearised_frf(frequencies, axis)) * (2 * np.pi * frequencies) ** 2
        band = (frequencies > 3.0) & (frequencies < 0.3 * ANTIRESONANCE_HZ[axis])
        if np.any(band):
            assert np.max(hanging[band]) / np.min(hanging[band]) < 2.0


def test_encoder_quantisation_and_saturation(built) -> None:
    plant = Plant(built, seed=1)
    angles = plant.step(np.zeros(5))
    step = 2 * np.pi / built.encoder_counts
    np.testing.assert_allclose(angles / step, np.round(angles / step), atol=1e-9)
    huge = np.array([10.0, -10.0, 10.0, -10.0, 10.0])
    plant.step(huge)
    np.testing.assert_array_equal(plant._pending, np.sign(huge) * built.peak_torque)
    # the nearest count, not a floor: 0.4 and 0.6 of a count from the homing pose
    for fraction, counts in ((0.4, 0), (0.6, 1), (-0.6, -1)):
        plant._motor_angle = plant._zero + fraction * step
        np.testing.assert_allclose(plant.encoder_angles() / step, counts, atol=1e-9)


def test_the_saturation_flag_goes_with_the_torque_it_clipped(built) -> None:
    """A command over the peak at sample 5 is applied, clipped, in period 6: both logged on row 6."""

    class Kick:
        def update(self, t, theta, reference):
            return np.full(5, 10.0) if round(t * 1e3) == 5 else np.zeros(5)

    plant = Plant(built, seed=1)
    log = plant.run(Kick(), np.tile(plant.robot.home, (1, 1)), 0.01, progress=False)
    assert not log.saturated[5].any() and log.saturated[6].all() and not log.saturated[7].any()
    np.testing.assert_array_equal(log.applied[6], built.peak_torque)
    np.testing.assert_array_equal(log.command[5], np.full(5, 10.0))


def test_thermal_limit_is_checked_on_the_rms_torque(built) -> None:
    class Push:
        def update(self, t, theta, reference):
            return np.array([0.0, 0.0, 0.0, 0.0, 0.2])  # above the RE 40's 170 mN m nominal

    plant = Plant(built, seed=1)
    log = plant.run(Push(), np.tile(plant.robot.home, (50, 1)), 0.05, progress=False)
    # the first period applies the DAQ's initial zero: RMS = 0.2 sqrt(49/50) > 0.17 on axis 5
    np.testing.assert_allclose(log.torque_rms()[4], 0.2 * np.sqrt(49 / 50), rtol=1e-12)
    assert log.metadata["over_nominal_axes"] == [5]


def test_one_sample_delay(built) -> None:
    """A command acts from the next period on: after one step, a plant that got it and one that did
    not are in the same state; after two, they differ."""
    pushed, idle = Plant(built, seed=1), Plant(built, seed=1)
    pushed.step(np.full(5, 0.05))
    idle.step(np.zeros(5))
    np.testing.assert_array_equal(pushed.motor_speed, idle.motor_speed)
    pushed.step(np.zeros(5))
    idle.step(np.zeros(5))
    assert np.all(np.abs(pushed.motor_speed - idle.motor_speed) > 1e-3)


def test_same_seed_same_log(built) -> None:
    logs = []
    home = obr_pin.load().home

    def reference(t: float) -> np.ndarray:
        return home + 0.02 * np.sin(3 * t)

    for _ in range(2):
        plant = Plant(built.with_noise(1.0), seed=7)
        logs.append(plant.run(hold_pd(plant), reference, 0.2, progress=False))
    for name in ("measured", "theta", "command", "applied", "tip_true"):
        np.testing.assert_array_equal(getattr(logs[0], name), getattr(logs[1], name))
    plant = Plant(built.with_noise(1.0), seed=8)
    other = plant.run(hold_pd(plant), reference, 0.2, progress=False)
    assert not np.array_equal(other.measured, logs[0].measured)


def test_log_saves_and_loads(tmp_path, built) -> None:
    plant = Plant(built, seed=1)
    log = plant.run(hold_pd(plant), np.tile(plant.robot.home, (100, 1)), 0.1, progress=False)
    data, meta = log.save(tmp_path / "run")
    assert data.suffix == ".npz" and meta.suffix == ".json"
    loaded = Log.load(tmp_path / "run")
    np.testing.assert_array_equal(loaded.theta, log.theta)
    assert loaded.metadata["seed"] == 1 and "tendon k" in loaded.metadata["parameters_text"]
    assert loaded.metadata["model_overrides"] == dict(built.model_overrides)  # JSON floats round-trip exactly
    (tmp_path / "bad.json").write_text('{"format": "something else"}')
    np.savez(tmp_path / "bad.npz", t=np.zeros(1))
    with pytest.raises(obr_pin.errors.ParameterError, match="not an obr-pin simulation log"):
        Log.load(tmp_path / "bad")
    # dotted names are names: a sweep's runs do not overwrite each other
    log.save(tmp_path / "sine_0.5Hz")
    log.head(50).save(tmp_path / "sine_0.7Hz.npz")
    assert Log.load(tmp_path / "sine_0.5Hz").t.size == 100 and Log.load(tmp_path / "sine_0.7Hz.json").t.size == 50
    # corrupt or malformed files are ParameterErrors, whatever broke
    (tmp_path / "cut.json").write_text((tmp_path / "run.json").read_text())
    (tmp_path / "cut.npz").write_bytes((tmp_path / "run.npz").read_bytes()[:200])
    (tmp_path / "list.json").write_text("[1, 2]")
    (tmp_path / "list.npz").write_bytes((tmp_path / "run.npz").read_bytes())
    arrays = {name: getattr(log, name) for name in ("t", "reference", "measured", "dtheta", "motor_angle")}
    arrays |= {name: getattr(log, name) for name in ("command", "applied", "saturated", "tip_t", "tip_true")}
    np.savez(tmp_path / "shape.npz", **arrays, theta=log.theta[:, :3], tip_measured=log.tip_measured)
    (tmp_path / "shape.json").write_text((tmp_path / "run.json").read_text())
    for name, message in (
        ("cut", "cannot read"),
        ("list", "not an obr-pin"),
        ("shape", "wrong shape"),
        ("none", "cannot read"),
    ):
        with pytest.raises(obr_pin.errors.ParameterError, match=message):
            Log.load(tmp_path / name)


def test_drift_stays_below_a_nanometre_over_a_minute(built) -> None:
    """60 s of motion (5 deg sines on all axes): the state's loops never open by 1e-9 m. Each 1 ms
    step's own error (a few nm, from the ~100 Hz tendon modes: ~dt^3) is pulled back at once by a
    Newton step whose pseudo-inverse is up to 50 periods old, which leaves ~1e-3 of it."""
    plant = Plant(built, seed=1)
    home = plant.robot.home
    log = plant.run(
        hold_pd(plant), lambda t: home + np.deg2rad(5) * np.sin(2 * t), 60.0, progress=False, tip_every=1000
    )
    assert log.metadata["crash"] is None and log.t.size == 60000
    assert log.metadata["drift_max_m"] < 1e-9  # the state, measured every 10 periods
    assert log.metadata["step_excursion_max_m"] < 2e-8  # within a step, before the pull-back
    assert np.max(np.abs(plant.robot.loop.residual(plant.q))) < 1e-10  # the final state


def test_the_needle_tip_is_logged(built) -> None:
    plant = Plant(built, seed=1)
    log = plant.run(hold_pd(plant), lambda t: plant.robot.home + np.deg2rad(5) * np.sin(2 * t), 2.0, progress=False)
    assert log.metadata["crash"] is None
    residual = np.max(np.abs(plant.robot.loop.residual(plant.q)))
    assert residual < 1e-11
    # the encoders through the nominal model see the tip millimetres off: calibration is needed
    assert 0.2e-3 < np.nanmean(log.tip_error()) < 20e-3


def test_an_interrupted_run_keeps_what_it_simulated(tmp_path, built) -> None:
    class Interrupting:
        def __init__(self, plant: Plant) -> None:
            self.pd = hold_pd(plant)

        def update(self, t, theta, reference):
            if t >= 0.25:
                raise KeyboardInterrupt
            return self.pd.update(t, theta, reference)

    plant = Plant(built, seed=1)
    with pytest.raises(KeyboardInterrupt):
        plant.run(
            Interrupting(plant), np.tile(plant.robot.home, (1000, 1)), 1.0, progress=False, save_to=tmp_path / "run"
        )
    saved = Log.load(tmp_path / "run")
    assert saved.t.size == 250 and saved.t[-1] == pytest.approx(0.249)
    assert "KeyboardInterrupt" in saved.metadata["partial"]
    # checkpoints during a run that goes through, and the final save
    plant = Plant(built, seed=1)
    plant.run(
        hold_pd(plant),
        np.tile(plant.robot.home, (300, 1)),
        0.3,
        progress=False,
        save_to=tmp_path / "done",
        checkpoint_every=0.1,
    )
    assert Log.load(tmp_path / "done").t.size == 300


def test_errors(built) -> None:
    plant = Plant(built, seed=1)
    with pytest.raises(InputError, match="finite"):
        plant.step([0.0, np.nan, 0.0, 0.0, 0.0])
    with pytest.raises(InputError, match="shape"):
        plant.step(np.zeros(4))
    # drive axis 3 into its stop: the crash is recorded, the next step refuses
    for _ in range(3000):
        plant.step(np.array([0.0, 0.0, 0.45, 0.0, 0.0]))
        if plant.crashed:
            break
    assert plant.crashed is not None
    with pytest.raises(PlantCrashedError, match="must be reset"):
        plant.step(np.zeros(5))
    with pytest.raises(PlantCrashedError, match="must be reset"):  # nor may a run go on past the stop
        plant.run(hold_pd(plant), np.tile(plant.robot.home, (1, 1)), 0.01, progress=False)
    plant.reset(plant.robot.home)
    plant.step(np.zeros(5))
    # malformed commands, references, durations and settings
    for command in (["1", "0", "0", "0", "0"], [True] * 5, np.zeros(5, dtype=complex)):
        with pytest.raises(InputError):
            plant.step(command)
    hold = hold_pd(plant)
    for reference in (np.zeros((0, 5)), np.zeros((3, 5), dtype=complex), "home", np.full((2, 5), np.inf)):
        with pytest.raises(InputError, match="reference"):
            plant.run(hold, reference, 0.01, progress=False)
    for duration in ("1", 0.0004, -1.0, np.nan):
        with pytest.raises(InputError, match="duration"):
            plant.run(hold, np.tile(plant.robot.home, (1, 1)), duration, progress=False)
    for settings in ({"substeps": 2.5}, {"substeps": True}, {"seed": -1}, {"baumgarte": (np.nan, 1.0)}):
        with pytest.raises(InputError):
            Plant(built, **settings)


def test_a_controller_cannot_change_what_is_logged(built) -> None:
    class Meddling:
        def update(self, t, theta, reference):
            theta += 1.0  # edits its inputs in place
            reference += 1.0
            return np.zeros(5)

    plant = Plant(built, seed=1)
    table = np.tile(plant.robot.home, (3, 1))
    log = plant.run(Meddling(), table, 0.003, progress=False)
    np.testing.assert_array_equal(table, np.tile(plant.robot.home, (3, 1)))
    np.testing.assert_array_equal(log.reference, table)
    assert np.all(np.abs(log.measured - plant.robot.home) < 0.01)


def test_motion_capture_noise_and_rate(built) -> None:
    plant = Plant(built, seed=1)
    log = plant.run(hold_pd(plant), np.tile(plant.robot.home, (2000, 1)), 2.0, progress=False)
    mocap = MotionCapture(plant.robot, seed=5)
    recording = mocap.capture(log)
    assert recording.t.size == 20  # 10 Hz over the 2 s logged (0 to 1.999 s)
    np.testing.assert_allclose(np.diff(recording.t), 0.1, atol=1e-12)
    truth = mocap.marker_positions(log.theta[0])["back_base_1"]
    errors = recording.positions["back_base_1"] - truth
    rms = np.sqrt(np.mean(np.sum(errors**2, axis=1)))
    assert 0.5e-3 < rms < 1.6e-3  # 21 samples of a 1 mm RMS process


def test_the_simulated_plant_matches_its_linearisation(built) -> None:
    """A small 1-40 Hz chirp on each motor from rest (frictionless drives): the motor angle of the
    1 ms simulation follows the continuous linearised model (exact ZOH response, scipy) to 0.5 %
    RMS. Measured: 0.03-0.19 % (integration error at 1 ms, largest on the back axes, plus the
    nonlinearity at this amplitude, which grows 100-fold at 10 times the chirp)."""
    params = built.without_friction()
    plant = Plant(params, seed=1)
    home = plant.robot.home
    hold = params.gear_ratio * plant.robot.gravity_torque(home)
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
        plant.reset(home)
        plant._pending = hold.copy()  # the DAQ already holds the gravity torque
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


def test_the_plant_reads_the_loop_residual_as_the_model_defines_it(built) -> None:
    """The compiled residual from the constraint data equals ClosedLoopModel.residual, off the loops."""
    plant = Plant(built, seed=1)
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = plant.q + rng.normal(0.0, 1e-4, plant.q.size)
        plant._dynamics(q, rng.normal(0.0, 0.1, plant.v.size))
        plant._keep_closed()
        np.testing.assert_allclose(plant._residual, plant.robot.loop.residual(q), rtol=0, atol=1e-15)


def test_two_proximal_iterations_solve_the_closed_loop_dynamics(built) -> None:
    """The plant's constraintDynamics settings (2 proximal iterations) against 50, on random states
    of the loops: equal to rounding (relative 1e-12: the KKT solve in double precision)."""
    plant = Plant(built, seed=1)
    robot, rng = plant.robot, np.random.default_rng(11)
    converged = pin.ProximalSettings(1e-14, 1e-8, 50)
    for _ in range(20):
        q = robot.complete(robot.home + rng.uniform(-0.1, 0.1, 5))
        v = robot.loop.closure_basis(q).basis @ rng.normal(0.0, 1.0, 5)
        plant._torque_full[:] = rng.normal(0.0, 0.3, plant.v.size)
        fast = plant._dynamics(q, v).copy()
        reference = pin.constraintDynamics(
            plant._model, plant._data, q, v, plant._torque_full, plant._constraints, plant._constraint_data, converged
        )
        np.testing.assert_allclose(fast, reference, rtol=0, atol=1e-12 * np.max(np.abs(reference)))


def test_sliding_friction_is_the_law_at_the_sliding_speed(built) -> None:
    """A motor sliding at w under a constant drive torque equal to its friction f(w) keeps w through
    a kick: the friction impulse is taken at the speed after it (backward Euler), so steady sliding
    shows the law itself, with no bias from the step size (the explicit level at the speed before
    friction shifted the RE 30's Stribeck curve by ~0.9 rad/s at 1 ms)."""
    plant = Plant(built, seed=1)
    half_step = 0.5 * plant.control_period
    for w in (0.5, 2.0, -3.0, 40.0, -60.0):  # motor side [rad/s]
        speed = np.full(5, w)
        torque = np.array([np.sign(w) * built.friction.axis_level(i, w) for i in range(5)])
        after, energy = np.zeros(5), np.zeros(2)
        _kernels._motor_kick(speed, torque, np.zeros(5), half_step, plant._drive, plant._friction, after, energy)
        np.testing.assert_allclose(after, speed, rtol=1e-10)  # the fixed-point iteration's tolerance


def test_power_balance_under_broadband_excitation(built) -> None:
    """A 7 Hz square wave of torque rings the ~100 Hz tendon modes: with 4 steps a period the
    balance closes to 0.1 % of the work (measured 0.01 % with friction, 0.10 % without); at the
    default 1 ms step to 1.5 % (measured 0.18 % and 1.45 %: the modes' damping is 14 % low there)."""
    for params, substeps, bound in ((built, 4, 1e-3), (built.without_friction(), 4, 2e-3), (built, 1, 1e-2)):
        plant = Plant(params, seed=1, substeps=substeps)
        plant.reset(plant.robot.home)
        start = plant.energy()
        hold = params.gear_ratio * plant.robot.gravity_torque(plant.robot.home)
        for k in range(1000):
            square = 0.01 * np.sign(np.sin(2 * np.pi * 7 * k * 1e-3 + 0.1))
            plant.step(hold + square * np.array([1, -1, 1, 1, -1]))
        balance = plant.work_in - (plant.energy() - start) - plant.dissipated
        assert abs(balance) < bound * plant.work_in, (substeps, balance / plant.work_in)
