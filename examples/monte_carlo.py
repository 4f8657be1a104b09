"""Robustness of the controlled insertion over drawn robots (issue 12's Monte Carlo).

Each seed is one task (:func:`obr_pin.workflow.insertion.run_seed`: calibrate, identify, run the
controllers, grade on the truth), run on a dask cluster through
:func:`obr_pin.experiment.campaign.run_tasks` (a local cluster of ``--workers`` by default, or the
scheduler at ``--scheduler``); each seed's report is saved as it arrives under ``--out/results``
and a re-run resumes after the saved ones. Then a table of ``true_tip_rms_mm`` per controller
(median, 95th percentile, max, the share within 0.5 mm) with the failed seeds counted, and a
histogram and CDF plot.

Run:  python examples/monte_carlo.py [--seeds 100] [--first-seed 0] [--controllers a,b]
          [--out out/monte_carlo] [--workers 2] [--scheduler tcp://host:8786] [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from obr_pin.errors import InputError, ObrPinError
from obr_pin.experiment.campaign import Task, run_tasks_collect
from obr_pin.workflow.cli import add_campaign_arguments, campaign_seeds, report_failures
from obr_pin.workflow.insertion import CONTROLLERS, run_seed

#: Issue 12's aim for the best controller's 95th percentile [mm].
AIM_P95_MM = 0.5
#: Issue 10's aim for the calibration's needle-tip residual [mm].
CALIBRATION_AIM_MM = 0.2


def _arguments(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_campaign_arguments(parser, seeds=100, out="out/monte_carlo")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--quick", action="store_true", help="2 seeds at most, quick protocols (tests)")
    parser.add_argument(
        "--identification",
        choices=("dynamics", "friction"),
        default=None,
        help="the dynamics chain's quick protocols, or its friction ramps alone (default: by --quick)",
    )
    parser.add_argument(
        "--uncalibrated",
        default="",
        help="controllers also run on the uncalibrated design belief, comma-separated (default none: "
        "each doubles its controller's run time)",
    )
    return parser.parse_args(argv)


def summary(reports: list[dict], controllers: list[str], failed: int) -> tuple[str, dict]:
    """The table and its numbers: per controller median, 95th percentile and max of true_tip_rms_mm
    over the runs that neither crashed nor failed (those are counted apart)."""
    rows, numbers = [], {}
    header = f"{'controller':22}{'seeds':>6}{'median':>9}{'p95':>9}{'max':>9}{'<=0.5 mm':>10}{'crashed/failed':>16}"
    rows += [header, "-" * len(header)]
    for name in controllers:
        entries = [r["controllers"][name] for r in reports if name in r["controllers"]]
        values = np.array([e["true_tip_rms_mm"] for e in entries], dtype=float)
        crashed = np.array([e.get("crash") is not None or bool(e.get("error")) for e in entries], dtype=bool)
        good = values[np.isfinite(values) & ~crashed]
        bad = int(values.size - good.size)
        if good.size:
            median, p95, peak = (float(np.median(good)), float(np.percentile(good, 95)), float(np.max(good)))
            share = float(np.mean(good <= AIM_P95_MM))
        else:
            median = p95 = peak = share = math.nan
        numbers[name] = {"seeds": int(good.size), "median_mm": median, "p95_mm": p95, "max_mm": peak,
                         "share_within_0p5mm": share, "runs_failed": bad, "values_mm": good.tolist()}  # fmt: skip
        rows.append(f"{name:22}{good.size:6d}{median:9.3f}{p95:9.3f}{peak:9.3f}{share:10.0%}{bad:16d}")
    residuals = np.array(
        [r["calibration"]["calibrated_tip_rms_mm"] for r in reports if "calibration" in r], dtype=float
    )
    if residuals.size:  # what the controllers stand on: the calibration's own tip residual (issue 10's aim 0.2 mm)
        numbers["calibration"] = {"seeds": int(residuals.size), "median_mm": float(np.median(residuals)),
                                  "p95_mm": float(np.percentile(residuals, 95)), "max_mm": float(np.max(residuals)),
                                  "share_within_0p2mm": float(np.mean(residuals <= CALIBRATION_AIM_MM)),
                                  "values_mm": residuals.tolist()}  # fmt: skip
        entry = numbers["calibration"]
        rows.append(
            f"{'calibration residual':22}{residuals.size:6d}{entry['median_mm']:9.3f}{entry['p95_mm']:9.3f}"
            f"{entry['max_mm']:9.3f}  (calibrated_tip_rms_mm; {entry['share_within_0p2mm']:.0%} within 0.2 mm)"
        )
    rows.append(f"seeds whose task failed (crash or error): {failed}")
    return "\n".join(rows), numbers


def plot(numbers: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (histogram, cdf) = plt.subplots(1, 2, figsize=(11, 4))
    for name, entry in numbers.items():
        if name == "calibration":
            continue
        values = np.sort(entry["values_mm"])
        if not values.size:
            continue
        histogram.hist(values, bins=20, alpha=0.5, label=name)
        cdf.step(values, np.arange(1, values.size + 1) / values.size, where="post", label=name)
    for axis in (histogram, cdf):
        axis.axvline(AIM_P95_MM, color="k", ls="--", lw=0.8)
        axis.set_xlabel("true needle-tip RMS [mm]")
    histogram.set_ylabel("seeds")
    cdf.set_ylabel("share of seeds")
    cdf.axhline(0.95, color="grey", ls=":", lw=0.8)
    histogram.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    args = _arguments(argv)
    try:
        count = min(args.seeds, 2) if args.quick else args.seeds
        controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
        unknown = [c for c in controllers if c not in CONTROLLERS]
        if unknown or not controllers:
            raise InputError(f"unknown controller(s) {unknown}; choose from {', '.join(CONTROLLERS)}")
        seeds = campaign_seeds(count, args.first_seed)
        tasks = [
            Task(
                f"seed{seed:04d}",
                run_seed,
                (seed,),
                {
                    "quick": args.quick,
                    "controllers": controllers,
                    "out_dir": str(args.out / f"seed{seed:04d}"),
                    "identification": args.identification,
                    "uncalibrated": [name for name in args.uncalibrated.split(",") if name.strip()],
                },
            )
            for seed in seeds
        ]
        reports, errors = run_tasks_collect(
            tasks, out_dir=args.out / "results", scheduler=args.scheduler, workers=args.workers
        )
        failed = report_failures(errors)
    except ObrPinError as error:
        print(f"{type(error).__name__}: {error}", file=sys.stderr)
        return 1
    table, numbers = summary(reports, controllers, failed)
    print(table)
    args.out.mkdir(parents=True, exist_ok=True)
    plot(numbers, args.out / "true_tip_rms.png")
    from obr_pin.io import write_text_atomic

    write_text_atomic(args.out / "summary.json", json.dumps({"failed_seeds": failed, "controllers": numbers}, indent=1))
    print(f"plot: {args.out / 'true_tip_rms.png'}; summary: {args.out / 'summary.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
