"""Stretches of a run in one compiled call: the simulated rig's fast path.

A period in the Python loop of :mod:`obr_pin.sim.runner` costs the interpreter some 30 us around
the mechanics' compiled arithmetic and Pinocchio's dynamics; :class:`Segments` runs the periods
between the ones only Python does in :func:`obr_pin.sim._kernels.segment.run_segment` instead, with
the controller's law compiled (:mod:`obr_pin._law_kernels`) and Pinocchio called through the native
shim (:mod:`obr_pin.closed_loop.native`). The numbers are those of the Python loop, bit for bit: both
run the same kernels on the same state, and a period with an event is undone by the kernel and run
by the Python loop (``tests/sim/test_segment.py``): a stop contact begun or ended, an amplifier's
limiting onset or derating change, a controller's clipping onset, a crash or a passive joint at its
stop, a residual the pull-back cannot absorb, a drifted state the loop check must close, a
non-finite command, a state the believed model's fused dynamics leave to Python.

A run takes the fast path when the native shim is available (``Mechanics.native``), the controller
offers a compiled law that is its own ``update``'s (:func:`compiled_law_of`), the reference is a
table (:class:`~obr_pin.experiment.protocol.ReferenceTable`,
:class:`~obr_pin.experiment.protocol.HeldReference`) and the encoders are noise-free. The loop
check (every :data:`~obr_pin.sim.closure.CHECK_PERIODS`) and the pseudo-inverses' refresh (every
:data:`~obr_pin.sim.closure.REFRESH_PERIODS`) run in the kernel. Fault onsets,
motion-capture samples and the periods of active encoder faults and torque spikes run in the
Python loop. ``OBR_PIN_NATIVE=0`` turns the shim, and with it this path, off.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from obr_pin.errors import InputError
from obr_pin.experiment.compiled_law import LAW_CT, LAW_SHAPES, CompiledLaw
from obr_pin.experiment.protocol import HeldReference, ReferenceTable
from obr_pin.sim._kernels.segment import run_segment
from obr_pin.sim.closure import CHECK_PERIODS

if TYPE_CHECKING:
    from obr_pin.sim.runner import _Run

__all__ = ["Segments", "compiled_law_of"]

_CT_EXTRA = 8  # the entries of a computed-torque law's extra (obr_pin.experiment.compiled_law.LAW_CT)


def compiled_law_of(controller: object) -> CompiledLaw | None:
    """The controller's compiled law, where its own ``update`` is the law's: ``compiled_law`` and
    ``update`` defined by the same class (a subclass that overrides ``update``, an instance whose
    ``update`` was replaced, a proxy forwarding attributes keep their ``update``: None).

    Raises:
        InputError: the law offered is malformed (a kind this build does not know, arrays of the
            wrong shape, type or layout): compiled code would read past them.
    """
    kind = type(controller)
    owner = next((c for c in kind.__mro__ if "compiled_law" in vars(c)), None)
    if owner is None or "update" in vars(controller) or getattr(kind, "update", None) is not vars(owner).get("update"):
        return None
    law = owner.compiled_law(controller)  # type: ignore[attr-defined]
    if law is None:
        return None
    name = kind.__name__
    if not isinstance(law, CompiledLaw) or law.kind not in LAW_SHAPES:
        raise InputError(
            f"{name}.compiled_law() must return a CompiledLaw of a known kind {tuple(LAW_SHAPES)}, not {law!r}"
        )
    for array, shape, what in zip(
        (law.parameters, law.state), LAW_SHAPES[law.kind], ("parameters", "state"), strict=True
    ):
        if not (
            isinstance(array, np.ndarray) and array.dtype == np.float64 and array.shape == shape
            and array.flags.c_contiguous and array.flags.writeable
        ):  # fmt: skip
            raise InputError(f"{name}.compiled_law(): {what} must be a writeable C-contiguous float64 array {shape}")
    if law.kind == LAW_CT and not (isinstance(law.extra, tuple) and len(law.extra) == _CT_EXTRA):
        raise InputError(f"{name}.compiled_law(): a computed-torque law needs its {_CT_EXTRA} extra arrays")
    return law


class Segments:
    """The compiled stretches of one run (built by :meth:`for_run`)."""

    def __init__(self, run: _Run, law: CompiledLaw) -> None:
        self._run, self._law = run, law
        plant = run.plant
        self._mechanics, self._keeper = plant.mechanics, plant.mechanics.keeper
        b = run.buffers
        self._channels = (
            b.t, b.counts, b.reference, b.rate, b.acceleration, b.command, b.applied, b.limited, b.theta, b.dtheta,
            b.motor_angle, b.motor_speed, b.tendon, b.stop, b.tip_t, b.tip,
        )  # fmt: skip
        self._tip = (*plant.mechanics.tip_arguments(), run.tip_every)  # type: ignore[misc]
        self._reached = np.zeros(1, dtype=np.int64)  # the kernel's progress, kept through an interrupt
        self._periods = 0  # run in segments (a diagnostic)

    @classmethod
    def for_run(cls, run: _Run) -> Segments | None:
        """The fast path for ``run``, or None where it cannot take the run (see the module docstring)."""
        mechanics = run.plant.mechanics
        if mechanics.native is None or run.noisy:
            return None
        if not isinstance(run.experiment.reference, ReferenceTable | HeldReference):
            return None
        law = compiled_law_of(run.controller)
        return None if law is None else cls(run, law)

    @property
    def periods(self) -> int:
        """Periods run in segments so far."""
        return self._periods

    def advance(self, k: int, limit: int) -> tuple[int, bool]:
        """Run periods from ``k`` (at most to ``limit``, exclusive, and the run's end) compiled, the
        keeper's refreshes among them where due (as ``Mechanics.advance`` does them). Returns the
        first period not run and whether the Python loop must run it (an event, a fault, a capture, a
        refresh that fails; always where no period ran)."""
        run, mechanics = self._run, self._mechanics
        if run.schedule.active or mechanics.crash is not None:
            return k, True
        stop, python = min(limit, run.samples), False
        onset = run.schedule.next_onset
        if onset is not None and onset < stop:
            stop, python = onset, True
        if run.capture_every:
            capture = -(-k // run.capture_every) * run.capture_every
            if capture < stop:
                stop, python = capture, True
        if stop <= k:
            return k, True
        reached = self._run_segment(k, stop)
        return reached, python or reached < stop  # below stop: the kernel left that period to Python

    def _run_segment(self, k: int, stop: int) -> int:
        """Periods ``k .. stop - 1`` in the kernel; returns the first period not run. The run's
        books (its periods done, the plant's clock, the pending command, the controller's side of the
        law) follow what the kernel completed even when an interrupt arrives as it returns."""
        run, plant, mechanics, keeper = self._run, self._run.plant, self._mechanics, self._keeper
        if not 0 <= k < stop <= run.samples <= len(run.buffers.t):
            raise AssertionError(f"segment {k}..{stop} outside the run's {run.samples} periods")  # a driver bug
        encoders, amplifiers, law = plant.encoders, plant.amplifiers, self._law
        pending = np.array(plant._pending, dtype=float)  # the command the amplifiers see next (a copy)
        daq = (
            encoders.zero, float(encoders.counts_per_rad), run._zero, run._resolution, amplifiers._constant,
            amplifiers._continuous, amplifiers._peak, amplifiers._budget, amplifiers.thermal, amplifiers.derated,
            pending, run.previous_limited, float(plant.control_period),
        )  # fmt: skip
        mech, keep = mechanics.segment_arguments(), keeper.segment_arguments()
        assert mech is not None and keep is not None  # for_run checked the shim
        if law.load is not None:
            law.load()
        compiled, progress = law.arguments, self._reached
        progress[0] = k
        try:
            run_segment(k, stop, mechanics.tick, CHECK_PERIODS, daq, mech, keep, self._tip, self._channels, compiled,
                        progress)  # fmt: skip
        finally:
            reached = int(progress[0])
            periods = reached - k
            if periods:
                plant._pending = pending
                mechanics.tick += periods
                plant._ticks += periods
                plant.time = plant._ticks * plant.control_period
                law.finish(float(run.buffers.t[reached - 1]))
                self._periods += periods
                run.done = reached
        return reached
