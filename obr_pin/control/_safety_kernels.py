"""Compiled screens of :class:`~obr_pin.control.safety.SafetySupervisor`'s per-period checks.

Each screen runs a check's arithmetic on the quiet path (nothing fires, the usual period) and
commits its state only then; where something would fire it changes nothing and says so, and the
supervisor runs the check's Python form, which records the event (the messages, the stop). The
screens' conditions are those of the Python forms, term by term.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt

__all__ = ["encoder_screen", "watch_screen"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
_jit = numba.njit(cache=True, nogil=True)


@_jit
def encoder_screen(
    counts: IntArray,
    offset: IntArray,
    history: IntArray,
    history_length: int,
    command: FloatArray,
    hold: FloatArray,
    breakaway: FloatArray,
    jump_counts: FloatArray,
    frozen: BoolArray,
    frozen_ticks: int,
    unchanged: IntArray,
) -> bool:
    """The encoder checks without an event: True when no count jumps (second difference of the
    corrected counts beyond ``jump_counts``) and no axis newly stalls (its corrected count unchanged
    for ``frozen_ticks`` periods while |command - hold| > 1.3 breakaway + 0.05 |hold|); then
    ``unchanged`` and ``history`` ((2, n): row 1 the last corrected counts, row 0 the one before;
    ``history_length`` of them valid) are updated. False: nothing changed."""
    n = counts.shape[0]
    if history_length >= 2:
        for i in range(n):
            jump = counts[i] - offset[i] - (2 * history[1, i] - history[0, i])
            if abs(jump) > jump_counts[i]:
                return False
    if history_length >= 1:
        fresh = np.empty(n, dtype=np.int64)
        for i in range(n):
            same = counts[i] - offset[i] == history[1, i]
            pushing = abs(command[i] - hold[i]) > 1.3 * breakaway[i] + 0.05 * abs(hold[i])
            fresh[i] = unchanged[i] + 1 if same and pushing else 0
            if fresh[i] >= frozen_ticks and not frozen[i]:
                return False
        for i in range(n):
            unchanged[i] = fresh[i]
    for i in range(n):
        history[0, i] = history[1, i]
        history[1, i] = counts[i] - offset[i]
    return True


@_jit
def watch_screen(
    theta: FloatArray,
    stretch: FloatArray,
    theta_ref: FloatArray,
    jacobian: FloatArray,
    axis_error: float,
    tip_error: float,
    has_target: bool,
    tip_cached: FloatArray,
    pose_cached: FloatArray,
    entry: FloatArray,
    direction: FloatArray,
    max_depth: float,
    has_rate: bool,
    dtheta_ref: FloatArray,
    max_speed: float,
) -> tuple[bool, float]:
    """(quiet, estimated tip error [m]) of the tracking, depth and speed checks: quiet when no
    axis is more than ``axis_error`` [rad] off (the readings less the stretch against the
    reference), the tip estimate |J_tip error| is within ``tip_error``, and with a target the
    linearised reference tip is neither deeper than 1.01 ``max_depth`` past the entry (on the
    needle line) nor, inside, faster than 1.01 ``max_speed``."""
    n = theta.shape[0]
    error = np.empty(n)
    worst = 0.0
    for i in range(n):
        error[i] = theta[i] - stretch[i] - theta_ref[i]
        worst = max(worst, abs(error[i]))
    tip = np.empty(3)
    _tip_rows(jacobian, error, tip)
    size = math.sqrt(tip[0] ** 2 + tip[1] ** 2 + tip[2] ** 2)
    if worst > axis_error or size > tip_error:
        return False, size
    if not has_target:
        return True, size
    for i in range(n):
        error[i] = theta_ref[i] - pose_cached[i]  # reused: the reference's change since the refresh
    offset = np.empty(3)
    _tip_rows(jacobian, error, offset)
    depth = 0.0
    for r in range(3):
        offset[r] += tip_cached[r] - entry[r]
        depth += offset[r] * direction[r]
    off_line = 0.0
    for r in range(3):
        off_line += (offset[r] - depth * direction[r]) ** 2
    if math.sqrt(off_line) > tip_error:
        depth = -math.inf
    if depth > max_depth * 1.01:
        return False, size
    if depth > 0.0 and has_rate:
        _tip_rows(jacobian, dtheta_ref, tip)
        if math.sqrt(tip[0] ** 2 + tip[1] ** 2 + tip[2] ** 2) > max_speed * 1.01:
            return False, size
    return True, size


@_jit
def _tip_rows(jacobian: FloatArray, vector: FloatArray, out: FloatArray) -> None:
    """out (3,) = J[:3] vector: the needle tip's rows of the (6, n) Jacobian times ``vector`` (n,)."""
    for r in range(3):
        total = 0.0
        for i in range(vector.shape[0]):
            total += jacobian[r, i] * vector[i]
        out[r] = total
