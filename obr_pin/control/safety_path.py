"""The safety supervisor's check of a path before any motion (:class:`~obr_pin.control.safety.SafetySupervisor`).

:func:`check_path` refuses a path that goes deeper than the depth limit past the skin's entry or
moves the needle faster than the speed limit while inserted.
"""

from __future__ import annotations

import numpy as np

from obr_pin.control.references import PHASES, InsertionTarget, Trajectory
from obr_pin.errors import InputError, UnsafeReferenceError

__all__ = ["check_path"]


def check_path(
    trajectory: Trajectory, target: InsertionTarget | None, *, max_depth: float, max_speed: float, tip_error: float
) -> None:
    """Refuse a path deeper than ``max_depth`` [m] past the entry or faster than ``max_speed``
    [m/s] while inserted, before any motion. The entry is ``target``'s, else the path's first
    insertion sample; inserted means past the entry and within ``tip_error`` [m] of the needle
    line.

    Raises:
        InputError: not a :class:`~obr_pin.control.references.Trajectory`.
        UnsafeReferenceError: the limit, the value, the bound and the time of the first breach.
    """
    if not isinstance(trajectory, Trajectory):
        raise InputError(f"trajectory must be a references.Trajectory, not {type(trajectory).__name__}")
    if target is not None:
        entry, direction = target.entry, target.direction
    else:
        inserting = np.flatnonzero(trajectory.phase == PHASES.index("insert"))
        if not inserting.size:
            return
        entry, direction = trajectory.tip[inserting[0]], trajectory.direction[inserting[0]]
    offset = trajectory.tip - entry
    depth = offset @ direction
    # in the tissue: past the entry and on the needle line (off it by more than the watchdog's
    # tip error the needle is not in: an approach from home passes the entry's plane off the line)
    lateral = np.linalg.norm(offset - np.outer(depth, direction), axis=1)
    depth = np.where(lateral <= tip_error, depth, -np.inf)
    deepest = int(np.argmax(depth))
    if depth[deepest] > max_depth * (1 + 1e-9):
        raise UnsafeReferenceError(
            f"the path goes {depth[deepest] * 1e3:.1f} mm past the entry at t = {trajectory.t[deepest]:.3f} s; "
            f"the limit is {max_depth * 1e3:.1f} mm",
            limit="depth",
            value=float(depth[deepest]),
            bound=max_depth,
            t=float(trajectory.t[deepest]),
        )
    speed = np.linalg.norm(np.diff(trajectory.tip, axis=0), axis=1) / trajectory.period
    inside = (depth[1:] > 0.0) & (depth[:-1] > 0.0)
    if np.any(inside):
        fastest = int(np.argmax(np.where(inside, speed, 0.0)))
        # the path's samples are exact; 1 % allows the finite difference of a min-jerk peak
        if speed[fastest] > max_speed * 1.01:
            raise UnsafeReferenceError(
                f"the needle moves at {speed[fastest] * 1e3:.2f} mm/s inside the tissue at t = "
                f"{trajectory.t[fastest]:.3f} s; the limit is {max_speed * 1e3:.2f} mm/s",
                limit="speed",
                value=float(speed[fastest]),
                bound=max_speed,
                t=float(trajectory.t[fastest]),
            )
