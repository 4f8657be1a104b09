"""The run loop of the simulated rig: an experiment in, a recording and its truth out.

Per control period k (time t = k T from the run's start): read the encoders, convert the counts
with the experiment's conversion, ask the reference and the controller, record, advance the
mechanics one period under the amplifiers' output of the previous command, and capture the markers
every 1 / rate. Rig events (stop contacts, the amplifiers' limiting and derating, a crash) and the
controller's own (``drain_events``) go into the recording. Checkpoints, an interrupt or an error
save what was simulated, so a long run loses at most one checkpoint interval.

Where the run allows it (the native shim, a controller with a compiled law, a reference table,
noise-free encoders) the periods between those only Python does run in compiled stretches
(:mod:`obr_pin.sim.segment`), with the same numbers; ``truth.facts["compiled_periods"]`` counts them.
"""

from __future__ import annotations

import math
import numbers
import os
import sys
import uuid
from typing import TYPE_CHECKING, TextIO

import numpy as np
import numpy.typing as npt

from obr_pin._threads import single_thread
from obr_pin.errors import InputError
from obr_pin.experiment.protocol import Event, Experiment, HeldReference, ReferenceTable, events_of, reference_at
from obr_pin.experiment.recording import Recording, stack_events
from obr_pin.experiment.signals import Measurement, Reference
from obr_pin.io import check_writable
from obr_pin.sim import _kernels
from obr_pin.sim.fault_schedule import FaultSchedule
from obr_pin.sim.faults import Fault, describe
from obr_pin.sim.segment import Segments
from obr_pin.sim.truth import TruthRecord, truth_path
from obr_pin.validation import finite_vector

if TYPE_CHECKING:
    from obr_pin.sim.plant import Plant

__all__ = ["MAX_SAMPLES", "run_experiment"]

FloatArray = npt.NDArray[np.float64]

#: Longest run, in control periods (about 2.8 h of robot time at 1 kHz; the arrays take ~4 GB).
MAX_SAMPLES = 10_000_000
#: Rising edges of amplifier limiting recorded as events per run (the rest are counted).
_MAX_LIMIT_EVENTS = 200


class _Buffers:
    """The run's preallocated channels."""

    def __init__(self, samples: int, tip_every: int) -> None:
        five = lambda: np.zeros((samples, 5))  # noqa: E731
        self.t = np.zeros(samples)
        self.reference, self.rate, self.acceleration = five(), five(), five()
        self.counts = np.zeros((samples, 5), dtype=np.int64)
        self.command, self.applied = five(), five()
        self.limited = np.zeros((samples, 5), dtype=np.bool_)
        self.theta, self.dtheta, self.motor_angle, self.motor_speed = five(), five(), five(), five()
        self.tendon, self.stop = five(), five()
        tips = (samples + tip_every - 1) // tip_every
        self.tip_t, self.tip = np.zeros(tips), np.zeros((tips, 3))


def run_experiment(
    plant: Plant,
    experiment: Experiment,
    *,
    save_to: str | os.PathLike[str] | None,
    progress: bool | None,
    stream: TextIO | None,
    tip_every: int,
    checkpoint_every: float,
    faults: tuple[Fault, ...] = (),
) -> Recording:
    """:meth:`Plant.execute` (see there)."""
    if not isinstance(experiment, Experiment):
        raise InputError(f"experiment must be an Experiment, not {type(experiment).__name__}")
    samples = experiment.samples(plant.control_period)
    if samples > MAX_SAMPLES:
        raise InputError(
            f"experiment {experiment.name!r}: its duration needs {samples} periods; runs are limited to "
            f"{MAX_SAMPLES} ({MAX_SAMPLES * plant.control_period:.0f} s of robot time): split it",
            argument="duration",
        )
    if isinstance(tip_every, bool) or not isinstance(tip_every, numbers.Integral) or not 1 <= tip_every <= MAX_SAMPLES:
        raise InputError(f"tip_every must be an integer in [1, {MAX_SAMPLES}], not {tip_every!r}")
    tip_every = int(tip_every)
    if isinstance(checkpoint_every, bool) or not isinstance(checkpoint_every, int | float):
        raise InputError(f"checkpoint_every must be a number of seconds, not {checkpoint_every!r}")
    if not (math.isfinite(checkpoint_every) and checkpoint_every > 0):
        raise InputError(f"checkpoint_every must be positive and finite [s], not {checkpoint_every!r}")
    if progress is not None and not isinstance(progress, bool):
        raise InputError(f"progress must be True, False or None, not {progress!r}")
    target = None
    if save_to is not None:
        target = check_writable(save_to, "save_to")
        check_writable(truth_path(target), "save_to (its truth record)")
    # BLAS threads spinning up for the small matrices of the settling and of the Python loop's
    # periods cost milliseconds and a second core: one thread for the whole execution
    with single_thread():
        run = _start(plant, experiment, samples, tip_every, faults)
        checkpoint = max(1, round(checkpoint_every / plant.control_period))
        show = progress if progress is not None else experiment.duration >= 30.0
        bar = None
        if show:
            from tqdm.auto import tqdm

            bar = tqdm(
                total=round(samples * plant.control_period, 3), unit="s", desc=experiment.name,
                file=stream if stream is not None else sys.stderr, leave=False,
            )  # fmt: skip
        try:
            run.loop(checkpoint, target, bar)
        except BaseException as error:
            if target is not None and run.done > 0:
                run.save(target, partial=f"interrupted by {type(error).__name__}: {error}")
            raise
        finally:
            plant.mechanics.restore()  # faults end with the run
            if bar is not None:
                bar.close()
    recording = run.recording()
    plant.last_truth = run.truth()
    if target is not None:
        recording.save(target)
        plant.last_truth.save(truth_path(target))
    return recording


def _start(plant: Plant, experiment: Experiment, samples: int, tip_every: int, faults: tuple[Fault, ...]) -> _Run:
    """The rig brought to the experiment's start, its controller checked and reset: the run."""
    if experiment.start is not None:
        plant.settle(experiment.start, experiment.conversion, held_command=experiment.held_command)
    elif experiment.held_command is not None:
        plant.hold(experiment.held_command)
    controller = experiment.controller()
    period = getattr(controller, "period", None)
    if not isinstance(period, int | float) or abs(float(period) - plant.control_period) > 1e-9 * plant.control_period:
        raise InputError(
            f"the controller runs at a period of {period!r} s, the rig at {plant.control_period} s: "
            "build it for the rig"
        )
    controller.reset()
    return _Run(plant, experiment, controller, samples, tip_every, faults)


class _Run:
    """One execution's state."""

    def __init__(
        self, plant: Plant, experiment: Experiment, controller: object, samples: int, tip_every: int,
        faults: tuple[Fault, ...],
    ) -> None:  # fmt: skip
        self.plant, self.experiment, self.controller = plant, experiment, controller
        period = plant.control_period
        self.faults = faults
        self.schedule = FaultSchedule(faults, period)
        self.samples, self.tip_every = samples, tip_every
        self.buffers = _Buffers(samples, tip_every)
        self.done = 0
        self.run_id = uuid.uuid4().hex
        self.events: list[Event] = []
        self.controller_events: list[Event] = []
        self.limit_edges = 0
        self.crash: str | None = None
        self.segments: Segments | None = None  # the compiled stretches, where the run takes them
        self._derated = plant.amplifiers.derated.copy()  # the amplifiers' derating at the last event
        conversion = experiment.conversion
        self._zero = np.ascontiguousarray(conversion.theta_at_zero)
        self._resolution = np.ascontiguousarray(conversion.link_resolution)
        self.capture_every = plant.mocap.every(plant.control_period) if experiment.capture else 0
        if experiment.capture:
            plant.mocap.reset()
        plant.mechanics.contacts.clear()

    def loop(self, checkpoint: int, target: object, bar: object) -> None:
        """Every period: stretches in the compiled loop where it can take them
        (:class:`~obr_pin.sim.segment.Segments`), the rest one by one in :meth:`_period`."""
        self._prepare()
        samples = self.samples
        segments = self.segments = Segments.for_run(self)
        tick_of_bar, shown = max(1, samples // 200), 0
        k = 0
        while k < samples:
            if segments is not None:
                limit = samples if target is None else min(samples, (k // checkpoint + 1) * checkpoint)
                reached, python = segments.advance(k, limit)
                if reached > k:
                    k = self.done = reached
                    shown = self._after(k, checkpoint, target, bar, tick_of_bar, shown)
                if not python or k >= samples:
                    continue
            crashed = self._period(k)
            k += 1
            if crashed:
                break
            shown = self._after(k, checkpoint, target, bar, tick_of_bar, shown)

    def _after(self, done: int, checkpoint: int, target: object, bar: object, tick_of_bar: int, shown: int) -> int:
        """The progress bar and the checkpoints once ``done`` periods ran; returns the bar's ticks shown."""
        if bar is not None and done // tick_of_bar > shown:
            bar.update(round((done // tick_of_bar - shown) * tick_of_bar * self.plant.control_period, 3))  # type: ignore[attr-defined]
            shown = done // tick_of_bar
        if target is not None and done % checkpoint == 0 and done < self.samples:
            self.save(target, partial="checkpoint: the run went on")
        return shown

    def _prepare(self) -> None:
        """The run's constant inputs: the time channel, a reference known in advance."""
        b, source = self.buffers, self.experiment.reference
        b.t[:] = np.arange(self.samples) * self.plant.control_period
        self.tabled = isinstance(source, ReferenceTable | HeldReference)
        if self.tabled:  # the whole reference is known: fill its channels at once
            self._fill_reference(source)  # type: ignore[arg-type]
        self._has_rate = not self.tabled or isinstance(source, HeldReference) or source.dtheta is not None  # type: ignore[union-attr]
        self._has_acceleration = (
            not self.tabled or isinstance(source, HeldReference) or source.ddtheta is not None  # type: ignore[union-attr]
        )
        self.noisy = self.plant.encoders.noise_counts > 0.0
        self.previous_limited = np.zeros(5, dtype=np.bool_)

    def _period(self, k: int) -> bool:
        """Period k in Python (see the module docstring); returns whether the robot crashed in it."""
        plant, b, mechanics, conversion = self.plant, self.buffers, self.plant.mechanics, self.experiment.conversion
        encoders, period = plant.encoders, plant.control_period
        t = b.t[k]
        counts, theta = np.empty(5, dtype=np.int64), np.empty(5)
        _kernels.sense(
            mechanics.motor_angle, encoders.zero, encoders.counts_per_rad, self._zero, self._resolution, counts, theta,
            b.counts[k],
        )  # fmt: skip
        if self.noisy:
            counts += np.round(encoders.noise(5)).astype(np.int64)
            b.counts[k] = counts
            theta = conversion.theta(counts)
        onset = self.schedule.next_onset
        if onset is not None and k >= onset:
            self.schedule.strike(k, plant)
        if self.schedule.encoder_faulty:
            counts = self.schedule.counts(counts)
            b.counts[k] = counts
            theta = conversion.theta(counts)
        if self.tabled:
            reference = Reference.trusted(
                b.reference[k].copy(),  # copies: the controller may edit them
                b.rate[k].copy() if self._has_rate else None,
                b.acceleration[k].copy() if self._has_acceleration else None,
            )
        else:
            reference = reference_at(self.experiment.reference, k, t)
            b.reference[k] = reference.theta
            b.rate[k] = np.nan if reference.dtheta is None else reference.dtheta
            b.acceleration[k] = np.nan if reference.ddtheta is None else reference.ddtheta
        command = finite_vector(
            self.controller.update(t, Measurement(counts, theta), reference),  # type: ignore[attr-defined]
            5,
            "the controller's motor torque",
        ).copy()  # the controller may keep and edit its array
        _kernels.record_state(
            k, mechanics.q, mechanics.v, mechanics.axes, mechanics.motor_angle, mechanics.motor_speed,
            mechanics.tendon, mechanics.stop_torque, command, b.theta, b.dtheta, b.motor_angle, b.motor_speed,
            b.tendon, b.stop, b.command,
        )  # fmt: skip
        if k % self.tip_every == 0:
            b.tip_t[k // self.tip_every], b.tip[k // self.tip_every] = t, mechanics.needle_tip()
        if self.capture_every and k % self.capture_every == 0:
            plant.mocap.capture(t, mechanics.q)
        disturbance = self.schedule.disturbance(k)
        derating = plant._advance(command, b.applied[k], b.limited[k], disturbance)
        self.done = k + 1
        if _kernels.limiting_began(b.limited[k], self.previous_limited) or derating or mechanics.contacts:
            self._rig_events(k, t + period, derating)
        if mechanics.crash is not None:
            self.crash = mechanics.crash
            self.events.append(Event(t + period, "crash", mechanics.crash, mechanics.crash_axis))
            return True
        return False

    def _fill_reference(self, source: ReferenceTable | HeldReference) -> None:
        """The channels of a reference known in advance, all rows at once (a table holds its last row)."""
        b, n = self.buffers, self.samples
        if isinstance(source, HeldReference):
            b.reference[:] = source.theta
            b.rate[:] = 0.0
            b.acceleration[:] = 0.0
            return
        rows = np.minimum(np.arange(n), len(source) - 1)
        b.reference[:] = source.theta[rows]
        b.rate[:] = np.nan if source.dtheta is None else source.dtheta[rows]
        b.acceleration[:] = np.nan if source.ddtheta is None else source.ddtheta[rows]

    def _rig_events(self, k: int, t: float, derating: bool) -> None:
        limited = self.buffers.limited[k]
        before = self.buffers.limited[k - 1] if k > 0 else np.zeros(5, dtype=np.bool_)
        if np.any(limited & ~before):
            for i in np.flatnonzero(limited & ~before).tolist():
                self.limit_edges += 1
                if self.limit_edges <= _MAX_LIMIT_EVENTS:
                    self.events.append(Event(t, "saturation", "the amplifier limited the command", i + 1))
        if derating:
            derated_now = self.plant.amplifiers.derated
            for i in np.flatnonzero(derated_now != self._derated).tolist():
                derated = bool(derated_now[i])
                self.events.append(
                    Event(
                        t,
                        "current_limit",
                        "peak current budget spent: continuous limit" if derated else "back to the peak limit",
                        i + 1,
                    )
                )
            self._derated = derated_now.copy()
        contacts = self.plant.mechanics.contacts
        if contacts:
            for contact in contacts:
                side = "lower" if contact.side < 0 else "upper"
                detail = f"{side} stop at {math.degrees(abs(contact.speed)):.2f} deg/s"
                self.events.append(Event(t, "stop_contact", detail, contact.axis))
            contacts.clear()

    def _all_events(self) -> tuple[Event, ...]:
        self.controller_events.extend(events_of(self.controller))
        events = list(self.events)
        if self.limit_edges > _MAX_LIMIT_EVENTS:
            events.append(
                Event(self.done * self.plant.control_period, "saturation",
                      f"{self.limit_edges - _MAX_LIMIT_EVENTS} further limiting onsets not listed")
            )  # fmt: skip
        return stack_events(events, self.controller_events)

    def recording(self, samples: int | None = None, partial: str | None = None) -> Recording:
        n = self.done if samples is None else samples
        b, experiment, plant = self.buffers, self.experiment, self.plant
        metadata = dict(experiment.metadata)
        metadata["rig"] = {
            "kind": "simulated OBR",
            "control_period": plant.control_period,
            "counts_per_revolution": plant.params.counts_per_revolution,
            "amplifier": plant.params.amplifier.to_json(),  # datasheet limits: published facts
        }
        if partial is not None:
            metadata["partial"] = partial
        stream = plant.mocap.stream() if experiment.capture else None
        recording = Recording(
            name=experiment.name,
            period=plant.control_period,
            t=b.t[:n].copy(),
            reference=b.reference[:n].copy(),
            reference_rate=b.rate[:n].copy(),
            reference_acceleration=b.acceleration[:n].copy(),
            counts=b.counts[:n].copy(),
            command=b.command[:n].copy(),
            applied=b.applied[:n].copy(),
            limited=b.limited[:n].copy(),
            conversion=experiment.conversion,
            events=self._all_events(),
            mocap=stream,
            metadata=metadata,
            run_id=self.run_id,
        )
        return recording.head(n) if stream is not None else recording

    def truth(self, samples: int | None = None) -> TruthRecord:
        n = self.done if samples is None else samples
        b, plant, keeper = self.buffers, self.plant, self.plant.mechanics.keeper
        tips = (n + self.tip_every - 1) // self.tip_every
        applied = b.applied[:n]
        return TruthRecord(
            run_id=self.run_id,
            name=self.experiment.name,
            t=b.t[:n].copy(),
            theta=b.theta[:n].copy(),
            dtheta=b.dtheta[:n].copy(),
            motor_angle=b.motor_angle[:n].copy(),
            motor_speed=b.motor_speed[:n].copy(),
            tendon_torque=b.tendon[:n].copy(),
            stop_torque=b.stop[:n].copy(),
            tip_t=b.tip_t[:tips].copy(),
            tip=b.tip[:tips].copy(),
            parameters=plant.params.to_json(),
            facts={
                "drift_max_m": keeper.drift,
                "step_excursion_max_m": keeper.step_excursion,
                "velocity_error_max": keeper.velocity_error,
                "work_in_j": plant.work_in,
                "dissipated_j": plant.dissipated,
                "substeps": plant.substeps,
                "compiled_periods": 0 if self.segments is None else self.segments.periods,
                "crash": self.crash,
                "faults": [describe(f) for f in self.faults],
                "torque_rms": np.sqrt(np.mean(applied**2, axis=0)).tolist() if n else [0.0] * 5,
                "over_nominal_axes": [
                    int(i) + 1
                    for i in np.flatnonzero(
                        np.sqrt(np.mean(applied**2, axis=0)) > plant.params.amplifier.continuous_torque
                    )
                ]
                if n
                else [],
            },
        )

    def save(self, target: object, *, partial: str) -> None:
        n = self.done
        if n < 1:
            return
        self.recording(n, partial=partial).save(target)  # type: ignore[arg-type]
        self.truth(n).save(truth_path(target))  # type: ignore[arg-type]
