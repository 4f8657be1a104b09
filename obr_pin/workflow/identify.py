"""The whole identification of one simulated OBR (issue 10): calibration, FRF, dynamics, graded after.

**The ordering rule (the truth boundary).** Three steps, in this order, each its own function:

1. :func:`simulated_rigs` builds the rigs from the as-built parameters (the truth): the
   :class:`~obr_pin.sim.Plant` objects, and a picklable factory of fresh ones for the FRF campaign.
   That is the only use of the truth before grading (a plant, and the factory's partial, hold
   their parameters as a real robot holds its physics; the procedures only call ``execute``).
2. :func:`identify` runs the procedures on those rigs (through ``Rig.execute``) with ``nominal()``
   as their only knowledge: no parameter set of the truth, no seed, no truth record goes in. Its
   :class:`IdentificationResult` (and :func:`identified_values` of it) comes from the recordings
   alone: the same saved recordings with every ``.truth.npz`` deleted give the same values, with
   rigs that refuse to run anything (``tests/workflow/test_identify_workflow.py``).
3. :func:`grade_identification` is called only after :func:`identify` has returned: it compares
   the result with the truth (``params`` and the truth records the plant saved beside each
   recording) through :mod:`obr_pin.grading`.

:func:`run_identification` is the three for one seed, and writes the JSON and ``report.md``
(:mod:`obr_pin.workflow.identify_report`). Every procedure saves its recordings under ``out_dir``
as they finish, so a second call with the same ``out_dir`` reloads them and only fits again.

Layout of ``out_dir``: ``calibration/`` (recordings, ``calibration.json``, ``report.json``,
``plots/``), ``frf/`` (``recordings/``, ``frf.json``, ``plots/``), ``dynamics/`` (``recordings/``,
``dynamics.json``, ``plots/``), ``report.md``.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from obr_pin.errors import InputError
from obr_pin.experiment import Recording, Rig
from obr_pin.grading.calibration import KINEMATIC_METRICS, grade
from obr_pin.grading.dynamics import grade_dynamics
from obr_pin.grading.frf import grade_frf
from obr_pin.identification import CALIBRATION_LAYOUT, Calibration, DynamicsIdentification, TendonStretch
from obr_pin.identification.chain import calibrate
from obr_pin.identification.dynamics import identify_dynamics
from obr_pin.identification.frf_identify import AxisFrequencyModel, identify_frf
from obr_pin.identification.frf_plots import write_frf_plots
from obr_pin.identification.plots import write_plots as write_dynamics_plots
from obr_pin.io import write_text_atomic
from obr_pin.sim import Plant, as_built, nominal
from obr_pin.sim.parameters import PlantParameters

__all__ = [
    "IdentificationResult",
    "IdentificationRigs",
    "grade_identification",
    "identified_values",
    "identify",
    "run_identification",
    "simulated_rigs",
]

_LOG = logging.getLogger(__name__)
AXES_ALL = (1, 2, 3, 4, 5)


@dataclass(frozen=True)
class IdentificationRigs:
    """What the procedures run on: rigs, not parameters.

    Attributes:
        calibration: the rig of the calibration chain (motion capture with the calibration layout).
        frf: builds a fresh rig per FRF experiment (picklable for a cluster), or None to skip the FRF.
        dynamics: the rig of the dynamics identification.
    """

    calibration: Rig
    frf: Callable[[], Rig] | None
    dynamics: Rig


def simulated_rigs(params: PlantParameters, *, seed: int, frf: bool = True) -> IdentificationRigs:
    """The simulated robot ``params`` (the truth) as rigs; every plant powers up at the same pose
    (``params.power_up``), so the calibration's encoder conversion applies to all of them. The FRF
    rigs step at 0.25 ms (``substeps=4``: the ~110 Hz tendon modes, see ``obr_pin.sim.mechanics``)."""
    return IdentificationRigs(
        calibration=Plant(params, seed=seed, layout=CALIBRATION_LAYOUT),
        frf=functools.partial(Plant, params, substeps=4) if frf else None,
        dynamics=Plant(params, seed=seed),
    )


@dataclass(frozen=True)
class IdentificationResult:
    """What :func:`identify` found (no truth in it).

    Attributes:
        calibration, calibration_report: the kinematic calibration and its report.
        frf, frf_report: the frequency-response models by axis (empty, and None, when skipped).
        dynamics, dynamics_report: the base parameters, friction and gravity holding.
        out_dir: where everything went; ``quick``: the protocols' size.
        plots: per procedure, the figures written.
        timings_s: wall time per stage [s].
    """

    calibration: Calibration
    calibration_report: dict[str, Any]
    frf: dict[int, AxisFrequencyModel]
    frf_report: dict[str, Any] | None
    dynamics: DynamicsIdentification
    dynamics_report: dict[str, Any]
    out_dir: Path
    quick: bool
    plots: dict[str, list[Path]] = field(default_factory=dict)
    timings_s: dict[str, float] = field(default_factory=dict)

    def dynamics_recordings(self, role: str) -> list[Recording]:
        """The dynamics chain's saved recordings of ``role`` (``"ramps"``, ``"heldout"``, ...)."""
        folder = self.out_dir / "dynamics" / "recordings"
        return [Recording.load(folder / f"{name}.npz") for name in self.dynamics.recordings[role]]

    @property
    def frf_recordings(self) -> list[Path]:
        return [path for model in self.frf.values() for path in model.recordings]


def identify(
    rigs: IdentificationRigs,
    *,
    nominal: PlantParameters,
    out_dir: str | os.PathLike[str],
    quick: bool = False,
    frf_axes: Sequence[int] = AXES_ALL,
    scheduler: object = None,
    workers: int | None = None,
    progress: bool = False,
    plots: bool = True,
    calibration: Calibration | None = None,
    log: Callable[[str], None] | None = None,
) -> IdentificationResult:
    """Run calibration, FRF and dynamics identification on ``rigs`` (module docstring, step 2).

    Args:
        rigs: the robot to identify (:func:`simulated_rigs`, or a real robot's DAQ).
        nominal: the design knowledge (``obr_pin.sim.nominal()``), the procedures' only prior.
        out_dir: where recordings, reports and plots go (created); a second call resumes.
        quick: the quick protocols of every procedure.
        frf_axes: the axes the FRF identifies (ignored when ``rigs.frf`` is None).
        scheduler, workers: of the FRF campaign (:func:`~obr_pin.experiment.campaign.run_campaign`:
            None for a local cluster, ``"serial"``, or a scheduler address).
        progress: progress bars of the runs; ``plots``: draw every procedure's figures.
        calibration: a calibration already made of this robot (e.g. by
            ``examples/calibration_monte_carlo.py``): the calibration rig is not run, the report
            says ``{"reused": true}``, and the FRF and dynamics use it.
        log: called with a line per stage (default: the module logger).

    Raises:
        InputError: ``nominal`` is not a parameter set, ``calibration`` not a calibration, or the
            FRF axes are malformed.
        PlantCrashedError, CampaignError, DataError, FitError: from the procedures (their messages
            name the experiment; the recordings so far are saved).
    """
    say = log if log is not None else _LOG.info
    if not isinstance(nominal, PlantParameters):
        raise InputError(f"nominal must be PlantParameters (obr_pin.sim.nominal()), not {type(nominal).__name__}")
    axes = tuple(frf_axes)
    if rigs.frf is not None and (not axes or any(a not in AXES_ALL for a in axes) or len(set(axes)) != len(axes)):
        raise InputError(f"frf_axes must be distinct axes 1-5, not {frf_axes!r}")
    if calibration is not None and not isinstance(calibration, Calibration):
        raise InputError(f"calibration must be a Calibration or None, not {type(calibration).__name__}")
    folder = Path(out_dir)
    timings: dict[str, float] = {}
    written: dict[str, list[Path]] = {}

    tick = time.monotonic()
    if calibration is None:
        say("calibration: sweeps, stop presses and the final fit" + (" (quick)" if quick else ""))
        calibration, calibration_report = calibrate(
            rigs.calibration,
            nominal=nominal,
            quick=quick,
            out_dir=folder / "calibration",
            progress=progress,
            plots=plots,
        )
        if plots:
            written["calibration"] = sorted((folder / "calibration" / "plots").glob("*.png"))
        say(f"calibration: done in {time.monotonic() - tick:.1f} s")
    else:
        calibration_report = {"reused": True, "protocol": calibration.protocol}
        say("calibration: reused")
    timings["calibration"] = time.monotonic() - tick

    models: dict[int, AxisFrequencyModel] = {}
    frf_report: dict[str, Any] | None = None
    if rigs.frf is not None:
        say(f"FRF: sine dwells on axes {', '.join(map(str, axes))}" + (" (quick)" if quick else ""))
        tick = time.monotonic()
        models, frf_report = identify_frf(
            rigs.frf,
            calibration.conversion,
            quick=quick,
            out_dir=folder / "frf" / "recordings",
            axes=axes,
            scheduler=scheduler,
            workers=workers,
            progress=progress,
            nominal_parameters=nominal,
        )
        write_text_atomic(folder / "frf" / "frf.json", json.dumps(frf_report, indent=1) + "\n")
        if plots:
            written["frf"] = write_frf_plots(models, folder / "frf" / "plots")
        timings["frf"] = time.monotonic() - tick
        say(f"FRF: done in {timings['frf']:.1f} s")
    else:
        say("FRF: skipped")

    say("dynamics: exciting motion, friction ramps, gravity holding" + (" (quick)" if quick else ""))
    tick = time.monotonic()
    dynamics, dynamics_report = identify_dynamics(
        rigs.dynamics,
        calibration.conversion,
        nominal=nominal,
        robot=calibration.robot(rotor_as_armature=False),
        stretch=TendonStretch(calibration.tendon_stiffness),
        quick=quick,
        out_dir=folder / "dynamics",
        progress=progress,
        log=say,
    )
    if plots:
        written["dynamics"] = write_dynamics_plots(dynamics, folder / "dynamics" / "plots")
    timings["dynamics"] = time.monotonic() - tick
    say(f"dynamics: done in {timings['dynamics']:.1f} s")
    return IdentificationResult(
        calibration=calibration,
        calibration_report=calibration_report,
        frf=models,
        frf_report=frf_report,
        dynamics=dynamics,
        dynamics_report=dynamics_report,
        out_dir=folder,
        quick=quick,
        plots=written,
        timings_s=timings,
    )


def identified_values(result: IdentificationResult) -> dict[str, Any]:
    """The identified values, JSON-ready, from the result alone (mm and deg at this edge)."""
    c = result.calibration
    stage = c.stage
    friction = result.dynamics_report["friction"]
    base = result.dynamics_report["base_parameters"]
    return {
        "gear_ratio": c.gear_ratio.tolist(),
        "gear_ratio_sigma": c.gear_ratio_sigma.tolist(),
        "encoder_offset_deg": np.rad2deg(c.theta_at_zero).tolist(),
        "encoder_offset_sigma_deg": np.rad2deg(c.theta_at_zero_sigma).tolist(),
        "limits_lower_deg": np.rad2deg(c.theta_lower).tolist(),
        "limits_upper_deg": np.rad2deg(c.theta_upper).tolist(),
        "limits_measured": c.limits_measured.tolist(),
        "stage_transform": {
            "translation_mm": (1e3 * stage[:3]).tolist(),
            "rpy_deg": np.rad2deg(stage[3:]).tolist(),
            "translation_sigma_mm": (1e3 * c.stage_sigma[:3]).tolist(),
            "rpy_sigma_deg": np.rad2deg(c.stage_sigma[3:]).tolist(),
        },
        "needle_offset_deg": np.rad2deg(c.needle_offset).tolist(),
        "needle_offset_sigma_deg": np.rad2deg(c.needle_offset_sigma).tolist(),
        "tendon_stiffness_Nm_per_rad": c.tendon_stiffness.tolist(),
        "tendon_stiffness_sigma_Nm_per_rad": c.tendon_stiffness_sigma.tolist(),
        "frf": {
            str(axis): {
                "antiresonance_hz": model.antiresonance.frequency_hz,
                "resonance_hz": model.resonance.frequency_hz,
                "stable": bool(model.model.stable),
                "fit_4_6_as_thesis": model.higher_outcome,
            }
            for axis, model in sorted(result.frf.items())
        },
        "friction": {
            key: friction[key]
            for key in ("coulomb_mNm", "stiction_mNm", "viscous_mNm_s_per_rad", "stribeck_speed", "saturation_speed")
        },
        "friction_note": "per axis [positive, negative] direction, motor side",
        "base_parameters": {
            key: base[key] for key in ("count", "identified_by_data", "condition_number", "residual_rms_mNm")
        }
        | {"heldout_rel_err_own": result.dynamics.heldout_error["identified"][0]},
    }


def grade_identification(result: IdentificationResult, params: PlantParameters, *, poses: int = 40) -> dict[str, Any]:
    """Step 3 (module docstring): the result against the truth ``params`` and the truth records.

    Returns:
        ``metrics`` (the issue's names; None where a procedure did not run) and ``details`` (each
        grader's whole answer).
    """
    calibration = grade(result.calibration, params, poses=poses)
    frf = grade_frf(result.frf, params, result.frf_recordings) if result.frf else None
    dynamics = grade_dynamics(
        result.dynamics,
        params,
        ramp_recordings=result.dynamics_recordings("ramps"),
        heldout_recordings=result.dynamics_recordings("heldout"),
        stretch=TendonStretch(result.calibration.tendon_stiffness),
    )
    metrics = {name: calibration[name] for name in (*KINEMATIC_METRICS, "needle_offset_err_deg")}
    metrics["frf_freq_rel_err_max"] = frf["frf_freq_rel_err_max"] if frf is not None else None
    for name in ("friction_rms_rel_max", "base_params_heldout_rel_err", "nominal_heldout_rel_err"):
        metrics[name] = dynamics[name]
    metrics["calibrated_tip_rms_mm"] = calibration["calibrated_tip_rms_mm"]
    metrics["nominal_tip_rms_mm"] = calibration["nominal_tip_rms_mm"]
    return {"metrics": metrics, "details": {"calibration": calibration, "frf": frf, "dynamics": dynamics}}


def run_identification(
    seed: int,
    *,
    out_dir: str | os.PathLike[str],
    json_path: str | os.PathLike[str] | None = None,
    quick: bool = False,
    frf: bool = True,
    frf_axes: Sequence[int] = AXES_ALL,
    scheduler: object = None,
    workers: int | None = None,
    progress: bool = False,
    plots: bool = True,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """:func:`simulated_rigs`, :func:`identify`, then :func:`grade_identification`, for ``as_built(seed)``.

    Args:
        seed: the simulated robot's draw (a non-negative integer).
        out_dir: the folder of everything (created; a second call resumes from its recordings).
        json_path: where the summary JSON goes (default ``out_dir/identification.json``); checked
            writable before anything runs.
        quick, frf, frf_axes, scheduler, workers, progress, plots, log: see :func:`identify`
            (``frf=False`` skips the FRF).

    Returns:
        The summary written to ``json_path`` (:func:`~obr_pin.workflow.identify_report.summary`).

    Raises:
        InputError: a bad seed, an ``out_dir`` or ``json_path`` that cannot be written (before
            anything runs).
    """
    from obr_pin.workflow.identify_report import prepare_outputs, summary, write_report

    say = log if log is not None else _LOG.info
    folder, target = prepare_outputs(out_dir, json_path)
    params = as_built(seed=seed)  # the truth: into the rigs now, into the graders after
    started = time.monotonic()
    result = identify(
        simulated_rigs(params, seed=seed, frf=frf),
        nominal=nominal(),
        out_dir=folder,
        quick=quick,
        frf_axes=frf_axes,
        scheduler=scheduler,
        workers=workers,
        progress=progress,
        plots=plots,
        log=say,
    )
    say("grading against the truth")
    tick = time.monotonic()
    grades = grade_identification(result, params)
    timings = {**result.timings_s, "grading": time.monotonic() - tick, "total": time.monotonic() - started}
    document = summary(result, grades, seed=seed, timings_s=timings)
    write_text_atomic(target, json.dumps(document, indent=1, allow_nan=False) + "\n")
    write_report(document, result, folder / "report.md")
    return document
