"""The whole identification over many drawn robots (issue 10's aims "for any seed"): one task per seed.

:func:`identify_seed` is one task: :func:`obr_pin.workflow.identify.identify` on
:func:`~obr_pin.workflow.identify.simulated_rigs` of ``as_built(seed=seed)`` (the FRF on the axes
asked, serially inside the task: the campaign's parallelism is across seeds), optionally reusing a
calibration the calibration campaign already made of the same seed, then, once it has returned,
:func:`~obr_pin.workflow.identify.grade_identification` against the seed's truth. Recordings are
saved under ``out_dir`` as they finish, so a re-run refits without running the plant again.
:func:`summary` tabulates the graded figures against the issue's aims (:data:`AIMS`); :func:`plot`
draws each axis's friction error and the base parameters' held-out error against the nominal's.
``examples/identification_monte_carlo.py`` runs the tasks on a dask cluster.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from obr_pin.errors import InputError
from obr_pin.identification import Calibration
from obr_pin.sim import as_built, nominal
from obr_pin.workflow.aim_table import aim_summary
from obr_pin.workflow.identify import grade_identification, identify, simulated_rigs
from obr_pin.workflow.identify_report import AIMS as REPORT_AIMS

__all__ = ["AIMS", "identify_seed", "plot", "summary"]

#: Issue 10's aims (:data:`obr_pin.workflow.identify_report.AIMS`, upper bounds in each figure's unit),
#: with "base parameters better than nominal" as the ratio ``heldout_identified_over_nominal`` < 1.
AIMS: Mapping[str, float] = {**REPORT_AIMS, "heldout_identified_over_nominal": 1.0}


def identify_seed(
    seed: int,
    *,
    out_dir: str | os.PathLike[str],
    quick: bool = True,
    calibration: str | os.PathLike[str] | None = None,
    frf_axes: Sequence[int] = (),
) -> dict[str, Any]:
    """Identify ``as_built(seed=seed)`` (module docstring) and grade it.

    Args:
        seed: the drawn robot.
        out_dir: this seed's folder (recordings, reports; resumable).
        quick: the quick protocols.
        calibration: a ``calibration.json`` of this seed to reuse (e.g.
            ``<calibration campaign out>/seedNNNN/calibration.json``); None runs the calibration.
        frf_axes: the axes whose frequency response is identified (none: the FRF figure is None).

    Returns:
        JSON-ready: ``seed``, ``protocol``, the graded metrics of ``examples/identify.py``,
        ``heldout_identified_over_nominal``, ``friction_rms_rel`` per axis, the identified model's
        gravity error at the holding poses [mN m, link side, RMS per axis], ``calibration_reused``
        and ``wall_seconds`` [s].

    Raises:
        InputError: a bad seed, a calibration file that does not exist.
        ObrPinError: a procedure failed.
    """
    started = time.monotonic()
    reused = None
    if calibration is not None:
        path = Path(calibration)
        if not path.is_file():
            raise InputError(f"calibration file {str(path)!r} does not exist")
        reused = Calibration.load(path)
    params = as_built(seed=seed)  # the truth: into the rigs now, into the graders after
    axes = tuple(int(a) for a in frf_axes)
    result = identify(
        simulated_rigs(params, seed=seed, frf=bool(axes)),
        nominal=nominal(),
        out_dir=out_dir,
        quick=quick,
        frf_axes=axes,
        scheduler="serial",
        plots=False,
        calibration=reused,
        log=lambda line: None,
    )
    grades = grade_identification(result, params)
    metrics = dict(grades["metrics"])
    dynamics = grades["details"]["dynamics"]
    ratio = metrics["base_params_heldout_rel_err"] / metrics["nominal_heldout_rel_err"]
    metrics["heldout_identified_over_nominal"] = ratio
    return {
        "seed": int(seed),
        "protocol": "quick" if quick else "full",
        **metrics,
        "friction_rms_rel": dynamics["friction_rms_rel"],
        "gravity_rms_mNm_identified": dynamics["gravity_error_at_holding_poses"]["identified"]["rms_mNm"],
        "frf_axes": list(axes),
        "calibration_reused": reused is not None,
        "wall_seconds": time.monotonic() - started,
    }


def summary(results: Sequence[Mapping[str, Any]], *, failed: int = 0) -> tuple[str, dict[str, Any]]:
    """A table (text) and its numbers (:func:`obr_pin.workflow.aim_table.aim_summary` against
    :data:`AIMS`), with each axis's friction error over the seeds (``friction_rms_rel_per_axis``:
    median and max); ``failed`` counts tasks that raised."""
    table, numbers = aim_summary(results, AIMS, failed=failed)
    per_axis = np.array([r["friction_rms_rel"] for r in results if r.get("friction_rms_rel")], dtype=float)
    if per_axis.size:
        numbers["friction_rms_rel_per_axis"] = {
            "median": np.nanmedian(per_axis, axis=0).tolist(),
            "max": np.nanmax(per_axis, axis=0).tolist(),
        }
        table += "\nfriction_rms_rel per axis, median / max: " + "  ".join(
            f"{m:.3f}/{x:.3f}" for m, x in zip(*numbers["friction_rms_rel_per_axis"].values(), strict=True)
        )
    return table, numbers


def plot(results: Sequence[Mapping[str, Any]], path: str | os.PathLike[str]) -> None:
    """Each axis's friction error over the seeds (points and box, the 10 % aim) and the held-out
    torque error of the identified model against the nominal's (per seed), saved to ``path`` (PNG).

    Raises:
        InputError: no result has the figures.
    """
    rows = [r for r in results if r.get("friction_rms_rel")]
    if not rows:
        raise InputError("no result with friction figures to plot")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    friction = 100.0 * np.array([r["friction_rms_rel"] for r in rows], dtype=float)
    figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    left.boxplot([column[np.isfinite(column)] for column in friction.T], showfliers=False)
    jitter = np.random.default_rng(0).uniform(-0.15, 0.15, friction.shape[0])  # only spreads the dots
    for axis in range(friction.shape[1]):
        left.plot(axis + 1 + jitter, friction[:, axis], ".", color="tab:blue", alpha=0.5, ms=4)
    left.axhline(100.0 * AIMS["friction_rms_rel_max"], color="k", ls="--", lw=0.8, label="aim 10 %")
    left.set_xlabel("axis")
    left.set_ylabel("friction law's RMS error / stiction [%]")
    left.legend(fontsize=8)
    identified = 100.0 * np.array([r["base_params_heldout_rel_err"] for r in rows])
    nominal_error = 100.0 * np.array([r["nominal_heldout_rel_err"] for r in rows])
    right.loglog(nominal_error, identified, ".", color="tab:blue")
    both = np.concatenate([nominal_error, identified])
    span = np.array([both.min() / 2.0, 2.0 * both.max()])
    right.plot(span, span, "k--", lw=0.8, label="as good as nominal")
    right.set_xlabel("nominal model's held-out torque error [%]")
    right.set_ylabel("identified model's [%]")
    right.legend(fontsize=8)
    figure.suptitle(f"dynamics identification over {len(rows)} drawn robots ({rows[0].get('protocol', '')} protocols)")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
