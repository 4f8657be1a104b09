"""The calibration over many drawn robots (issue 10's "for any seed"): one task per seed, graded after.

:func:`calibrate_seed` is one task: the calibration chain (:func:`obr_pin.identification.chain.calibrate`)
on ``Plant(as_built(seed=seed), seed=seed, layout=CALIBRATION_LAYOUT)`` (the plant's noise drawn
from the same seed, as :func:`obr_pin.workflow.insertion.run_seed` and ``examples/identify.py`` do, so
the three calibrate a seed alike) with ``nominal()`` as its only knowledge,
then, once it has returned, :func:`obr_pin.grading.calibration.grade` against the seed's truth. The
chain saves its recordings under ``out_dir`` as they finish, so a re-run refits without running the
plant again. :func:`summary` tabulates the graded figures against issue 10's aims (:data:`AIMS`);
:func:`plot` draws the needle-tip residual's distribution. ``examples/calibration_monte_carlo.py``
runs the tasks on a dask cluster.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from obr_pin.grading.calibration import KINEMATIC_METRICS, grade
from obr_pin.identification import CALIBRATION_LAYOUT
from obr_pin.identification.chain import calibrate
from obr_pin.sim import Plant, as_built, nominal
from obr_pin.workflow.aim_table import aim_summary
from obr_pin.workflow.identify_report import AIMS as REPORT_AIMS

__all__ = ["AIMS", "GRADED_POSES", "calibrate_seed", "plot", "summary"]

#: Issue 10's aims for the calibration (:data:`obr_pin.workflow.identify_report.AIMS`, upper bounds
#: in each figure's unit).
AIMS: Mapping[str, float] = {name: REPORT_AIMS[name] for name in (*KINEMATIC_METRICS, "calibrated_tip_rms_mm")}
#: Rest poses across the workspace the tip residual is graded on (as ``examples/identify.py``).
GRADED_POSES = 40


def calibrate_seed(seed: int, *, out_dir: str | os.PathLike[str], quick: bool = True) -> dict[str, Any]:
    """Calibrate ``as_built(seed=seed)`` (module docstring) and grade it: the grader's figures
    (:func:`obr_pin.grading.calibration.grade`) with ``seed``, ``protocol`` and the chain's wall
    time ``wall_seconds`` [s]. JSON-ready.

    Raises:
        InputError: a bad seed.
        ObrPinError: the chain failed (a crash, a fit that did not converge).
    """
    params = as_built(seed=seed)
    calibration, report = calibrate(
        Plant(params, seed=seed, layout=CALIBRATION_LAYOUT), nominal=nominal(), quick=quick, out_dir=Path(out_dir)
    )
    graded = grade(calibration, params, poses=GRADED_POSES)  # only after the chain has returned
    return {"seed": int(seed), "protocol": calibration.protocol, "wall_seconds": report.get("wall_seconds"), **graded}


def summary(results: Sequence[Mapping[str, Any]], *, failed: int = 0) -> tuple[str, dict[str, Any]]:
    """A table (text) and its numbers (:func:`obr_pin.workflow.aim_table.aim_summary` against
    :data:`AIMS`), with every seed's tip residual (``calibrated_tip_rms_mm_values``); ``failed``
    counts tasks that raised."""
    table, numbers = aim_summary(results, AIMS, failed=failed)
    numbers["calibrated_tip_rms_mm_values"] = [float(r["calibrated_tip_rms_mm"]) for r in results]
    return table, numbers


def plot(results: Sequence[Mapping[str, Any]], path: str | os.PathLike[str]) -> None:
    """Histogram and CDF of ``calibrated_tip_rms_mm`` [mm] with its aim, saved to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    values = np.sort([float(r["calibrated_tip_rms_mm"]) for r in results])
    aim = AIMS["calibrated_tip_rms_mm"]
    figure, (histogram, cdf) = plt.subplots(1, 2, figsize=(10, 3.8))
    histogram.hist(values, bins=20, color="tab:blue", alpha=0.7)
    histogram.set_ylabel("seeds")
    cdf.step(values, np.arange(1, values.size + 1) / values.size, where="post")
    cdf.set_ylabel("share of seeds")
    for axis in (histogram, cdf):
        axis.axvline(aim, color="k", ls="--", lw=0.8, label=f"aim {aim} mm")
        axis.set_xlabel("calibrated needle-tip residual, RMS over poses [mm]")
    cdf.legend(fontsize=8)
    figure.suptitle(f"quick calibration over {values.size} drawn robots")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
