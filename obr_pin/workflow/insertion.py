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
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from obr_pin.control import Belief, SafetySupervisor, StretchCompensated
from obr_pin.control.references import Trajectory
from obr_pin.errors import InputError
from obr_pin.experiment.campaign_engine import usable_cores
from obr_pin.io import write_text_atomic
from obr_pin.sim import as_built
from obr_pin.workflow.insertion_identify import identify_belief, load_or_calibrate
from obr_pin.workflow.insertion_path import PathSettings, path_targets, plan_path
from obr_pin.workflow.insertion_pool import RunPool
from obr_pin.workflow.insertion_runs import CONTROLLERS, ControllerRun, build_controller

__all__ = [
    "CONTROLLERS",
    "ControllerRun",
    "InsertionJob",
    "PathSettings",
    "build_controller",
    "path_targets",
    "plan_path",
    "run_job",
    "run_seed",
]

_LOG = logging.getLogger(__name__)
_IDENTIFICATION = ("dynamics", "friction")


@dataclass
class InsertionJob:
    """What :func:`run_job` did: the report (``run_seed``'s dict) and the runs behind it."""

    report: dict[str, Any]
    runs: dict[str, ControllerRun] = field(default_factory=dict)
    belief: Belief | None = None
    trajectory: Trajectory | None = None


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
    workers: int | None = 1,
) -> dict[str, Any]:
    """:func:`run_job`'s report alone (JSON-ready; a picklable top-level task for
    :func:`obr_pin.experiment.campaign.run_tasks`); the options are :func:`run_job`'s, but
    ``workers`` defaults to 1 (a campaign's task already has its process)."""
    return run_job(
        seed,
        quick=quick,
        controllers=controllers,
        out_dir=out_dir,
        calibration=calibration,
        progress=progress,
        identification=identification,
        uncalibrated=uncalibrated,
        workers=workers,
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
    workers: int | None = None,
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
        workers: processes for the controller runs, this one included (default: the usable cores;
            1: every run in this process). The design-belief runs go to the workers while this
            process calibrates and identifies; the calibrated runs are split between them and this
            process (:mod:`obr_pin.workflow.insertion_pool`). The results do not depend on it.

    Returns:
        The job; ``report`` is ``{"seed", "path", "calibration", "identification", "controllers":
        {name: grades}, "timings_s"}``, also written to ``out_dir/report.json``; ``timings_s`` holds
        each stage's and each run's wall time, ``workers`` and the job's wall time ``total`` [s].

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
    processes = usable_cores() if workers is None else workers
    if isinstance(processes, bool) or not isinstance(processes, int) or not 1 <= processes <= 64:
        raise InputError(f"workers must be an integer in [1, 64] or None, not {workers!r}")
    started = time.perf_counter()
    plain_names = [name for name in controllers if name in uncalibrated]
    with RunPool(min(processes - 1, len(controllers) + len(plain_names)), progress=progress) as pool:
        params = as_built(seed=seed)  # the TRUTH: grading only
        for name in plain_names:  # no calibration needed: a worker runs them meanwhile
            pool.submit(("design", name), name, params, seed, design, design_path, target)
        job = _calibrated_job(
            seed, params, directory, calibration, method, identified_gravity, line, settings, progress, say
        )
        keys = [("design", name) for name in plain_names] + [("calibrated", name) for name in controllers]
        pool.share(
            [(("calibrated", name), (name, params, seed, job.belief, job.trajectory, target)) for name in controllers]
        )
        runs = pool.gather(keys)
    timings = job.report["timings_s"]
    for name in controllers:
        run, seconds = runs[("calibrated", name)]
        timings[name] = round(seconds, 2)
        grades = run.grades
        if name in plain_names:
            plain, seconds = runs[("design", name)]
            grades["true_tip_rms_uncalibrated_mm"] = plain.grades["true_tip_rms_mm"]
            grades["uncalibrated_error"] = plain.grades.get("error")
            timings[f"{name}_uncalibrated"] = round(seconds, 2)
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
    timings["workers"] = processes
    timings["total"] = round(time.perf_counter() - started, 2)
    write_text_atomic(directory / "report.json", json.dumps(job.report, indent=1, sort_keys=True, default=_jsonable))
    return job


def _calibrated_job(
    seed: int,
    params: Any,
    directory: Path,
    calibration: str | os.PathLike[str] | None,
    method: str,
    identified_gravity: bool,
    line: Any,
    settings: PathSettings,
    progress: bool,
    say: Callable[[str], None],
) -> InsertionJob:
    """The calibration, the identification and the path on the calibrated belief: the job without
    its runs."""
    timings: dict[str, float] = {}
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
    return job


def _jsonable(value: object) -> object:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON-ready: {type(value).__name__}")
