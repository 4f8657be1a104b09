"""Computed torque from eq. 48 as printed to the job's, one change at a time (issue 12's "why").

Thesis eq. 48 as printed leaves this robot's true needle tip millimetres off the path, above the
thesis's 0.678 mm (README, "Control and the insertion", for the measured figures).
:func:`computed_torque_ablation` takes the insertion job's calibration, identification and path on
``as_built(seed)`` (:func:`~obr_pin.workflow.insertion.run_job`, computed torque alone) and runs
computed torque again
with the changes the job's controller makes added one at a time (:data:`VARIANTS`), then the last
change alone, each on a fresh plant, each graded on the TRUE tip afterwards:

1. ``printed``: eq. 48 with the calibrated model (nominal inertias), the friction law at the
   reference speed, the PD on the motor encoders;
2. ``stretch``: the PD's target the motor reading of the links at the reference, theta_ref +
   G(theta_ref) / k (the encoders sit on the motors; the tendons stretch under gravity);
3. ``identified_gravity``: G from the identified base parameters instead of nominal inertias (with
   ``identification="dynamics"``; skipped, and said so, with the friction-only identification, where
   the last variant keeps the calibrated gravity);
4. ``demanded_speed_friction``: the friction law at the demanded speed dtheta_ref + lambda e (the
   job's computed torque, :data:`~obr_pin.control.gains.DEFAULT_FRICTION_ERROR_RATE`): the motors
   that stiction holds inside the PD's band get the torque to break away;
5. ``friction_alone``: eq. 48 as printed with only the last change (the others' share).

The controllers see the belief only; the truth enters after each run, for the grades.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from obr_pin.control import ComputedTorque, run_insertion
from obr_pin.control.belief import Belief
from obr_pin.control.gains import DEFAULT_FRICTION_ERROR_RATE
from obr_pin.errors import InputError
from obr_pin.grading.insertion import true_tip_grades
from obr_pin.sim import Plant, as_built
from obr_pin.workflow.insertion import run_job

__all__ = ["VARIANTS", "computed_torque_ablation"]

#: (name, description, stretch, identified gravity, friction error rate [1/s]) in the order added.
VARIANTS: tuple[tuple[str, str, bool, bool, float], ...] = (
    ("printed", "eq. 48 as printed (calibrated model)", False, False, 0.0),
    ("stretch", "+ tendon stretch in the target", True, False, 0.0),
    ("identified_gravity", "+ identified gravity", True, True, 0.0),
    ("demanded_speed_friction", "+ friction at the demanded speed", True, True, DEFAULT_FRICTION_ERROR_RATE),
    ("friction_alone", "eq. 48 + friction at the demanded speed only", False, False, DEFAULT_FRICTION_ERROR_RATE),
)


def computed_torque_ablation(
    seed: int,
    *,
    out_dir: str | os.PathLike[str],
    quick: bool = False,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Computed torque's variants (module docstring) on ``as_built(seed)`` along the job's path.

    Args:
        seed: the as-built robot (>= 0).
        out_dir: the job's directory for this seed (``run_job``'s ``out_dir``): an earlier job's
            calibration and identification there are resumed.
        quick: the job's quick settings (friction-only identification, the 10 mm path): the
            identified-gravity variant is skipped and the last one keeps the calibrated gravity.
        log: called with a line per run (default: silent).

    Returns:
        JSON-ready ``{"seed", "identification", "variants": {name: {"description",
        "true_tip_rms_mm", "true_tip_max_mm", "tip_rms_mm", "saturated_fraction"}}, "skipped"}``,
        true tips in mm against the target path; ``tip_rms_mm`` the thesis's encoder metric.

    Raises:
        InputError: a bad seed or ``quick``; what :func:`run_job` raises.
    """
    if not isinstance(quick, bool):
        raise InputError(f"quick must be True or False, not {quick!r}")
    say = log if log is not None else (lambda line: None)
    job = run_job(seed, quick=quick, controllers=("computed_torque",), out_dir=Path(out_dir), uncalibrated=(), log=say)
    method = job.report["path"]["identification"]
    identified, trajectory = job.belief, job.trajectory  # the job's belief: identified gravity with "dynamics"
    assert identified is not None and trajectory is not None  # run_job sets both
    calibrated = dataclasses.replace(identified, gravity=None)  # the calibrated model's gravity
    params = as_built(seed=job.report["seed"])  # the truth: grading only
    results: dict[str, dict[str, Any]] = {}
    skipped: list[str] = []
    for name, description, stretch, use_identified, rate in VARIANTS:
        if use_identified and identified.gravity is None and rate == 0.0:  # it would be "stretch" again
            skipped.append(name)
            say(f"{name}: skipped (identification {method!r} gives no gravity)")
            continue
        belief: Belief = identified if use_identified else calibrated
        controller = ComputedTorque(belief, stretch=stretch, friction_error_rate=rate)
        plant = Plant(params, seed=job.report["seed"])
        _, metrics = run_insertion(plant, controller, trajectory, belief=belief, name=f"computed_torque_{name}")
        truth = plant.last_truth
        assert truth is not None  # a simulator keeps its truth record
        grades = true_tip_grades(truth, trajectory)
        results[name] = {
            "description": description,
            "true_tip_rms_mm": grades["true_tip_rms_mm"],
            "true_tip_max_mm": grades["true_tip_max_mm"],
            "tip_rms_mm": metrics["tip_rms_mm"],
            "saturated_fraction": metrics["saturated_fraction"],
        }
        say(f"{name}: true tip {grades['true_tip_rms_mm']:.3f} mm RMS")
    return {"seed": job.report["seed"], "identification": method, "variants": results, "skipped": skipped}
