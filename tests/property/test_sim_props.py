"""Property: the simulated robot's public entry points under bad input (Plant, its parameters, the
friction law, motion capture, faults, the linearisation): a typed error naming the argument, or a
finite result; never a crash, a hang, an untyped error or a silent NaN."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from strategies import ANY_FLOAT, BAD_FLOATS, BAD_INTEGERS, NOT_NUMBERS, bad_vectors, check, scaled

from obr_pin.experiment import HeldReference
from obr_pin.sim import AmplifierLimits, DriveFriction, MocapParameters, Plant, as_built, collocated_frf, linearise
from obr_pin.sim.faults import BlockedAxis, EncoderJump, FrozenEncoder, TendonSlip, TorqueSpike

HOME = np.deg2rad([225.0, 315.0, 0.0, 225.0, 315.0])


@pytest.fixture(scope="module")
def params():
    return as_built(seed=3)


@pytest.fixture(scope="module")
def plant(params):
    return Plant(params, seed=1)


class Zero:
    period = 1e-3

    def reset(self) -> None:
        pass

    def update(self, t, measurement, reference):
        return np.zeros(5)


@given(command=st.one_of(bad_vectors(5), scaled(np.zeros(5))))
def test_step(plant: Plant, command: object) -> None:
    plant.power_up()
    check(lambda: plant.step(command), ["motor_torque"])
    check(lambda: plant.hold(command), ["held_command"])


@given(theta=st.one_of(bad_vectors(5), scaled(HOME), scaled(HOME, st.floats(-10.0, 10.0))))
def test_reset_and_settle(plant: Plant, theta: object) -> None:
    check(lambda: plant.reset(theta), ["theta"])
    check(lambda: plant.settle(theta, plant.design_conversion()), ["theta", "theta_read"])
    plant.power_up()


@given(flag=st.one_of(NOT_NUMBERS, st.sampled_from([None, 0, 1])).filter(lambda v: not isinstance(v, bool)))
def test_flags_must_be_booleans(plant: Plant, flag: object) -> None:
    check(lambda: plant.reset(HOME, preload=flag), ["preload"])
    check(lambda: plant.run(Zero(), HeldReference(HOME), 0.002, progress=flag), ["progress"])
    check(lambda: plant.run(Zero(), HeldReference(HOME), 0.002, capture=flag), ["capture"])
    plant.power_up()


@given(
    duration=st.one_of(BAD_FLOATS, NOT_NUMBERS, st.floats(-1.0, 0.01)),
    tip_every=st.one_of(BAD_INTEGERS, NOT_NUMBERS, st.integers(-5, 5)),
    checkpoint=st.one_of(BAD_FLOATS, NOT_NUMBERS),
)
def test_run_options(plant: Plant, duration: object, tip_every: object, checkpoint: object) -> None:
    plant.power_up()
    check(lambda: plant.run(Zero(), HeldReference(HOME), duration), ["duration"])
    check(lambda: plant.run(Zero(), HeldReference(HOME), 0.002, tip_every=tip_every), ["tip_every"])
    check(lambda: plant.run(Zero(), HeldReference(HOME), 0.002, checkpoint_every=checkpoint), ["checkpoint_every"])
    plant.power_up()


# strings among NOT_NUMBERS ("1.0", "nan") are writable relative paths: they would save a recording
# into the working directory, so only the unwritable ones are drawn
@given(
    save_to=st.one_of(
        NOT_NUMBERS.filter(lambda value: not isinstance(value, str)),
        st.sampled_from(["", "/", "/nonexistent/dir/run", "/proc/run"]),
    )
)
def test_destinations(plant: Plant, save_to: object) -> None:
    plant.power_up()
    check(lambda: plant.run(Zero(), HeldReference(HOME), 0.002, save_to=save_to), ["save_to"])


@given(
    period=st.one_of(BAD_FLOATS, NOT_NUMBERS),
    substeps=st.one_of(BAD_INTEGERS, NOT_NUMBERS),
    seed=st.one_of(BAD_INTEGERS, NOT_NUMBERS),
    gains=st.one_of(bad_vectors(2), NOT_NUMBERS),
)
def test_plant_settings(params, period: object, substeps: object, seed: object, gains: object) -> None:
    check(lambda: Plant(params, control_period=period), ["control_period"])
    check(lambda: Plant(params, substeps=substeps), ["substeps"])
    check(lambda: Plant(params, seed=seed), ["seed"])
    check(lambda: Plant(params, baumgarte=gains), ["baumgarte"])
    check(lambda: Plant(params, layout=()), ["layout", "marker"])
    check(lambda: Plant("as built"), ["params"])  # type: ignore[arg-type]


@given(seed=st.one_of(BAD_INTEGERS, NOT_NUMBERS, st.floats()))
def test_as_built_seed(seed: object) -> None:
    if isinstance(seed, int) and 0 <= seed < 2**63:
        return  # a good seed (drawing one is tested elsewhere and costs a model build)
    check(lambda: as_built(seed=seed), ["seed"])  # type: ignore[arg-type]


@given(value=st.one_of(bad_vectors(5), scaled(np.ones(5))))
def test_parameter_sets(params, value: object) -> None:
    drive = params.drive
    for name in ("gear_ratio", "rotor_inertia", "tendon_stiffness", "tendon_damping"):
        check(lambda name=name: replace(drive, **{name: value}), [f"drive {name}"])
    for name in ("lower", "upper", "stiffness", "damping"):
        check(lambda name=name: replace(params.stops, **{name: value}), [f"stop {name}"])
    check(lambda: replace(params, power_up=value), ["power_up"])
    limits = params.amplifier
    for name in ("torque_constant", "continuous_current", "peak_current"):
        check(lambda name=name: replace(limits, **{name: value}), [f"amplifier {name}"])
    check(lambda: params.with_noise(value), ["noise"])  # type: ignore[arg-type]


@given(noise=st.one_of(ANY_FLOAT, NOT_NUMBERS))
def test_encoder_noise(params, noise: object) -> None:
    check(lambda: params.with_noise(noise), ["noise"])  # type: ignore[arg-type]


@given(
    table=st.one_of(st.just(np.full((5, 2), np.nan)), st.just(np.ones((4, 2))), st.just(-np.ones((5, 2)))),
    axis=st.one_of(BAD_INTEGERS, NOT_NUMBERS, st.integers(-10, 10)),
    w=st.one_of(ANY_FLOAT, NOT_NUMBERS),
)
def test_friction(params, table: np.ndarray, axis: object, w: object) -> None:
    friction = params.friction
    check(lambda: DriveFriction(table, table, table, np.ones(5), np.ones(5)), ["friction"])
    check(lambda: friction.axis_level(axis, 1.0), ["axis"])  # type: ignore[arg-type]
    check(lambda: friction.axis_level(0, w), ["w"])  # type: ignore[arg-type]
    check(lambda: friction.torque(np.full(5, w) if isinstance(w, float) else w), ["speed"])
    check(lambda: DriveFriction.coulomb_only(table[:, 0]), ["friction"])


@given(value=st.one_of(BAD_FLOATS, NOT_NUMBERS), pose=bad_vectors(6))
def test_motion_capture_settings(value: object, pose: object) -> None:
    for name in ("clock_offset", "rms", "rate", "placement_sigma", "bias_sigma", "dropout"):
        check(lambda name=name: MocapParameters((0.0,) * 6, **{name: value}), [name])
    check(lambda: MocapParameters(pose), ["world_from_base"])  # type: ignore[arg-type]


@given(
    axis=st.one_of(BAD_INTEGERS, NOT_NUMBERS, st.integers(-3, 8)),
    at=st.one_of(BAD_FLOATS, NOT_NUMBERS),
    amount=st.one_of(BAD_FLOATS, NOT_NUMBERS),
)
def test_faults(axis: object, at: object, amount: object) -> None:
    names = ["axis", "at", "duration", "torque", "angle", "counts"]
    check(lambda: FrozenEncoder(axis, 0.1), names)  # type: ignore[arg-type]
    check(lambda: BlockedAxis(1, at), names)  # type: ignore[arg-type]
    check(lambda: TorqueSpike(1, 0.1, at, amount), names)  # type: ignore[arg-type]
    check(lambda: TendonSlip(1, 0.1, amount), names)  # type: ignore[arg-type]
    check(lambda: EncoderJump(1, 0.1, amount), names)  # type: ignore[arg-type]


@given(theta=st.one_of(bad_vectors(5), scaled(HOME)), axis=st.one_of(BAD_INTEGERS, NOT_NUMBERS, st.integers(-3, 8)))
def test_linearisation(plant: Plant, params, theta: object, axis: object) -> None:
    check(lambda: linearise(plant.robot, params, theta=theta), ["theta"])
    linear = linearise(plant.robot, params)
    check(lambda: collocated_frf(linear, [1.0, 10.0], axis), ["axis"])  # type: ignore[arg-type]
    check(lambda: collocated_frf(linear, theta, 0), ["frequencies"])


def test_limits_are_datasheet_shapes() -> None:
    """The amplifier takes exactly five limits (a (2,) peak torque once let the step kernel read garbage)."""
    limits = AmplifierLimits.datasheet()
    check(lambda: replace(limits, peak_current=np.ones(2)), ["amplifier peak_current"])
