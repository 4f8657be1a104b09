"""The drive-friction protocol: constant-velocity ramps, one axis at a time (thesis ch. V.3).

Contract: :func:`ramp_experiments` returns the experiments to run on a rig (no recording, no fit):
each axis in turn strokes back and forth at the motor speeds of a :class:`RampDesign`, both
directions over the same angles, the others resting at a pose clear of the path margins; the
tracking controller feeds the model's gravity, Coriolis and inertia forward. The recordings go to
:func:`obr_pin.identification.friction_measurement.friction_points`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import numpy.typing as npt

from obr_pin.errors import FitError, InputError
from obr_pin.experiment import AXES, EncoderConversion, Experiment, ReferenceTable
from obr_pin.identification._threads import single_threaded
from obr_pin.identification.model import DynamicsModel
from obr_pin.identification.tracking import TrackingController
from obr_pin.identification.trajectories import (
    PathMargins,
    feedforward_table,
    path_violation,
    ramp_reference,
    safe_interval,
)

__all__ = ["RampDesign", "ramp_experiments"]

FloatArray = npt.NDArray[np.float64]
#: Link speed of the unmeasured moves between stroke intervals [rad/s].
_MOVE_SPEED = 0.8


@dataclass(frozen=True)
class RampDesign:
    """How the ramps are planned.

    Attributes:
        speeds: motor speeds [rad/s] of the strokes (each run in both directions).
        cruise: longest constant-speed time of a stroke [s]; a stroke also spans at least
            ``min_cruise`` [s] and at most the axis's safe range.
        min_cruise: shortest constant-speed time [s] (observer and tracking settle, then an average).
        full_range: motor speeds [rad/s] of further strokes that each span the axis's whole safe
            interval, both directions, after those of ``speeds``: the base-parameter fit separates
            the constant part of an axis's gravity from friction's asymmetry only through the
            gravity torque's curvature over the angles the axis moves through
            (:mod:`obr_pin.identification.friction`), and the short slow strokes stay near the
            interval's centre. Chosen: the slowest of them gives the most samples at the range's
            ends (quick 2 rad/s: ~6 s a direction on axis 3), a faster one a second speed there
            (quick (2, 6), full (1, 3, 9)); the ramps' own speeds span 0.5-22 rad/s.
        acceleration: peak link acceleration of the speed-ups [rad/s^2].
        pause: rest between strokes [s].
        margins: the path's distance from the design limits.
    """

    speeds: tuple[float, ...] = tuple(float(w) for w in np.geomspace(0.5, 22.0, 9))
    cruise: float = 3.0
    min_cruise: float = 1.0
    full_range: tuple[float, ...] = (1.0, 3.0, 9.0)
    acceleration: float = 15.0
    pause: float = 0.25
    margins: PathMargins = field(default_factory=PathMargins)

    @classmethod
    def quick(cls) -> RampDesign:
        return cls(speeds=(0.5, 1.6, 5.0, 12.0, 20.0), cruise=0.8, min_cruise=0.5, full_range=(2.0, 6.0), pause=0.15)

    def __post_init__(self) -> None:
        for name in ("speeds", "full_range"):
            values = getattr(self, name)
            if not isinstance(values, tuple) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0 for v in values
            ):
                raise InputError(
                    f"RampDesign.{name} must be a tuple of positive finite motor speeds [rad/s], not {values!r}"
                )
        if not self.speeds:
            raise InputError("RampDesign.speeds must name at least one motor speed")


def _rest_pose(model: DynamicsModel, axis: int, margins: PathMargins) -> tuple[FloatArray, tuple[float, float]]:
    """The rest pose of the other axes and the safe interval of ``axis``: the design home, unless
    opening or closing the rhombi (0, +-10, +-20, +-30 deg each way) leaves the axis a wider safe
    interval (axis 3 at home is held to ~30 deg by the needle slide; rhombi opened 30 deg give it
    ~60). Axis 3's range matters most: over it, the curvature of its gravity torque is all that
    separates the gravity's constant part from friction's asymmetry (:mod:`.friction`)."""
    robot = model.robot
    home = robot.home
    best = (home, safe_interval(robot, home, axis, margins))
    if best[1][1] - best[1][0] >= 0.6 * (robot.theta_upper[axis] - robot.theta_lower[axis]):
        return best
    for front, back in itertools.product((-30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0), repeat=2):
        rest = home + np.deg2rad([-front, front, 0.0, -back, back])
        rest[axis] = home[axis]
        try:
            interval = safe_interval(robot, rest, axis, margins, step=math.radians(2.0))
        except InputError:
            continue
        if interval[1] - interval[0] > best[1][1] - best[1][0] + 1e-9:
            best = (rest, interval)
    return best


@single_threaded
def ramp_experiments(
    model: DynamicsModel,
    conversion: EncoderConversion,
    *,
    design: RampDesign | None = None,
    axes: Sequence[int] = range(AXES),
    period: float = 1e-3,
    prefix: str = "ramps",
) -> list[Experiment]:
    """One experiment per axis (0-4): strokes at each of ``design.speeds`` (motor side, converted to
    link speeds with the conversion's ratio), + then -, over an interval centred in the axis's safe
    range, as long as the cruise time asks, within that range, then at each of ``design.full_range``
    over the whole safe range; the other axes rest at the pose of :func:`_rest_pose`.

    The metadata lists each stroke's constant-speed sample range and signed motor speed
    (``"strokes"``: [first, last, speed]) for :func:`fit_friction`.

    Raises:
        FitError: no safe interval for an axis (its path leaves the margins).
    """
    design = design if design is not None else RampDesign()
    robot = model.robot
    experiments = []
    for axis in axes:
        if not 0 <= axis < AXES:
            raise InputError(f"axes must be 0..4, not {axis!r}")
        rest, (low, high) = _rest_pose(model, axis, design.margins)
        centre = 0.5 * (low + high)
        half_range = 0.5 * (high - low)
        strokes: list[tuple[float, float, float]] = []
        measured_speed: list[float | None] = []  # the motor speed of each measured stroke, None for moves
        position = centre
        plan = [(w, False) for w in design.speeds] + [(w, True) for w in design.full_range]
        for motor_speed, whole in plan:
            speed = motor_speed * conversion.gear_ratio[axis]
            rise = math.pi * speed / (2.0 * design.acceleration)
            wanted = speed * design.cruise + speed * rise
            half = half_range if whole else min(half_range, 0.5 * wanted)
            half = max(half, min(half_range, 0.5 * (speed * design.min_cruise + speed * rise)))
            a, b = centre - half, centre + half
            if abs(position - a) > 1e-12:
                strokes.append((position, a, _MOVE_SPEED))  # a move to the interval, not measured
                measured_speed.append(None)
            strokes += [(a, b, speed), (b, a, speed)]
            measured_speed += [motor_speed, -motor_speed]
            position = a
        if abs(position - centre) > 1e-12:
            strokes.append((position, centre, _MOVE_SPEED))
            measured_speed.append(None)
        theta, dtheta, ddtheta, cruises = ramp_reference(
            rest, axis, strokes, acceleration=design.acceleration, pause=design.pause, period=period
        )
        violation = path_violation(robot, theta[:: max(1, int(0.05 / period))], design.margins)
        if violation is not None:
            raise FitError(f"the ramps of axis {axis + 1} are unsafe: {violation}")
        measured = [
            [int(cruise[0]), int(cruise[1]), float(motor)]
            for cruise, motor in zip(cruises, measured_speed, strict=True)
            if cruise is not None and motor is not None
        ]
        feedforward = feedforward_table(model.inverse_dynamics, theta, dtheta, ddtheta)
        experiments.append(
            Experiment(
                name=f"{prefix}_axis{axis + 1}",
                duration=theta.shape[0] * period,
                controller=partial(TrackingController, conversion.gear_ratio, feedforward, period=period),
                reference=ReferenceTable(theta, dtheta, ddtheta),
                conversion=conversion,
                start=theta[0],
                held_command=conversion.gear_ratio * feedforward[0],
                metadata={
                    "protocol": "ramps",
                    "axis": axis + 1,
                    "strokes": measured,
                    "feedforward_model": model.name,
                },
            )
        )
    return experiments
