"""The three belief-built controllers: their laws on synthetic inputs, their errors, anti-windup and
clipping, and each tracking a short reference on the simulated robot.

Plant tests build the Belief from the truth (``truth_belief``) to isolate control from calibration;
the end-to-end with identified beliefs is the example's.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from control_helpers import joint_reference, short_insertion, truth_belief
from threadpoolctl import threadpool_limits

from obr_pin.control import ComputedTorque, PIDGravity, StretchCompensated, run_insertion
from obr_pin.control.belief import Belief
from obr_pin.errors import InputError
from obr_pin.experiment import EncoderConversion, Measurement, Reference
from obr_pin.sim import Plant, as_built, nominal
from obr_pin.sim.actuators import AmplifierLimits
from obr_pin.sim.friction import DriveFriction

CONTROLLERS = (PIDGravity, ComputedTorque, StretchCompensated)


def m(theta: np.ndarray) -> Measurement:
    return Measurement(np.zeros(5, dtype=np.int64), np.asarray(theta, dtype=float))


@pytest.fixture(scope="module")
def belief() -> Belief:
    """The design model with a chosen friction law, a constant identified gravity and a tendon
    stiffness: every term of every law is exercised."""
    design = Belief.design()
    friction = DriveFriction.seeded(np.random.default_rng(3))
    return Belief(design.robot, design.conversion, tendon_stiffness=nominal().drive.tendon_stiffness, friction=friction)


def test_pid_gravity_law(belief) -> None:
    kp, ki, kd = np.array([1.0, 2, 3, 4, 5]), np.array([10.0, 0, 20, 0, 30]), np.array([0.01, 0.02, 0.0, 0.01, 0.0])
    controller = PIDGravity(belief, kp=kp, ki=ki, kd=kd, rate_cutoff=None, check_stability=False)
    home = belief.robot.home
    theta0, reference = home + 1e-3, Reference(home + 2e-3, np.full(5, 0.01), np.zeros(5))
    r = belief.gear_ratio
    u0 = controller.update(0.0, m(theta0), reference)
    error = reference.theta - theta0
    np.testing.assert_allclose(u0, r * (kp * error + ki * 1e-3 * error + kd * 0.01 + belief.gravity_torque(theta0)))
    theta1 = theta0 + 2e-5
    u1 = controller.update(1e-3, m(theta1), reference)
    error1 = reference.theta - theta1
    expected = r * (
        kp * error1 + ki * 1e-3 * (error + error1) + kd * (0.01 - 2e-5 / 1e-3) + belief.gravity_torque(theta1)
    )
    # angles near 5 rad differenced over 1 ms lose ~1e-12 rad/s
    np.testing.assert_allclose(u1, expected, rtol=1e-9, atol=1e-12)


def test_computed_torque_law_against_the_inverse_dynamics(belief) -> None:
    """tau = Kp e + Kd e' + M ddtheta_ref + C dtheta + G (the model's RNEA route,
    ``Robot.inverse_dynamics``, independent of the M, h path the controller takes) and u = r tau +
    F(dtheta_ref / r) with the belief's friction law."""
    kp, kd = np.array([3.0, 3, 5, 6, 6]), np.array([0.05, 0.05, 0.2, 0.1, 0.1])
    controller = ComputedTorque(belief, kp=kp, kd=kd, rate_cutoff=None, check_stability=False)
    home = belief.robot.home
    reference = Reference(home + 1e-3, np.array([0.0, 0.0, 0.02, -0.05, 0.03]), np.array([0.1, -0.2, 0.3, 0.4, -0.5]))
    controller.update(0.0, m(home), reference)
    theta = home + np.array([1e-5, -2e-5, 3e-5, 1e-5, 0.0])
    u = controller.update(1e-3, m(theta), reference)
    rate = (theta - home) / 1e-3
    rigid = belief.robot.inverse_dynamics(theta, rate, reference.ddtheta, check_limits=False)
    tau = kp * (reference.theta - theta) + kd * (reference.dtheta - rate) + rigid
    expected = belief.gear_ratio * tau + belief.friction.torque(reference.dtheta / belief.gear_ratio)
    # two routes through Pinocchio (CRBA + bias vs RNEA) agree to rounding; the rate loses ~1e-12
    np.testing.assert_allclose(u, expected, rtol=1e-9, atol=1e-12)
    without = ComputedTorque(belief, kp=kp, kd=kd, rate_cutoff=None, friction=False, check_stability=False)
    without.update(0.0, m(home), reference)
    np.testing.assert_allclose(
        without.update(1e-3, m(theta), reference), belief.gear_ratio * tau, rtol=1e-9, atol=1e-12
    )


def test_computed_torque_with_stretch_tracks_the_links_motor_reading(belief) -> None:
    """stretch=True: the PD's target is theta_ref + G(theta_ref) / k (Belief.motor_reading), all else
    as without; a belief without a tendon stiffness refuses the option."""
    kp, kd = np.array([3.0, 3, 5, 6, 6]), np.array([0.05, 0.05, 0.2, 0.1, 0.1])
    home = belief.robot.home
    reference = Reference(home + 1e-3, np.zeros(5), np.zeros(5))
    plain = ComputedTorque(belief, kp=kp, kd=kd, rate_cutoff=None, check_stability=False)
    stretched = ComputedTorque(belief, kp=kp, kd=kd, rate_cutoff=None, check_stability=False, stretch=True)
    target = belief.motor_reading(reference.theta)
    assert np.all(np.abs(target - reference.theta) > 1e-6)  # gravity stretches every tendon at home
    np.testing.assert_allclose(stretched.motor_target(reference.theta), target, rtol=0, atol=1e-15)
    difference = stretched.update(0.0, m(home), reference) - plain.update(0.0, m(home), reference)
    np.testing.assert_allclose(difference, belief.gear_ratio * kp * (target - reference.theta), rtol=1e-9, atol=1e-15)
    rigid = Belief(belief.robot, belief.conversion)
    with pytest.raises(InputError, match="tendon stiffness"):
        ComputedTorque(rigid, stretch=True, check_stability=False)
    with pytest.raises(InputError, match="stretch"):
        ComputedTorque(belief, stretch=1, check_stability=False)  # type: ignore[arg-type]


def test_stretch_compensated_law(belief) -> None:
    """The motors are aimed at theta_ref + tau_t / k, tau_t the links' inverse dynamics on the
    reference (no rotor); the feed-forward adds the rotor's share J_a ddtheta_ref."""
    kp, kd = np.array([3.0, 3, 5, 6, 6]), np.array([0.05, 0.05, 0.2, 0.1, 0.1])
    ki = np.array([10.0, 20, 30, 40, 50])
    controller = StretchCompensated(belief, kp=kp, kd=kd, ki=ki, rate_cutoff=None, check_stability=False)
    robot, k = belief.robot, belief.tendon_stiffness
    home = robot.home
    reference = Reference(home + 1e-3, np.array([0.0, 0.0, 0.02, -0.05, 0.03]), np.array([0.1, -0.2, 0.3, 0.4, -0.5]))
    armature = np.asarray(robot.params.armature)
    full = robot.inverse_dynamics(reference.theta, reference.dtheta, reference.ddtheta, check_limits=False)
    tendon = full - armature * reference.ddtheta
    np.testing.assert_allclose(
        controller.tendon_torque(reference.theta, reference.dtheta, reference.ddtheta), tendon, rtol=1e-9, atol=1e-12
    )
    theta = home + 2e-4
    u = controller.update(0.0, m(theta), reference)
    target = reference.theta + tendon / k
    # first sample: no measured rate, no stretch rate, one period of integral
    tau = kp * (target - theta) + ki * 1e-3 * (target - theta) + kd * reference.dtheta + full
    demanded = reference.dtheta + controller.friction_error_rate * (target - theta)  # the default lambda
    expected = belief.gear_ratio * tau + belief.friction.torque(demanded / belief.gear_ratio)
    np.testing.assert_allclose(u, expected, rtol=1e-9, atol=1e-12)
    # at rest the settle reading is the link angle plus the gravity stretch
    np.testing.assert_allclose(controller.settle_reading(home), home + belief.gravity_torque(home) / k, rtol=1e-12)
    design = StretchCompensated(Belief.design())
    assert design.stiffness_source == "design estimate"
    np.testing.assert_array_equal(design.stiffness, nominal().drive.tendon_stiffness)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_clipping_and_anti_windup(belief, cls) -> None:
    """A 20 deg error drives every axis to the amplifiers' continuous torque: the command is clipped
    there, one saturation event per axis at the onset, and the integral (where there is one) stops
    growing while clipped."""
    kwargs = {"ki": 50.0} if cls is not ComputedTorque else {}
    controller = cls(belief, check_stability=False, **kwargs)
    limit = AmplifierLimits.datasheet().continuous_torque
    home = belief.robot.home
    reference = Reference(home + np.deg2rad(20.0), np.zeros(5), np.zeros(5))
    for k in range(20):
        u = controller.update(k * 1e-3, m(home), reference)
        np.testing.assert_allclose(np.abs(u), limit, rtol=1e-12)
    events = controller.drain_events()
    assert sorted(e.axis for e in events if e.kind == "saturation") == [1, 2, 3, 4, 5]
    assert controller.drain_events() == []
    if hasattr(controller, "integral"):  # only the first sample counted (10 % for the stretch in the target)
        assert np.all(np.abs(controller.integral) <= 1.1e-3 * np.deg2rad(20.0)), controller.integral
    peak = cls(belief, torque_limit="peak", check_stability=False, **kwargs)
    far = Reference(home + np.deg2rad(60.0), np.zeros(5), np.zeros(5))
    np.testing.assert_allclose(np.abs(peak.update(0.0, m(home), far)), AmplifierLimits.datasheet().peak_torque)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_bad_inputs_raise_typed_errors(belief, cls) -> None:
    for gain in (-1.0, "10", True, [1.0, 2.0], np.nan):
        with pytest.raises(InputError, match="kp"):
            cls(belief, kp=gain)
    with pytest.raises(InputError, match="Belief"):
        cls(belief.robot)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="Nyquist"):
        cls(belief, rate_cutoff=600.0)
    with pytest.raises(InputError, match="rate_cutoff"):
        cls(belief, rate_cutoff=[10.0, 10.0])
    with pytest.raises(InputError, match="period"):
        cls(belief, period=0.0)
    with pytest.raises(InputError, match="torque_limit"):
        cls(belief, torque_limit="max")  # type: ignore[arg-type]
    controller = cls(belief)
    home = belief.robot.home
    reference = Reference(home)
    with pytest.raises(InputError, match="finite"):
        controller.update(0.0, m(np.full(5, np.nan)), reference)
    with pytest.raises(InputError, match="Measurement and a Reference"):
        controller.update(0.0, home, reference)  # type: ignore[arg-type]
    controller.update(0.0, m(home), reference)
    with pytest.raises(InputError, match="period"):
        controller.update(0.005, m(home), reference)
    controller.reset()
    controller.update(0.005, m(home), reference)  # after a reset any start time is fine


@pytest.mark.parametrize("cls", [ComputedTorque, StretchCompensated])
def test_friction_at_the_demanded_speed(belief, cls) -> None:
    """friction_error_rate lambda: the friction law at (dtheta_target + lambda e) / r instead of
    dtheta_target / r, everything else unchanged; lambda 0 is the law at the target's rate."""
    home = belief.robot.home
    reference = Reference(home + 1e-3, np.array([0.0, 0.0, 0.02, -0.05, 0.03]), np.zeros(5))
    rate = np.array([20.0, 0.0, 5.0, 40.0, 80.0])
    options = {"rate_cutoff": None, "check_stability": False}
    if cls is ComputedTorque:
        options["stretch"] = True
    fast, plain = cls(belief, friction_error_rate=rate, **options), cls(belief, friction_error_rate=0.0, **options)
    theta = home + np.array([2e-4, -1e-4, 0.0, 3e-4, -5e-4])
    difference = fast.update(0.0, m(theta), reference) - plain.update(0.0, m(theta), reference)
    if cls is ComputedTorque:
        target = fast.motor_target(reference.theta)
    else:  # the first sample: the target's rate is the reference's
        target = (
            reference.theta + fast.tendon_torque(reference.theta, reference.dtheta, reference.ddtheta) / fast.stiffness
        )
    error = target - theta
    speed = reference.dtheta / belief.gear_ratio
    expected = belief.friction.torque(speed + rate * error / belief.gear_ratio) - belief.friction.torque(speed)
    # the same law on the same speeds; the torques differ to rounding
    np.testing.assert_allclose(difference, expected, rtol=1e-9, atol=1e-15)
    assert difference[1] == 0.0 and np.all(np.abs(difference[[0, 3, 4]]) > 1e-5)
    for bad in (-1.0, np.nan, [1.0, 2.0], True, "20"):
        with pytest.raises(InputError, match="friction_error_rate"):
            cls(belief, friction_error_rate=bad, **options)  # type: ignore[arg-type]


def _move_then_hold(robot, hold: int = 2000):
    """The first half of a 2 s joint move of every axis by 2-3 deg (1 s out), then ``hold`` periods
    at rest on its end."""
    from obr_pin.control.references import Trajectory

    move = joint_reference(robot, np.array([2.0, -2.0, 2.0, 3.0, -3.0]), 2.0)
    half = len(move.t) // 2

    def held(values: np.ndarray, rest: np.ndarray | None = None) -> np.ndarray:
        tail = np.repeat(values[half - 1 : half], hold, axis=0) if rest is None else rest
        return np.concatenate([values[:half], tail])

    zeros = np.zeros((hold, 5))
    return Trajectory(
        move.period, np.arange(half + hold) * move.period, held(move.theta), held(move.dtheta, zeros),
        held(move.ddtheta, zeros), held(move.tip), held(move.direction), np.zeros(half + hold, dtype=np.int64),
    )  # fmt: skip


@pytest.mark.parametrize("seed", [0, 1])
def test_holding_with_the_friction_law_at_the_demanded_speed(seed) -> None:
    """Computed torque (stretch) after a move, holding its end for 2 s on a drawn robot, belief =
    truth but for the friction law's scale. At the demanded speed (lambda 20/s) every motor rests
    within 2 counts of the target, with the law exact and with it 60 % too strong, and no count
    changes over the last second (no hunting: a motor the compensation pushes past the target
    meets its own stiction first). Not within one: a count off, the demanded speed lambda e is
    already past the law's Stribeck peak, so the compensation and the PD fall just short of the
    stiction until about 1.5 counts. At the reference speed (lambda 0) the 60 % too strong law
    pushes the motors past the target as the move ends and stiction holds them inside the PD's
    band F_s / (r Kp): 5 counts or more off on some axis."""
    params = as_built(seed=seed)
    exact = truth_belief(params)
    for scale, rate in ((1.6, 0.0), (1.0, 20.0), (1.6, 20.0)):
        law = exact.friction
        assert law is not None
        scaled = dataclasses.replace(
            law, coulomb=scale * law.coulomb, stiction=scale * law.stiction, viscous=scale * law.viscous
        )
        belief = dataclasses.replace(exact, friction=scaled)
        controller = ComputedTorque(belief, stretch=True, friction_error_rate=rate)
        path = _move_then_hold(belief.robot)
        recording, metrics = run_insertion(Plant(params, seed=seed), controller, path, belief=belief, name="hold")
        assert metrics["saturated_fraction"] == 0.0
        target = recording.conversion.counts(controller.motor_target(path.theta[-1]))
        off = np.abs(target - recording.counts[-1])
        if rate == 0.0:
            assert np.max(off) >= 5.0, (scale, off)
        else:
            last = recording.counts[-1000:]
            assert np.all(off < 2.0), (scale, off)
            assert np.all(last.max(axis=0) == last.min(axis=0)), (scale, last.max(axis=0) - last.min(axis=0))


def test_held_gravity_where_the_model_cannot_close(belief) -> None:
    controller = ComputedTorque(belief, check_stability=False)
    home = belief.robot.home
    held = controller.update(0.0, m(home), Reference(home))
    away = home + np.deg2rad([38.0, 38.0, 0.0, 0.0, 0.0])  # the needle would leave the front gimbal
    u = controller.update(1e-3, m(away), Reference(away))
    assert np.all(np.isfinite(u)) and controller.gravity_failures == 1
    assert [e.kind for e in controller.drain_events() if e.kind == "model"] == ["model"]
    np.testing.assert_allclose(controller.feed_forward(away, np.zeros(5), np.zeros(5)), belief.gravity_torque(home))
    assert controller.gravity_failures == 2 and controller.drain_events() == []  # recorded once
    assert np.all(np.isfinite(held))


def _track(cls, seed: int, reference):
    params = as_built(seed=seed)
    belief = truth_belief(params)
    plant = Plant(params, seed=seed)
    recording, metrics = run_insertion(plant, cls(belief), reference(belief.robot), belief=belief, name=cls.name)
    truth = plant.last_truth
    assert truth is not None and truth.crash is None
    return recording, metrics, truth


def _joint_move(robot):
    return joint_reference(robot, np.array([0.0, 0.0, 3.0, 4.0, -4.0]), 2.0)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_each_tracks_a_joint_move_on_the_plant(cls) -> None:
    """A 2 s minimum-jerk move of the back axes by 3-4 deg and back (belief = truth): every axis
    within 0.25 deg RMS of the reference in its own metric (encoder angles; less the believed
    stretch for the stretch-compensating controller), no saturation, no crash. 0.25 deg: the
    friction band stiction / (r Kp) of the softest moving axis (axis 3: ~0.2 deg) plus a count."""
    recording, metrics, _ = _track(cls, 0, _joint_move)
    assert metrics["saturated_fraction"] == 0.0
    if cls is StretchCompensated:
        belief = truth_belief(as_built(seed=0))
        with threadpool_limits(1):  # the closures' 5 x 5 factorisations: BLAS threads would cost ms a call
            link = np.array([belief.link_angles(row) for row in recording.theta[::10]])
        rms = np.sqrt(np.mean(np.rad2deg(link - recording.reference[::10]) ** 2, axis=0))
    else:
        rms = np.array(metrics["axis_rms_deg"])
    assert np.all(rms < 0.25), rms


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_short_insertion_on_several_robots(seed) -> None:
    """The shortened test path (10 mm at 10 mm/s) on three drawn robots, belief = truth, graded on
    the TRUE needle tip afterwards: stretch compensation beats computed torque by the tendon
    stretch the others leave (its true tip RMS below 0.4 mm and below half computed torque's);
    computed torque and PID + gravity within 2 mm (the ~1 mm stretch plus tracking); none saturates."""
    true_rms = {}
    for cls in CONTROLLERS:
        params = as_built(seed=seed)
        belief = truth_belief(params)
        plant = Plant(params, seed=seed)
        path = short_insertion(belief.robot)
        _, metrics = run_insertion(plant, cls(belief), path, belief=belief, name=cls.name)
        truth = plant.last_truth
        assert truth is not None and truth.crash is None
        rows = np.minimum(np.round(truth.tip_t / path.period).astype(int), len(path.tip) - 1)
        true_rms[cls.name] = float(np.sqrt(np.mean(np.sum((truth.tip - path.tip[rows]) ** 2, axis=1)))) * 1e3
        assert metrics["saturated_fraction"] == 0.0
    assert true_rms["stretch_compensated"] < 0.4, true_rms
    assert true_rms["stretch_compensated"] < 0.5 * true_rms["computed_torque"], true_rms
    assert true_rms["computed_torque"] < 2.0 and true_rms["pid_gravity"] < 2.0, true_rms


def test_controllers_take_a_calibrated_conversion() -> None:
    """A Belief whose conversion differs from the design one (a calibration) changes the ratios the
    controller converts torques with."""
    design = Belief.design()
    ratio = design.gear_ratio * 1.02
    calibrated = Belief(design.robot, EncoderConversion(ratio, design.conversion.theta_at_zero))
    controller = PIDGravity(calibrated, kp=0.0, ki=0.0, kd=0.0, check_stability=False)
    home = design.robot.home
    np.testing.assert_allclose(controller.update(0.0, m(home), Reference(home)), ratio * design.gravity_torque(home))


def test_the_compiled_friction_law_is_the_friction_law() -> None:
    from obr_pin.control._common import friction_torque

    rng = np.random.default_rng(11)
    for seed in range(3):
        friction = DriveFriction.seeded(np.random.default_rng(seed))
        for _ in range(100):
            speed = rng.normal(size=5) * rng.choice([1e-3, 0.05, 1.0, 10.0, 100.0])
            # the same formula in the same order: equal to rounding
            np.testing.assert_allclose(friction_torque(friction, speed), friction.torque(speed), rtol=1e-13, atol=1e-17)
    zero = DriveFriction.coulomb_only(np.full(5, 0.003))
    np.testing.assert_array_equal(friction_torque(zero, np.zeros(5)), np.zeros(5))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_the_thesis_path_stretch_compensation_against_computed_torque(seed) -> None:
    """The whole thesis test path (30 deg, 40 mm at 5 mm/s, 10 deg/s approach) on a drawn robot with
    the truth as belief, graded on the TRUE tip afterwards: the stretch-compensated controller (with
    its integral) within 0.3 mm RMS and under a third of computed torque's (measured: 0.18-0.19
    against 1.38-1.46 mm; computed torque leaves the ~1 mm tendon stretch and the friction band)."""
    from obr_pin.control.references import insertion_target, insertion_trajectory

    params = as_built(seed=seed)
    belief = truth_belief(params)
    with threadpool_limits(1):
        path = insertion_trajectory(belief.robot, belief.robot.home, insertion_target(belief.robot))
    true_rms = {}
    for cls in (ComputedTorque, StretchCompensated):
        plant = Plant(params, seed=seed)
        _, metrics = run_insertion(plant, cls(belief), path, belief=belief, name=cls.name)
        truth = plant.last_truth
        assert truth is not None and truth.crash is None and metrics["saturated_fraction"] == 0.0
        rows = np.minimum(np.round(truth.tip_t / path.period).astype(int), len(path.tip) - 1)
        true_rms[cls.name] = float(np.sqrt(np.mean(np.sum((truth.tip - path.tip[rows]) ** 2, axis=1)))) * 1e3
    assert true_rms["stretch_compensated"] < 0.3, true_rms
    assert true_rms["stretch_compensated"] < true_rms["computed_torque"] / 3, true_rms
