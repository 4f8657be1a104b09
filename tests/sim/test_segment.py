"""The compiled segment loop (``obr_pin.sim.segment``) runs the Python loop's periods, bit for bit.

Each case runs one experiment twice on fresh plants of the same parameters: with the controller as
given (its compiled law: segments) and wrapped so that it offers none (every period in the Python
loop). Recordings, truth records and events must be identical: both routes run the same kernels
on the same state, so any difference is a bug, not rounding.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import obr_pin
from obr_pin.closed_loop import native
from obr_pin.control import Belief, ComputedTorque, JointPD
from obr_pin.errors import InputError
from obr_pin.experiment import CompiledLaw, Event, HeldReference, Measurement, Recording, Reference, ReferenceTable
from obr_pin.sim import Plant, TruthRecord, as_built, nominal
from obr_pin.sim.faults import BlockedAxis, TorqueSpike

pytestmark = pytest.mark.skipif(not native.available(), reason=f"native shim: {native.unavailable_reason()}")

_RECORDED = ("t", "reference", "reference_rate", "counts", "command", "applied", "limited")
_TRUE = ("theta", "dtheta", "motor_angle", "motor_speed", "tendon_torque", "stop_torque", "tip_t", "tip")


class Hidden:
    """A controller without a compiled law: the rig runs every period in Python."""

    def __init__(self, controller: Any) -> None:
        self.controller, self.period = controller, controller.period

    def reset(self) -> None:
        self.controller.reset()

    def update(self, t: float, measurement: Measurement, reference: Reference) -> np.ndarray:
        return self.controller.update(t, measurement, reference)

    def drain_events(self) -> list[Event]:
        drain = getattr(self.controller, "drain_events", None)
        return [] if drain is None else drain()


def _pd(plant: Plant, *, kp: object = 3.0, kd: object = 0.08, gravity: str = "none") -> JointPD:
    model = obr_pin.load(**nominal().load_arguments)
    return JointPD(
        model, plant.design_conversion().gear_ratio, kp=kp, kd=kd, rate_cutoff=20.0, gravity=gravity,  # type: ignore[arg-type]
        bias=model.gravity_torque(model.home),
    )  # fmt: skip


def _sines(seconds: float, amplitude_deg: float = 5.0, hz: float = 0.5) -> ReferenceTable:
    t = np.arange(round(seconds * 1e3)) * 1e-3
    home, omega, amplitude = np.deg2rad(obr_pin.HOME_DEG), 2 * np.pi * hz, np.deg2rad(amplitude_deg)
    phase = np.arange(5)  # the axes out of step
    return ReferenceTable(
        home + amplitude * np.sin(omega * t[:, None] + phase),
        dtheta=amplitude * omega * np.cos(omega * t[:, None] + phase),
    )


def _both(
    seed: int, reference: object, seconds: float, *, substeps: int = 1, kp: object = 3.0,
    controller: Callable[[Plant], Any] | None = None, **options: object,
):  # fmt: skip
    runs = []
    for hide in (False, True):
        plant = Plant(as_built(seed=seed), substeps=substeps)
        law = _pd(plant, kp=kp) if controller is None else controller(plant)
        given = Hidden(law) if hide else law
        recording = plant.run(given, reference, seconds, progress=False, **options)  # type: ignore[arg-type]
        assert plant.last_truth is not None
        runs.append((recording, plant.last_truth, plant))
    return runs


def _computed_torque(belief: Belief, **options: Any) -> Callable[[Plant], ComputedTorque]:
    return lambda plant: ComputedTorque(belief, **options)


def _assert_same(first: tuple[Recording, TruthRecord, Plant], second: tuple[Recording, TruthRecord, Plant]) -> None:
    (recording_a, truth_a, plant_a), (recording_b, truth_b, plant_b) = first, second
    for name in _RECORDED:
        np.testing.assert_array_equal(getattr(recording_a, name), getattr(recording_b, name), err_msg=name)
    for name in _TRUE:
        np.testing.assert_array_equal(getattr(truth_a, name), getattr(truth_b, name), err_msg=name)
    facts_a, facts_b = dict(truth_a.facts), dict(truth_b.facts)
    facts_a.pop("compiled_periods"), facts_b.pop("compiled_periods")
    assert facts_a == facts_b
    assert recording_a.events == recording_b.events
    assert np.array_equal(plant_a.q, plant_b.q) and np.array_equal(plant_a.v, plant_b.v)
    assert plant_a.time == plant_b.time


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_segments_run_the_python_loops_periods(seed: int) -> None:
    seconds = 1.5
    compiled, python = _both(seed, _sines(seconds), seconds)
    _assert_same(compiled, python)
    samples = len(compiled[0].t)
    # every period but those with events (none expected here; a rare loop-check correction) compiled
    assert compiled[1].facts["compiled_periods"] >= 0.95 * samples
    assert python[1].facts["compiled_periods"] == 0


def test_events_hand_their_periods_to_the_python_loop() -> None:
    """A blocked axis (stop contacts) and a large step (the amplifiers limit): the kernel undoes
    those periods and the Python loop records the events, as it would alone."""
    seconds = 1.2
    home = np.deg2rad(obr_pin.HOME_DEG)
    steps = np.tile(home, (round(seconds * 1e3), 1))
    steps[300:, 0] += np.deg2rad(10.0)  # a step the amplifiers cannot follow with this gain
    reference = ReferenceTable(steps + _sines(seconds, 3.0, 0.2).theta - home)
    kp = [40.0, 3.0, 3.0, 3.0, 3.0]
    compiled, python = _both(1, reference, seconds, kp=kp, faults=[BlockedAxis(axis=4, at=0.2)])
    _assert_same(compiled, python)
    kinds = {event.kind for event in compiled[0].events}
    assert {"stop_contact", "saturation"} <= kinds
    assert 0 < compiled[1].facts["compiled_periods"] < len(compiled[0].t)


@pytest.mark.parametrize(
    ("seed", "friction", "dynamics_at"), [(0, False, "measured"), (1, True, "measured"), (2, True, "reference")]
)
def test_computed_torque_in_segments_is_its_update(seed: int, friction: bool, dynamics_at: str) -> None:
    """The believed model's fused dynamics every period, the friction law, the rate filter: the
    same commands as ``ComputedTorque.update``, and the controller left in the same state."""
    seconds = 1.0
    belief = Belief.design()
    if friction:
        belief = dataclasses.replace(belief, friction=nominal().friction)
    reference = _sines(seconds)
    start = reference.theta[0]
    held = belief.gear_ratio * belief.gravity_torque(start)
    compiled, python = _both(
        seed, reference, seconds, controller=_computed_torque(belief, dynamics_at=dynamics_at),
        conversion=belief.conversion, start=start, held_command=held,
    )  # fmt: skip
    _assert_same(compiled, python)
    assert compiled[1].facts["compiled_periods"] >= 0.95 * len(compiled[0].t)


def test_computed_torque_clipping_onsets_are_its_events() -> None:
    """A step the continuous torque limit clips: the onsets' periods go to ``update``, which
    records the controller's saturation events; the clipped ticks are counted the same."""
    seconds = 1.0
    belief = Belief.design()
    home = np.deg2rad(obr_pin.HOME_DEG)
    steps = np.tile(home, (round(seconds * 1e3), 1))
    steps[200:, 3] += np.deg2rad(8.0)  # Kp e = 2.8 N m, over the continuous 1.6 N m at the link
    reference = ReferenceTable(steps)
    held = belief.gear_ratio * belief.gravity_torque(home)
    made: list[ComputedTorque] = []

    def build(plant: Plant) -> ComputedTorque:
        made.append(ComputedTorque(belief))
        return made[-1]

    compiled, python = _both(
        0, reference, seconds, controller=build, conversion=belief.conversion, start=home, held_command=held
    )
    _assert_same(compiled, python)
    sources = {(event.kind, event.source) for event in compiled[0].events}
    assert ("saturation", "controller") in sources
    assert made[0].saturated_ticks == made[1].saturated_ticks > 0


def test_substeps_captures_spikes_and_tip_samples() -> None:
    seconds = 0.8
    compiled, python = _both(
        2, _sines(seconds, amplitude_deg=8.0, hz=1.0), seconds, substeps=2, capture=True, tip_every=7,
        faults=[TorqueSpike(axis=2, at=0.3, duration=0.05, torque=0.05)],
    )  # fmt: skip
    _assert_same(compiled, python)
    assert compiled[0].mocap is not None and python[0].mocap is not None
    np.testing.assert_array_equal(compiled[0].mocap.positions, python[0].mocap.positions)
    np.testing.assert_array_equal(compiled[0].mocap.t, python[0].mocap.t)
    assert compiled[1].facts["compiled_periods"] > 0


def test_a_run_split_by_checkpoints_is_the_same_run(tmp_path) -> None:
    seconds = 1.0
    plain, saved = _both(0, _sines(seconds), seconds)[0], None
    plant = Plant(as_built(seed=0))
    target = tmp_path / "run.npz"
    recording = plant.run(_pd(plant), _sines(seconds), seconds, save_to=target, checkpoint_every=0.13, progress=False)
    saved = (recording, plant.last_truth, plant)
    _assert_same(plain, saved)  # type: ignore[arg-type]
    assert Recording.load(target).samples == recording.samples


def test_a_non_finite_command_raises_as_in_the_python_loop() -> None:
    messages = []
    for hide in (False, True):
        plant = Plant(as_built(seed=0))
        controller = _pd(plant, kp=1e308)
        reference = HeldReference(plant.robot.home + 2.0)  # [rad]: Kp e overflows
        with pytest.raises(InputError, match="the controller's motor torque") as raised:
            plant.run(Hidden(controller) if hide else controller, reference, 0.1, progress=False)
        messages.append((str(raised.value), plant.time))
    assert messages[0] == messages[1]


def test_the_python_loop_runs_where_the_fast_path_cannot() -> None:
    """A feed-forward that needs the model every period, a reference that is not a table, noisy
    encoders: no compiled periods, the run as before."""
    plant = Plant(as_built(seed=0))
    recording = plant.run(_pd(plant, gravity="measured"), _sines(0.2), 0.2, progress=False)
    assert plant.last_truth is not None and plant.last_truth.facts["compiled_periods"] == 0
    assert recording.samples == 200
    noisy = Plant(as_built(seed=0).with_noise(1.0))
    noisy.run(_pd(noisy), _sines(0.2), 0.2, progress=False)
    assert noisy.last_truth is not None and noisy.last_truth.facts["compiled_periods"] == 0


def test_without_the_shim_the_python_loop_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(native.SWITCH, "0")
    plant = Plant(as_built(seed=0))
    plant.run(_pd(plant), _sines(0.2), 0.2, progress=False)
    assert plant.last_truth is not None and plant.last_truth.facts["compiled_periods"] == 0


def test_a_run_off_the_refresh_grid_with_checkpoints_stays_in_its_buffers(tmp_path) -> None:
    """A plant stepped once before, a run whose end is no checkpoint nor refresh boundary: the last
    segment ends at the run's end (it ran past it and wrote outside the buffers once)."""
    seconds, runs = 0.45, []
    for hide in (False, True):
        plant = Plant(as_built(seed=0))
        plant.step(np.zeros(5))
        controller = _pd(plant)
        recording = plant.run(
            Hidden(controller) if hide else controller, _sines(seconds), seconds, save_to=tmp_path / f"run{hide}.npz",
            checkpoint_every=0.1, progress=False,
        )  # fmt: skip
        runs.append((recording, plant.last_truth, plant))
        assert recording.samples == 450 and plant.time == pytest.approx(0.451, abs=1e-12)
    _assert_same(*runs)  # type: ignore[arg-type]


class HalvedPD(JointPD):
    """A subclass with its own ``update``: its law is no longer JointPD's."""

    def update(self, t: float, measurement: Measurement, reference: Reference) -> np.ndarray:
        return 0.5 * super().update(t, measurement, reference)


def test_a_controller_whose_update_is_not_its_compiled_law_runs_its_update() -> None:
    model = obr_pin.load(**nominal().load_arguments)
    plant = Plant(as_built(seed=0))
    halved = HalvedPD(model, plant.design_conversion().gear_ratio, gravity="none")
    recording = plant.run(halved, _sines(0.2), 0.2, progress=False)
    assert plant.last_truth is not None and plant.last_truth.facts["compiled_periods"] == 0
    replaced = Plant(as_built(seed=0))
    controller = _pd(replaced)
    calls = []
    original = controller.update

    def counted(t: float, measurement: Measurement, reference: Reference) -> np.ndarray:
        calls.append(t)
        return original(t, measurement, reference)

    controller.update = counted  # type: ignore[method-assign]
    replaced.run(controller, _sines(0.2), 0.2, progress=False)
    assert len(calls) == 200 and recording.samples == 200


def test_a_malformed_compiled_law_is_a_typed_error() -> None:
    plant = Plant(as_built(seed=0))
    controller = _pd(plant)
    law = controller.compiled_law()
    assert law is not None

    class Narrow(JointPD):
        def compiled_law(self):  # type: ignore[no-untyped-def]
            return CompiledLaw(law.kind, law.parameters, np.zeros((1, 5)), law.finish)  # the kernel would write past it

        update = JointPD.update  # its own law: the rig would take the compiled one

    narrow = Narrow(obr_pin.load(**nominal().load_arguments), plant.design_conversion().gear_ratio, gravity="none")
    with pytest.raises(InputError, match="state must be a writeable C-contiguous float64 array"):
        plant.run(narrow, _sines(0.1), 0.1, progress=False)


def test_an_interrupt_as_a_segment_returns_keeps_the_books(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C is delivered between bytecodes, so right after the compiled call returns: the run's
    periods, the clock and the saved partial record follow what the kernel completed (here the
    third segment's return, the checkpoints splitting the run into four)."""
    import obr_pin.sim.segment as segment

    kernel, calls = segment.run_segment, [0]

    def interrupted(*arguments: Any) -> int:
        result = kernel(*arguments)
        calls[0] += 1
        if calls[0] == 3:
            raise KeyboardInterrupt
        return result

    monkeypatch.setattr(segment, "run_segment", interrupted)
    plant = Plant(as_built(seed=0))
    target = tmp_path / "run.npz"
    with pytest.raises(KeyboardInterrupt):
        plant.run(_pd(plant), _sines(1.0), 1.0, save_to=target, checkpoint_every=0.25, progress=False)
    theta_after = plant.theta
    partial = Recording.load(target)
    assert 0 < partial.samples < 1000
    assert plant.time == pytest.approx(partial.samples * plant.control_period, abs=1e-12)
    monkeypatch.setattr(segment, "run_segment", kernel)
    full = Plant(as_built(seed=0))
    recording = full.run(_pd(full), _sines(1.0), 1.0, progress=False)
    np.testing.assert_array_equal(partial.counts, recording.counts[: partial.samples])
    np.testing.assert_array_equal(partial.command, recording.command[: partial.samples])
    assert full.last_truth is not None  # the mechanics stopped where the books say (the next row's state)
    np.testing.assert_array_equal(theta_after, full.last_truth.theta[partial.samples])


def test_segments_do_not_end_at_the_refreshes(monkeypatch: pytest.MonkeyPatch) -> None:
    """The loop keeper's refreshes (every 100 periods) and checks run inside the segment: in a 1.3 s
    run with no event, fault or capture the kernel returns only for the periods the Python loop
    must run (here the first checks, which close the start's drift), not at the 13 refreshes, and
    the run equals the Python loop (whose refreshes call the same kernel) bit for bit."""
    import obr_pin.sim.segment as segment

    kernel, calls = segment.run_segment, [0]

    def counted(*arguments: Any) -> int:
        calls[0] += 1
        return kernel(*arguments)

    monkeypatch.setattr(segment, "run_segment", counted)
    fast, slow = _both(5, _sines(1.3), 1.3)
    in_python = 1300 - int(fast[1].facts["compiled_periods"])
    assert in_python <= 3 and calls[0] == 1 + in_python
    _assert_same(fast, slow)


def test_a_refresh_that_fails_in_the_kernel_raises_as_in_python(monkeypatch: pytest.MonkeyPatch) -> None:
    """A refresh the compiled segment cannot take (here every passive block is called singular: a
    rank tolerance of 1) leaves its period to the Python loop, which raises the typed error at the
    same time and state as a run without segments."""
    import obr_pin.sim.segment as segment
    from obr_pin.errors import SingularityError

    kernel, returned = segment.run_segment, []

    def watched(*arguments: Any) -> int:
        returned.append(kernel(*arguments))
        return returned[-1]

    monkeypatch.setattr(segment, "run_segment", watched)
    outcomes = []
    for hide in (False, True):
        plant = Plant(as_built(seed=3))
        plant.robot.loop.singular_tolerance = 1.0
        controller = _pd(plant)
        with pytest.raises(SingularityError, match="singular configuration") as raised:
            plant.run(Hidden(controller) if hide else controller, _sines(0.3), 0.3, progress=False)
        outcomes.append((str(raised.value), plant.time, plant.theta))
    assert returned == [0]  # the segment's first period, left to Python
    assert outcomes[0][:2] == outcomes[1][:2]
    np.testing.assert_array_equal(outcomes[0][2], outcomes[1][2])
