"""One controller of the insertion job on a fresh plant, graded on the truth afterwards.

:func:`build_controller` builds a controller of :data:`CONTROLLERS` as the job runs it;
:func:`run_controller` runs it along the path through
:func:`~obr_pin.control.insertion.run_insertion` and grades the true tip from the truth record
(:mod:`obr_pin.grading.insertion`); a crash or a stop becomes NaN grades with the reason.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from obr_pin.control import (
    Belief,
    ComputedTorque,
    PIDGravity,
    SafetySupervisor,
    StretchCompensated,
    belief_axis_models,
    pole_placement_from_models,
    run_insertion,
)
from obr_pin.control.gains import DEFAULT_FRICTION_ERROR_RATE
from obr_pin.control.references import InsertionTarget, Trajectory
from obr_pin.errors import InputError, ObrPinError
from obr_pin.experiment.protocol import Controller
from obr_pin.experiment.recording import Recording
from obr_pin.grading.insertion import true_tip_grades
from obr_pin.sim import Plant
from obr_pin.sim.truth import TruthRecord

__all__ = ["CONTROLLERS", "ControllerRun", "build_controller", "run_controller"]

#: The controllers a job can run, in the order of thesis Table 7 and then ours.
CONTROLLERS = ("pid_gravity", "pole_placement", "computed_torque", "stretch_compensated")


@dataclass
class ControllerRun:
    """One controller's run: the recording (what the DAQ gave), the truth record (grading only),
    the path it followed, and its grades (JSON-ready)."""

    name: str
    recording: Recording | None
    truth: TruthRecord | None
    trajectory: Trajectory
    grades: dict[str, Any]


def build_controller(name: str, belief: Belief, trajectory: Trajectory, target: InsertionTarget) -> Controller:
    """The controller ``name`` on ``belief`` with its defaults: PID + gravity, computed torque and
    the stretch-compensated one (inside a :class:`SafetySupervisor` knowing the insertion) with the
    gains of :mod:`obr_pin.control.gains`. Computed torque is eq. 48 in the coordinates the encoders
    give the links through the calibrated tendon stiffness (``stretch=True``) with the friction law at
    the demanded speed (``friction_error_rate``
    :data:`~obr_pin.control.gains.DEFAULT_FRICTION_ERROR_RATE`): eq. 48's theta is the link angle
    and its friction compensation the drive's, both of which the printed form leaves to the reader on
    a tendon-driven robot whose motors stick (README, "Control and the insertion", the ablation);
    pole placement on the belief's two-mass axis models, each
    axis at its lightest pose along the path, checked on the belief's coupled plant at those poses
    (the FRF-identified 2/4 models take minutes to identify: not part of this job)."""
    if name == "pid_gravity":
        return PIDGravity(belief)
    if name == "computed_torque":
        stretch = belief.tendon_stiffness is not None  # the design belief's tendons are rigid
        return ComputedTorque(belief, stretch=stretch, friction_error_rate=DEFAULT_FRICTION_ERROR_RATE)
    if name == "stretch_compensated":
        return SafetySupervisor(StretchCompensated(belief), belief, target=target)
    if name == "pole_placement":
        rows = np.unique(np.linspace(0, len(trajectory.theta) - 1, 9).astype(int))
        poses = [trajectory.theta[k] for k in rows]
        with threadpool_limits(1):
            models = belief_axis_models(belief, poses=poses)
            return pole_placement_from_models(belief, models, check_poses=poses)
    raise InputError(f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}")


_GRADE_KEYS = (
    "tip_rms_mm",
    "tip_max_mm",
    "front_rms_mm",
    "front_max_mm",
    "back_rms_mm",
    "back_max_mm",
    "link_tip_rms_mm",
    "axis_rms_deg",
    "axis_max_deg",
    "saturated_fraction",
    "events",
)


def run_controller(
    name: str,
    params: Any,
    seed: int,
    belief: Belief,
    trajectory: Trajectory,
    target: InsertionTarget,
    *,
    progress: bool,
) -> ControllerRun:
    """One controller on a fresh plant; a crash or a stop becomes NaN grades with the reason."""
    controller = build_controller(name, belief, trajectory, target)
    plant = Plant(params, seed=seed)
    try:
        recording, metrics = run_insertion(
            plant,
            controller,
            trajectory,
            belief=belief,
            name=name,
            raise_on_stop=False,
            execute_options={"progress": progress},
        )
    except ObrPinError as error:
        nan5 = [math.nan] * 5
        grades: dict[str, Any] = {k: math.nan for k in _GRADE_KEYS}
        grades.update(axis_rms_deg=nan5, axis_max_deg=nan5, events={}, true_tip_rms_mm=math.nan)
        grades.update(true_tip_max_mm=math.nan, error=f"{type(error).__name__}: {error}")
        return ControllerRun(name, None, plant.last_truth, trajectory, grades)
    grades = {k: metrics[k] for k in _GRADE_KEYS}
    truth = plant.last_truth
    if truth is None:  # a rig that is not a simulator: nothing to grade the truth on
        grades.update(true_tip_rms_mm=math.nan, true_tip_max_mm=math.nan)
    else:
        grades.update(true_tip_grades(truth, trajectory))
    if "safety_stop" in metrics:
        grades["safety_stop"] = metrics["safety_stop"]
    designs = getattr(controller, "designs", None)
    if designs is not None:  # pole placement: the thesis blames slow model poles (ch. VI.2)
        grades["pole_design"] = _pole_summary(designs)
    return ControllerRun(name, recording, truth, trajectory, grades)


def _pole_summary(designs: Sequence[Any]) -> dict[str, list[float]]:
    """Per axis: the slowest pole of its model sampled at the period, the slowest placed controller
    and observer poles (|z|), and the implemented loop's largest |z| on the model (< 1: stable)."""

    def slowest(poles: Any) -> float:
        return float(np.max(np.abs(poles)))

    return {
        "model_pole_abs_max": [slowest(np.exp(np.asarray(d.model.poles) * d.period)) for d in designs],
        "controller_pole_abs_max": [slowest(d.placed_controller) for d in designs],
        "observer_pole_abs_max": [slowest(d.placed_observer) for d in designs],
        "loop_radius": [float(d.model_radius) for d in designs],
    }
