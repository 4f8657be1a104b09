"""Stretches of a run in one compiled call: the simulated rig's fast path.

A period in the Python loop of :mod:`obr_pin.sim.runner` costs the interpreter some 30 us around
the mechanics' compiled arithmetic and Pinocchio's dynamics; :class:`Segments` runs the periods
between the ones only Python does in :func:`obr_pin.sim._kernels.segment.run_segment` instead, with
the controller's law compiled (:mod:`obr_pin._law_kernels`) and Pinocchio called through the native
shim (:mod:`obr_pin.closed_loop.native`). The numbers are those of the Python loop, bit for bit: both
run the same kernels on the same state, and a period with an event (a stop contact, an amplifier's
limiting onset or derating, a crash, a residual the pull-back cannot absorb, a non-finite command)
is undone by the kernel and run by the Python loop (``tests/sim/test_segment.py``).

A run takes the fast path when the native shim is available (``Mechanics.native``), the controller
offers a compiled law (``compiled_law()`` returning a :class:`~obr_pin._law_kernels.CompiledLaw`),
the reference is a table (:class:`~obr_pin.experiment.protocol.ReferenceTable`,
:class:`~obr_pin.experiment.protocol.HeldReference`) and the encoders are noise-free; otherwise, and
for the periods of fault onsets, active encoder faults and torque spikes, motion capture, the loop
check (every :data:`~obr_pin.sim.closure.CHECK_PERIODS`) and the pseudo-inverses' refresh (every
:data:`~obr_pin.sim.closure.REFRESH_PERIODS`), the Python loop runs. ``OBR_PIN_NATIVE=0`` turns the
shim, and with it this path, off.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from obr_pin._law_kernels import LAW_CT, LAW_PD, CompiledLaw
from obr_pin.experiment.protocol import HeldReference, ReferenceTable
from obr_pin.sim._kernels.segment import run_segment
from obr_pin.sim.closure import CHECK_PERIODS

if TYPE_CHECKING:
    from obr_pin.sim.runner import _Run

__all__ = ["Segments"]

_KNOWN_LAWS = (LAW_PD, LAW_CT)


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
        self._first_tick = plant.mechanics.tick
        self._periods = 0  # run in segments (a diagnostic)

    @classmethod
    def for_run(cls, run: _Run) -> Segments | None:
        """The fast path for ``run``, or None where it cannot take the run (see the module docstring)."""
        mechanics = run.plant.mechanics
        if mechanics.native is None or run.noisy:
            return None
        if not isinstance(run.experiment.reference, ReferenceTable | HeldReference):
            return None
        offer = getattr(run.controller, "compiled_law", None)
        law = offer() if callable(offer) else None
        if not isinstance(law, CompiledLaw) or law.kind not in _KNOWN_LAWS:
            return None
        return cls(run, law)

    @property
    def periods(self) -> int:
        """Periods run in segments so far."""
        return self._periods

    def advance(self, k: int, limit: int) -> tuple[int, bool]:
        """Run periods from ``k`` (at most to ``limit``, exclusive) compiled, the keeper's refresh
        before them where due (as ``Mechanics.advance`` does it). Returns the first period not run
        and whether the Python loop must run it (an event, a fault, a capture; always where no period
        ran)."""
        run, mechanics = self._run, self._mechanics
        if run._encoder_faulty or run._spikes or mechanics.crash is not None:
            return k, True
        stop, python = limit, False
        if run._due and run._due[0][0] < stop:
            stop, python = run._due[0][0], True
        if run.capture_every:
            capture = -(-k // run.capture_every) * run.capture_every
            if capture < stop:
                stop, python = capture, True
        if stop <= k:
            return k, True
        mechanics.begin_period()  # the refresh, if due, at the state
        tick = mechanics.tick  # at the start of period k
        due = self._keeper.refresh_due()
        assert due is not None and due > tick  # begin_period refreshed
        stop = min(stop, k + due - tick)  # before the period that refreshes again
        reached = self._run_segment(k, stop)
        return reached, python or reached < stop  # below stop: the kernel left that period to Python

    def _run_segment(self, k: int, stop: int) -> int:
        """Periods ``k .. stop - 1`` in the kernel; returns the first period not run."""
        run, plant, mechanics, keeper = self._run, self._run.plant, self._mechanics, self._keeper
        encoders, amplifiers, law = plant.encoders, plant.amplifiers, self._law
        pending = np.array(plant._pending, dtype=float)  # the command the amplifiers see next (a copy)
        daq = (
            encoders.zero, float(encoders.counts_per_rad), run._zero, run._resolution, amplifiers._constant,
            amplifiers._continuous, amplifiers._peak, amplifiers._budget, amplifiers.thermal, amplifiers.derated,
            pending, run.previous_limited, float(plant.control_period),
        )  # fmt: skip
        mech, keep = mechanics.segment_arguments(), keeper.segment_arguments()
        assert mech is not None and keep is not None  # for_run checked the shim, begin_period refreshed
        if law.load is not None:
            law.load()
        compiled = law.arguments
        reached = int(
            run_segment(k, stop, mechanics.tick, CHECK_PERIODS, daq, mech, keep, self._tip, self._channels, compiled)
        )
        periods = reached - k
        if periods:
            plant._pending = pending
            mechanics.tick += periods
            plant._ticks += periods
            plant.time = plant._ticks * plant.control_period
            law.finish(float(run.buffers.t[reached - 1]))
            self._periods += periods
        return reached
