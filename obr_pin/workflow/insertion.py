"""The controlled needle insertion on one simulated robot, end to end (issue 12, thesis ch. VI).

:func:`run_job` (and :func:`run_seed`, its JSON-ready, picklable form for a Monte Carlo task):

1. ``params = as_built(seed)``: the TRUTH, kept for grading alone;
2. checks before any motion: the controller names, the output directory, and the path planned on
   the nominal design model (reach, limits, the supervisor's depth and speed);
3. the kinematic calibration (:func:`obr_pin.identification.chain.calibrate`) on
   ``Plant(params, seed, layout=CALIBRATION_LAYOUT)``, or a saved calibration file (given, or
   ``out_dir/calibration/calibration.json`` from an earlier run: resume);
4. the friction (and gravity) the controllers feed forward, identified on ``Plant(params, seed)``
   with the calibration's conversion, kinematics and tendon stiffness:
   ``identification="dynamics"`` runs :func:`~obr_pin.identification.dynamics.identify_dynamics`
   (quick protocols: exciting motion, ramps, base parameters, holding); ``"friction"`` only its
   friction ramps and the disturbance-observer fit on the calibrated nominal-inertia model (the
   lighter path of the tests);
5. the :class:`~obr_pin.control.belief.Belief` from those results only
   (:meth:`Belief.from_identification`);
6. the thesis test path (:func:`path_targets`, :func:`plan_path`) on the calibrated model;
7. each controller on a fresh ``Plant(params, seed)`` through
   :func:`~obr_pin.control.insertion.run_insertion`; then, from the truth record, the true tip
   against the target path (:mod:`obr_pin.grading.insertion`); and the same controller built on
   :meth:`Belief.design` (no calibration, no identification) for ``true_tip_rms_uncalibrated_mm``.

The path's start is the robot's home as the calibrated model places it: the pose the calibration's
homing on the measured stops (the thesis's limit positions, ch. V.2) refers the encoders to. The
target is one needle line in {B} (planned from the design model's front gimbal at home, as an
ultrasound target would be given, independent of the calibration), so the calibrated and the
uncalibrated runs aim at the same line.
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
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
from obr_pin.control.references import InsertionTarget, Trajectory, insertion_target, insertion_trajectory
from obr_pin.errors import InputError, ObrPinError
from obr_pin.experiment.protocol import Controller
from obr_pin.experiment.recording import Recording
from obr_pin.grading.insertion import true_tip_grades
from obr_pin.io import write_text_atomic
from obr_pin.sim import Plant, as_built
from obr_pin.sim.truth import TruthRecord
from obr_pin.workflow.insertion_identify import identify_belief, load_or_calibrate

__all__ = ["CONTROLLERS", "ControllerRun", "InsertionJob", "PathSettings", "plan_path", "run_job", "run_seed"]

_LOG = logging.getLogger(__name__)
#: The controllers a job can run, in the order of thesis Table 7 and then ours.
CONTROLLERS = ("pid_gravity", "pole_placement", "computed_torque", "stretch_compensated")
_IDENTIFICATION = ("dynamics", "friction")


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


@dataclass
class ControllerRun:
    """One controller's run: the recording (what the DAQ gave), the truth record (grading only),
    the path it followed, and its grades (JSON-ready)."""

    name: str
    recording: Recording | None
    truth: TruthRecord | None
    trajectory: Trajectory
    grades: dict[str, Any]


@dataclass
class InsertionJob:
    """What :func:`run_job` did: the report (``run_seed``'s dict) and the runs behind it."""

    report: dict[str, Any]
    runs: dict[str, ControllerRun] = field(default_factory=dict)
    belief: Belief | None = None
    trajectory: Trajectory | None = None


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


def check_inputs(seed: object, controllers: Sequence[str], out_dir: str | os.PathLike[str]) -> tuple[int, Path]:
    """Reject a bad seed, an unknown controller or an unwritable ``out_dir`` (InputError)."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or int(seed) < 0:
        raise InputError(f"seed must be a non-negative integer, not {seed!r}")
    if isinstance(controllers, str) or not controllers:
        raise InputError(f"controllers must be a non-empty sequence of names from {CONTROLLERS}, not {controllers!r}")
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown:
        raise InputError(f"unknown controller(s) {unknown}; choose from {', '.join(CONTROLLERS)}")
    directory = Path(out_dir)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        probe = directory / ".writable"
        probe.write_text("")
        probe.unlink()
    except OSError as error:
        raise InputError(f"out_dir {str(directory)!r} is not a writable directory ({error})") from None
    marker = directory / "seed.json"
    if marker.exists():
        try:
            recorded = json.loads(marker.read_text())["seed"]
        except (OSError, ValueError, KeyError, TypeError):
            recorded = None
        if recorded is not None and recorded != int(seed):
            raise InputError(
                f"out_dir {str(directory)!r} holds the results of seed {recorded}, not {int(seed)}: give another --out"
            )
    write_text_atomic(marker, json.dumps({"seed": int(seed)}))
    return int(seed), directory


def run_seed(
    seed: int,
    *,
    quick: bool = False,
    controllers: Sequence[str] = CONTROLLERS,
    out_dir: str | os.PathLike[str],
    calibration: str | os.PathLike[str] | None = None,
    progress: bool = False,
    identification: str | None = None,
    uncalibrated: Sequence[str] | None = None,
) -> dict[str, Any]:
    """:func:`run_job`'s report alone (JSON-ready; a picklable top-level task for
    :func:`obr_pin.experiment.campaign.run_tasks`); the options are :func:`run_job`'s."""
    return run_job(
        seed,
        quick=quick,
        controllers=controllers,
        out_dir=out_dir,
        calibration=calibration,
        progress=progress,
        identification=identification,
        uncalibrated=uncalibrated,
    ).report


def run_job(
    seed: int,
    *,
    quick: bool = False,
    controllers: Sequence[str] = CONTROLLERS,
    out_dir: str | os.PathLike[str],
    calibration: str | os.PathLike[str] | None = None,
    progress: bool = False,
    identification: str | None = None,
    path: PathSettings | None = None,
    uncalibrated: Sequence[str] | None = None,
    identified_gravity: bool | None = None,
    log: Callable[[str], None] | None = None,
) -> InsertionJob:
    """Calibrate, identify, control and grade on ``as_built(seed)`` (module docstring).

    Args:
        seed: the as-built robot's draw (>= 0); also the plants' noise seed.
        quick: the quick calibration protocol, the friction-only identification and the shortened
            path (:meth:`PathSettings.quick`), for tests; else the quick calibration and dynamics
            protocols on the default path (what fits the example's two minutes).
        controllers: names from :data:`CONTROLLERS`.
        out_dir: this seed's directory: ``calibration/``, ``dynamics/``, ``report.json``.
        calibration: a saved calibration file to use instead of calibrating.
        progress: progress bars of the procedures and runs.
        identification: ``"dynamics"`` or ``"friction"`` (default: ``"friction"`` if ``quick``).
        path: the path's settings (default by ``quick``).
        uncalibrated: the controllers also run on the design belief (``true_tip_rms_uncalibrated_mm``;
            None elsewhere); default every one, with ``quick`` computed torque alone (each doubles
            its controller's run time).
        identified_gravity: feed the identified base-parameter model's gravity forward (needs
            ``identification="dynamics"``) instead of the calibrated model's (nominal inertias);
            default: with ``"dynamics"``.
        log: called with a line per stage (default: the module logger).

    Returns:
        The job; ``report`` is ``{"seed", "path", "calibration", "identification", "controllers":
        {name: grades}, "timings_s"}``, also written to ``out_dir/report.json``.

    Raises:
        InputError: bad arguments (before any motion).
        UnreachableError, UnsafeReferenceError: the path cannot be run (before any motion).
        PlantCrashedError, DataError, FitError: calibration or identification failed.
    """
    say = log if log is not None else _LOG.info
    seed, directory = check_inputs(seed, controllers, out_dir)
    if not isinstance(quick, bool):
        raise InputError(f"quick must be True or False, not {quick!r}")
    method = identification if identification is not None else ("friction" if quick else "dynamics")
    if method not in _IDENTIFICATION:
        raise InputError(f"identification must be one of {_IDENTIFICATION}, not {identification!r}")
    if identified_gravity is None:
        identified_gravity = method == "dynamics"
    if not isinstance(identified_gravity, bool):
        raise InputError(f"identified_gravity must be True, False or None, not {identified_gravity!r}")
    settings = path if path is not None else (PathSettings.quick() if quick else PathSettings())
    if uncalibrated is None:
        uncalibrated = ("computed_torque",) if quick else tuple(controllers)
    unknown = [c for c in uncalibrated if c not in CONTROLLERS]
    if isinstance(uncalibrated, str) or unknown:
        raise InputError(f"uncalibrated must be controller names from {CONTROLLERS}, not {uncalibrated!r}")
    target, line = path_targets(settings)
    design = Belief.design()
    design_path = plan_path(design, line, settings)  # reach and limits on the design model, before any motion
    if "stretch_compensated" in controllers:
        SafetySupervisor(StretchCompensated(design, check_stability=False), design, target=target).check_reference(
            design_path
        )
    timings: dict[str, float] = {}
    params = as_built(seed=seed)  # the TRUTH: grading only
    clock = time.perf_counter()
    calibrated, calibration_report = load_or_calibrate(
        params, seed, directory=directory, calibration=calibration, quick=True, progress=progress, say=say
    )
    timings["calibration"] = round(time.perf_counter() - clock, 2)
    clock = time.perf_counter()
    belief, identification_report = identify_belief(
        params,
        seed,
        calibrated,
        method=method,
        directory=directory,
        progress=progress,
        say=say,
        use_identified_gravity=identified_gravity,
    )
    timings["identification"] = round(time.perf_counter() - clock, 2)
    trajectory = plan_path(belief, line, settings)
    job = InsertionJob(
        report={
            "seed": seed,
            "path": {
                **asdict(settings),
                "duration_s": round(trajectory.duration, 3),
                "start_deg": np.rad2deg(trajectory.theta[0]).round(4).tolist(),
                "identification": method,
            },
            "calibration": calibration_report,
            "identification": identification_report,
            "controllers": {},
            "timings_s": timings,
        },
        belief=belief,
        trajectory=trajectory,
    )
    for name in controllers:
        clock = time.perf_counter()
        run = _run_one(name, params, seed, belief, trajectory, target, progress=progress)
        timings[name] = round(time.perf_counter() - clock, 2)
        grades = run.grades
        if name in uncalibrated:
            clock = time.perf_counter()
            plain = _run_one(name, params, seed, design, design_path, target, progress=progress)
            grades["true_tip_rms_uncalibrated_mm"] = plain.grades["true_tip_rms_mm"]
            grades["uncalibrated_error"] = plain.grades.get("error")
            timings[f"{name}_uncalibrated"] = round(time.perf_counter() - clock, 2)
        else:
            grades["true_tip_rms_uncalibrated_mm"] = None
        job.runs[name] = run
        job.report["controllers"][name] = grades
        say(
            f"{name}: tip {grades['tip_rms_mm']:.3f} mm RMS (encoders), true tip {grades['true_tip_rms_mm']:.3f} mm"
            + (
                f" (uncalibrated {grades['true_tip_rms_uncalibrated_mm']:.3f} mm)"
                if grades["true_tip_rms_uncalibrated_mm"] is not None
                else ""
            )
        )
    timings["total"] = round(sum(v for k, v in timings.items() if k != "total"), 2)
    write_text_atomic(directory / "report.json", json.dumps(job.report, indent=1, sort_keys=True, default=_jsonable))
    return job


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


def _run_one(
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


def _jsonable(value: object) -> object:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON-ready: {type(value).__name__}")
