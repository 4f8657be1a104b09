"""The faults of one run, tick by tick: when each strikes, and what the struck ones do to a period.

:class:`FaultSchedule` holds a run's :mod:`obr_pin.sim.faults` in the order they strike (the tick
``round(at / T)``), applies the due ones to the mechanics or keeps them (frozen encoders, encoder
jumps, torque spikes), and gives the run loop what a period needs: the faulty counts, the extra
motor torque. The compiled segments (:mod:`obr_pin.sim.segment`) stop before the next onset and
leave the periods with an active encoder fault or spike to the Python loop (:attr:`active`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from obr_pin.sim.faults import BlockedAxis, EncoderJump, Fault, FrozenEncoder, TendonSlip, TorqueSpike

if TYPE_CHECKING:
    from obr_pin.sim.plant import Plant

__all__ = ["FaultSchedule"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


class FaultSchedule:
    """The faults of a run at the control period ``period`` [s] (see the module docstring)."""

    def __init__(self, faults: tuple[Fault, ...], period: float) -> None:
        self.period = period
        # (tick it strikes, position, fault), in order
        self._due = sorted(((round(f.at / period), i, f) for i, f in enumerate(faults)), key=lambda x: x[:2])
        self._frozen: dict[int, int] = {}  # axis index -> the count it froze at
        self._offsets = np.zeros(5, dtype=np.int64)  # encoder jumps [counts]
        self._jumped = False
        self._spikes: list[tuple[int, int, float]] = []  # (axis index, end tick, torque [N m])

    @property
    def next_onset(self) -> int | None:
        """The tick of the next fault to strike (None: none left)."""
        return self._due[0][0] if self._due else None

    @property
    def encoder_faulty(self) -> bool:
        """Whether a struck fault changes the encoders' counts."""
        return bool(self._frozen) or self._jumped

    @property
    def active(self) -> bool:
        """Whether a struck fault acts on every period (an encoder fault, a torque spike)."""
        return self.encoder_faulty or bool(self._spikes)

    def strike(self, k: int, plant: Plant) -> None:
        """Start the faults due by tick ``k`` on ``plant``."""
        mechanics = plant.mechanics
        while self._due and self._due[0][0] <= k:
            _, _, fault = self._due.pop(0)
            axis = fault.axis - 1
            if isinstance(fault, BlockedAxis):
                angle = float(mechanics.q[mechanics.axes[axis]])
                mechanics.block(axis, angle, angle)
            elif isinstance(fault, TendonSlip):
                mechanics.slip_tendon(axis, fault.angle)
            elif isinstance(fault, TorqueSpike):
                self._spikes.append((axis, k + max(1, round(fault.duration / self.period)), fault.torque))
            elif isinstance(fault, FrozenEncoder):
                if axis not in self._frozen:
                    self._frozen[axis] = int(plant.encoders.read(mechanics.motor_angle)[axis] + self._offsets[axis])
            elif isinstance(fault, EncoderJump):
                self._offsets[axis] += fault.counts
                self._jumped = True

    def counts(self, counts: IntArray) -> IntArray:
        """The counts (5,) the faulty encoders give for the true ``counts``."""
        faulty = counts + self._offsets
        for axis, value in self._frozen.items():
            faulty[axis] = value
        return faulty

    def disturbance(self, k: int) -> FloatArray | None:
        """The spikes' motor torque (5,) [N m] in period ``k`` (None where none was struck; spikes
        that ended are dropped)."""
        if not self._spikes:
            return None
        torque = np.zeros(5)
        self._spikes = [(axis, end, value) for axis, end, value in self._spikes if k < end]
        for axis, _, value in self._spikes:
            torque[axis] += value
        return torque
