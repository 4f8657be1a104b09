"""The thesis test path of the insertion job (ch. VI): its settings, its needle line, its plan.

:class:`PathSettings` says where and how fast; :func:`path_targets` turns them into the needle line
in {B}, planned from the design model's front gimbal at home (as an ultrasound target would be
given, independent of any calibration); :func:`plan_path` plans the path on a belief's model from
its home (:func:`~obr_pin.control.references.insertion_trajectory`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from threadpoolctl import threadpool_limits

from obr_pin.control import Belief
from obr_pin.control.references import InsertionTarget, Trajectory, insertion_target, insertion_trajectory
from obr_pin.errors import InputError

__all__ = ["PathSettings", "path_targets", "plan_path"]


@dataclass(frozen=True)
class PathSettings:
    """The test path (thesis ch. VI): the needle ``angle_deg`` below horizontal in the y-z plane of
    {B}, the skin ``entry_mm`` past the front gimbal on that line, ``depth_mm`` into the tissue at
    a peak ``speed_mm_s`` (robotic insertions run at 1-10 mm/s), the same line back, home; joint
    moves at a peak ``joint_speed_deg_s``, rests of ``dwell_s`` between segments.

    The approach ends ``standoff_mm`` before the skin, and the straight line starts there: a
    joint-space approach's arc overshoots its end's plane by a few millimetres (4 mm with the
    defaults) on the needle line, which at the skin would push the needle in at the approach's
    speed (the supervisor refuses such a path)."""

    angle_deg: float = 30.0
    depth_mm: float = 25.0
    speed_mm_s: float = 10.0
    entry_mm: float = 80.0
    standoff_mm: float = 10.0
    joint_speed_deg_s: float = 10.0
    dwell_s: float = 0.3

    @classmethod
    def quick(cls) -> PathSettings:
        """The shortened path of the tests: 10 mm at 10 mm/s, joint moves at 20 deg/s."""
        return cls(depth_mm=10.0, speed_mm_s=10.0, joint_speed_deg_s=20.0, dwell_s=0.2)


def path_targets(settings: PathSettings) -> tuple[InsertionTarget, InsertionTarget]:
    """(skin, line): the insertion into the tissue (the supervisor's target: depth and speed limits
    past the skin) and the straight line the path follows, from the standoff to the deepest point;
    both in {B}, from the design model (module docstring)."""
    robot = Belief.design().robot
    skin = insertion_target(
        robot,
        angle=math.radians(settings.angle_deg),
        entry_beyond=settings.entry_mm * 1e-3,
        depth=settings.depth_mm * 1e-3,
        speed=settings.speed_mm_s * 1e-3,
    )
    if not (math.isfinite(settings.standoff_mm) and 0.0 <= settings.standoff_mm < settings.entry_mm):
        raise InputError(f"standoff_mm must be in [0, entry_mm), not {settings.standoff_mm!r}")
    standoff = settings.standoff_mm * 1e-3
    line = InsertionTarget(skin.entry - standoff * skin.direction, skin.direction, skin.depth + standoff, skin.speed)
    return skin, line


def plan_path(belief: Belief, target: InsertionTarget, settings: PathSettings) -> Trajectory:
    """The path on the belief's model from its home (module docstring).

    Raises:
        UnreachableError: a point of the path is out of reach or past a limit.
    """
    robot = belief.robot
    with threadpool_limits(1):
        return insertion_trajectory(
            robot,
            robot.home,
            target,
            joint_speed=math.radians(settings.joint_speed_deg_s),
            dwell=settings.dwell_s,
        )
