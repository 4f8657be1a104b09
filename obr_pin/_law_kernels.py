"""Controller laws a rig can run inside its own compiled loop, and the seam they pass through.

A controller's ``update`` costs a Python call, a ``Measurement`` and a ``Reference`` a period (about
10 us); where its law is plain arithmetic on arrays it can also offer it compiled: ``compiled_law()``
returns a :class:`CompiledLaw` (or None where this configuration has none), and a rig that runs
periods in compiled code (the simulated rig, :mod:`obr_pin.sim.segment`) calls :func:`law_tick`
instead of ``update`` for the periods of a segment. The law's state lives in the controller's own
array (``CompiledLaw.state``, edited in place by both routes), so the per-period ``update`` and the
compiled loop compute the same numbers, bit for bit (``tests/sim/test_segment.py``); after a segment
the rig calls ``finish(t)`` with the time of the segment's last period, so the controller's Python
side (the time of its last sample) follows.

This module sits below every package (it imports nothing of obr_pin): the controllers
(:mod:`obr_pin.control`) and the rig (:mod:`obr_pin.sim`) both build on it, and neither on the other.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numba
import numpy as np
import numpy.typing as npt

__all__ = ["LAW_PD", "CompiledLaw", "law_tick", "pd_command"]

FloatArray = npt.NDArray[np.float64]
_jit = numba.njit(cache=True, nogil=True)

#: :class:`~obr_pin.control.JointPD` without a model-based feed-forward. parameters rows: kp, kd,
#: bias, gravity (a constant G, zero), gear ratio, (1 / T, blend, 0, 0, 0); state rows: the previous
#: sample, the rate, (1 if there is a previous sample, 0, 0, 0, 0).
LAW_PD = 1


class CompiledLaw(NamedTuple):
    """A controller's law as :func:`law_tick` runs it.

    Attributes:
        kind: which law (:data:`LAW_PD`).
        parameters: (rows, 5) float64, constant during a run (the layout of the kind's docstring).
        state: (rows, 5) float64, the controller's own state, edited in place a tick.
        finish: called after a segment with the time [s] of its last period.
    """

    kind: int
    parameters: FloatArray
    state: FloatArray
    finish: Callable[[float], None]


@_jit
def pd_command(
    theta: FloatArray,
    target: FloatArray,
    previous: FloatArray,
    rate: FloatArray,
    has_previous: bool,
    inverse_period: float,
    blend: float,
    kp: FloatArray,
    kd: FloatArray,
    bias: FloatArray,
    gravity: FloatArray,
    gear_ratio: FloatArray,
    rate_out: FloatArray,
    out: FloatArray,
) -> None:
    """:class:`~obr_pin.control.JointPD`'s law per axis, in its order: with a previous sample the
    rate (theta - previous) / T (blended: rate + a (difference - rate)) into ``rate_out`` (else
    ``rate`` is kept; ``rate_out`` may be ``rate``), previous <- theta, then
    u = r (Kp (target - theta) - Kd rate + bias + G)."""
    for i in range(theta.shape[0]):
        new_rate = rate[i]
        if has_previous:
            difference = (theta[i] - previous[i]) * inverse_period
            new_rate = difference if blend == 1.0 else rate[i] + blend * (difference - rate[i])
        rate_out[i] = new_rate
        previous[i] = theta[i]
        tau = kp[i] * (target[i] - theta[i]) - kd[i] * new_rate
        tau = tau + bias[i]
        tau = tau + gravity[i]
        out[i] = gear_ratio[i] * tau


@_jit
def law_tick(kind: int, parameters: FloatArray, state: FloatArray, theta: FloatArray, target: FloatArray,
             command: FloatArray) -> bool:  # fmt: skip
    """One tick of the law ``kind`` on the measured angles ``theta`` and the reference angles
    ``target`` [rad] into ``command`` (5,) [N m, motor side]; False for a kind this build does not
    know (the rig then runs the controller's ``update``)."""
    if kind == LAW_PD:
        pd_command(
            theta, target, state[0], state[1], state[2, 0] != 0.0, parameters[5, 0], parameters[5, 1], parameters[0],
            parameters[1], parameters[2], parameters[3], parameters[4], state[1], command,
        )  # fmt: skip
        state[2, 0] = 1.0
        return True
    return False
