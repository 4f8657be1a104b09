"""A controller's law offered for a rig's compiled loop: what it holds, per kind of law.

A controller may offer ``compiled_law() -> CompiledLaw | None`` (see
:class:`~obr_pin.experiment.protocol.Controller`); a rig that runs periods in compiled code (the
simulated rig, :mod:`obr_pin.sim.segment`) then runs the law with :func:`obr_pin._law_kernels.law_tick`
and calls the controller's ``update`` only for the ticks the law declines. The arrays' layouts per
kind are below (:data:`LAW_SHAPES` their shapes); a rig checks them before compiled code reads them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

__all__ = ["LAW_CT", "LAW_PD", "LAW_SHAPES", "CompiledLaw"]

FloatArray = npt.NDArray[np.float64]

#: :class:`~obr_pin.control.JointPD` without a model-based feed-forward. parameters rows: kp, kd,
#: bias, gravity (a constant G, zero), gear ratio, (1 / T, blend, 0, 0, 0); state rows: the previous
#: sample, the rate, (1 if there is a previous sample, 0, 0, 0, 0).
LAW_PD = 1
#: :class:`~obr_pin.control.ComputedTorque` on the believed model's fused dynamics (no identified
#: gravity, no stretch). parameters rows: kp, kd, gear ratio, friction_error_rate, torque limit,
#: the rate filter's blend, (T, the friction law's regularisation speed, 1 with friction, 1 for the
#: dynamics at the measured state (0: at the reference), 0); state rows: the filter's previous
#: sample, its rate, (1 once started, saturated ticks, 0, 0, 0), the clipped axes (1/0), the
#: feed-forward; extra: (the friction table (5, 8), the robot's fused dynamics arguments (zero
#: acceleration, then its bound tuple), the M, h, G and torque buffers, a tick's work buffers:
#: reference rate and acceleration, clipped axes).
LAW_CT = 2


#: (parameters, state) shapes of each kind.
LAW_SHAPES = {LAW_PD: ((6, 5), (3, 5)), LAW_CT: ((7, 5), (5, 5))}


class CompiledLaw(NamedTuple):
    """A controller's law as :func:`obr_pin._law_kernels.law_tick` runs it.

    Attributes:
        kind: which law (:data:`LAW_PD`, :data:`LAW_CT`).
        parameters: (rows, 5) float64, constant during a run (the layout of the kind's docstring).
        state: (rows, 5) float64, the controller's own state, edited in place a tick.
        finish: called after a segment with the time [s] of its last period (the controller takes
            its state back where it keeps it elsewhere too).
        load: called before a segment (the controller puts its state into ``state``), or None.
        extra: further arrays of the law (see its kind), or None.
    """

    kind: int
    parameters: FloatArray
    state: FloatArray
    finish: Callable[[float], None]
    load: Callable[[], None] | None = None
    extra: tuple[Any, ...] | None = None

    @property
    def arguments(self) -> tuple[Any, ...]:
        """The law as :func:`obr_pin._law_kernels.law_tick` takes it."""
        if self.extra is None:
            return (self.kind, self.parameters, self.state)
        return (self.kind, self.parameters, self.state, self.extra)
