"""The seam between a robot (simulated or real) and the software that runs experiments on it.

A :class:`Controller` turns measurements and references into motor torques; an :class:`Experiment`
is a plan (what to run, for how long, from where, believing what about the encoders), not a run; a
:class:`Rig` executes an experiment and returns a :class:`~obr_pin.experiment.recording.Recording`
of what a real DAQ and motion capture would give. Identification and control see nothing else of
the robot. A simulated rig keeps its truth in a record of its own, which only graders open.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from obr_pin.errors import InputError
from obr_pin.experiment.signals import AXES, EncoderConversion, Measurement, Reference
from obr_pin.frozen import FrozenDict
from obr_pin.validation import finite_vector, positive_number

if TYPE_CHECKING:
    import os

    from obr_pin.experiment.recording import Recording

__all__ = [
    "Controller",
    "Event",
    "Experiment",
    "HeldReference",
    "ReferenceSource",
    "ReferenceTable",
    "Rig",
    "reference_at",
]

FloatArray = npt.NDArray[np.float64]


@runtime_checkable
class Controller(Protocol):
    """A discrete-time controller: motor torques [N m] (5,) for each measurement.

    ``period`` [s] is the rate it was designed for (a rig refuses another); ``reset()`` forgets
    everything a previous run left (rigs call it before every run, so one controller serves many);
    ``update(t, measurement, reference)`` is called once a period, ``t`` [s] from the run's start.
    A controller may also have ``drain_events() -> Sequence[Event]`` (its safety events since the
    last call); rigs collect them into the recording. And it may offer its law compiled,
    ``compiled_law() -> CompiledLaw | None`` (:mod:`obr_pin.experiment.compiled_law`), for a rig that runs periods in
    compiled code (the simulated rig: :mod:`obr_pin.sim.segment`); the rig then calls ``update`` only
    for the ticks the compiled law declines (those with events), with the same results.
    """

    period: float

    def reset(self) -> None:
        """Forget the state of any earlier run."""
        ...

    def update(self, t: float, measurement: Measurement, reference: Reference) -> npt.ArrayLike:
        """Motor torques (5,) [N m] to apply from the next period."""
        ...


@dataclass(frozen=True)
class Event:
    """Something a rig or a controller noticed: ``kind`` (e.g. ``"saturation"``, ``"stop_contact"``,
    ``"current_limit"``, ``"crash"``, ``"watchdog"``), at time ``t`` [s], on ``axis`` (1-5, or None
    for the robot), from ``source`` (``"rig"``, ``"controller"``), with a ``detail`` for people."""

    t: float
    kind: str
    detail: str = ""
    axis: int | None = None
    source: str = "rig"

    def to_json(self) -> dict[str, object]:
        return {"t": self.t, "kind": self.kind, "detail": self.detail, "axis": self.axis, "source": self.source}

    @classmethod
    def from_json(cls, value: Mapping[str, Any]) -> Event:
        return cls(float(value["t"]), str(value["kind"]), str(value["detail"]), value["axis"], str(value["source"]))


@dataclass(frozen=True)
class ReferenceTable:
    """A reference sampled at the control period: row k holds for period k, the last row beyond
    the end. ``theta`` (N, 5) [rad]; ``dtheta`` [rad/s] and ``ddtheta`` [rad/s^2] (N, 5) or None."""

    theta: FloatArray
    dtheta: FloatArray | None = None
    ddtheta: FloatArray | None = None

    def __post_init__(self) -> None:
        theta = _table(self.theta, "theta", None)
        object.__setattr__(self, "theta", theta)
        for name in ("dtheta", "ddtheta"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _table(value, name, theta.shape[0]))

    def __len__(self) -> int:
        return int(self.theta.shape[0])

    def at_index(self, k: int) -> Reference:
        """The reference of period ``k`` (>= 0)."""
        row = min(k, self.theta.shape[0] - 1)
        return Reference.trusted(  # checked when the table was built; copies: a controller may not edit it
            self.theta[row].copy(),
            None if self.dtheta is None else self.dtheta[row].copy(),
            None if self.ddtheta is None else self.ddtheta[row].copy(),
        )


@dataclass(frozen=True)
class HeldReference:
    """A constant reference: link angles ``theta`` (5,) [rad], at rest."""

    theta: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "theta", finite_vector(self.theta, AXES, "theta"))

    def at_index(self, k: int) -> Reference:
        return Reference.trusted(self.theta.copy(), np.zeros(AXES), np.zeros(AXES))


#: What an experiment's reference may be: a table, a held pose, or a function of t [s] returning a
#: Reference or link angles (5,) [rad] (module-level functions and partials pickle, lambdas do not).
ReferenceSource = ReferenceTable | HeldReference | Callable[[float], "Reference | npt.ArrayLike"]


def reference_at(source: ReferenceSource, k: int, t: float) -> Reference:
    """The reference of period ``k`` at time ``t`` [s] from any :data:`ReferenceSource`."""
    if isinstance(source, ReferenceTable | HeldReference):
        return source.at_index(k)
    value = source(t)
    return value if isinstance(value, Reference) else Reference(np.asarray(value, dtype=float))


@dataclass(frozen=True)
class Experiment:
    """A plan for one run on a rig.

    Attributes:
        name: a name for the recording (and its file).
        duration: robot time to run [s].
        controller: a factory of the controller (called once per run, in the process that runs it:
            a class or a ``functools.partial``, which pickle, so that experiments can be shipped
            to parallel workers).
        reference: the :data:`ReferenceSource`.
        conversion: the software's encoder conversion (what it believes of gear ratios and the
            encoder zero); the controller's ``Measurement.theta`` comes from it.
        start: link angles (5,) [rad], as the conversion reads them, the robot is brought to and
            settled at before the run; None continues from the rig's present state.
        held_command: motor torques (5,) [N m] the drives hold before the controller's first
            command arrives (the DAQ's one-period delay); None holds zero.
        capture: record motion capture (markers) too.
        metadata: JSON-serialisable facts about the plan (frequency, amplitude, axis, ...), copied
            into the recording.
    """

    name: str
    duration: float
    controller: Callable[[], Controller]
    reference: ReferenceSource
    conversion: EncoderConversion
    start: FloatArray | None = None
    held_command: FloatArray | None = None
    capture: bool = False
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or "/" in self.name or self.name.startswith("."):
            raise InputError(f"experiment name must be a non-empty file-name-safe string, not {self.name!r}")
        object.__setattr__(self, "duration", positive_number(self.duration, "duration", "in seconds"))
        if not callable(self.controller):
            raise InputError(f"controller must be a factory (a class or a partial), not {self.controller!r}")
        if not (isinstance(self.reference, ReferenceTable | HeldReference) or callable(self.reference)):
            raise InputError(
                f"reference must be a ReferenceTable, a HeldReference or a function of t, not {self.reference!r}"
            )
        if not isinstance(self.conversion, EncoderConversion):
            raise InputError(f"conversion must be an EncoderConversion, not {type(self.conversion).__name__}")
        for name in ("start", "held_command"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, finite_vector(value, AXES, name))
        if not isinstance(self.capture, bool):
            raise InputError(f"capture must be True or False, not {self.capture!r}")
        object.__setattr__(self, "metadata", FrozenDict(dict(self.metadata)))

    def samples(self, period: float) -> int:
        """Control periods in the run at ``period`` [s]."""
        count = math.floor(self.duration / period + 0.5)
        if count < 1:
            raise InputError(f"duration {self.duration} s is shorter than one control period ({period} s)")
        return count


class Rig(Protocol):
    """Something that runs experiments: the simulated plant now, a real robot's DAQ later."""

    control_period: float

    def execute(
        self, experiment: Experiment, *, save_to: str | os.PathLike[str] | None = None, progress: bool | None = None
    ) -> Recording:
        """Run ``experiment``; the recording holds measured channels only. With ``save_to`` the
        recording is saved there (checked writable before the run); ``progress`` shows a progress
        bar (None: the rig decides, e.g. for long runs)."""
        ...


def _table(value: object, name: str, rows: int | None) -> FloatArray:
    raw = np.asarray(value)
    if raw.dtype.kind not in "iuf" or raw.ndim != 2 or raw.shape[1] != AXES or raw.shape[0] < 1:
        raise InputError(f"reference {name} must be a real (N, 5) array with N >= 1, not {raw.dtype} {raw.shape}")
    if rows is not None and raw.shape[0] != rows:
        raise InputError(f"reference {name} has {raw.shape[0]} rows, theta has {rows}")
    table = np.array(raw, dtype=float)
    if not np.all(np.isfinite(table)):
        raise InputError(f"reference {name} must be finite (it has NaN or infinite entries)")
    return table


def check_count(value: object, name: str, *, low: int, high: int) -> int:
    """An integer (not a bool) in [low, high]."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not low <= int(value) <= high:
        raise InputError(f"{name} must be an integer in [{low}, {high}], not {value!r}")
    return int(value)


def events_of(controller: object) -> Sequence[Event]:
    """The controller's events since the last call (none if it has no ``drain_events``)."""
    drain = getattr(controller, "drain_events", None)
    return list(drain()) if callable(drain) else []
