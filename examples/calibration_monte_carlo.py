"""The quick calibration over many drawn robots (issue 10's aims "for any seed").

Each seed is one task (:func:`obr_pin.workflow.calibration_campaign.calibrate_seed`: the calibration
chain on ``as_built(seed)`` with the calibration layout, graded on the truth after it has returned),
run on a dask cluster through :func:`obr_pin.experiment.campaign.run_tasks` (a local cluster of
``--workers`` by default, or the scheduler at ``--scheduler``). Each seed's grades are saved as they
arrive under ``--out/results`` and its recordings under ``--out/seedNNNN``: a re-run resumes. Then
a table per graded figure (median, 95th percentile, max, the aim and the seeds that met it), the
three worst seeds of each, and a histogram and CDF of the needle-tip residual.

Run:  python examples/calibration_monte_carlo.py [--seeds 100] [--first-seed 0] [--full]
          [--out out/calibration_monte_carlo] [--workers 2] [--scheduler tcp://host:8786]
"""

from __future__ import annotations

import argparse
import json
import sys

from obr_pin.errors import ObrPinError
from obr_pin.experiment.campaign import Task, run_tasks_collect
from obr_pin.io import write_text_atomic
from obr_pin.workflow.calibration_campaign import calibrate_seed, plot, summary
from obr_pin.workflow.cli import add_campaign_arguments, campaign_seeds, report_failures


def _arguments(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_campaign_arguments(parser, seeds=100, out="out/calibration_monte_carlo")
    parser.add_argument("--full", action="store_true", help="the full protocol instead of the quick one")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = _arguments(argv)
    failed = 0
    try:
        tasks = [
            Task(
                f"seed{seed:04d}",
                calibrate_seed,
                (seed,),
                {"out_dir": str(args.out / f"seed{seed:04d}"), "quick": not args.full},
            )
            for seed in campaign_seeds(args.seeds, args.first_seed)
        ]
        results, errors = run_tasks_collect(
            tasks, out_dir=args.out / "results", scheduler=args.scheduler, workers=args.workers
        )
        failed = report_failures(errors)
        table, numbers = summary(results, failed=failed)
    except ObrPinError as error:
        print(f"{type(error).__name__}: {error}", file=sys.stderr)
        return 1
    print(table)
    for name, entry in numbers.items():
        if isinstance(entry, dict) and entry["met"] < entry["seeds"]:
            print(f"{name}: above its aim on {entry['seeds'] - entry['met']} seeds; worst {entry['worst_seeds']}")
    args.out.mkdir(parents=True, exist_ok=True)
    if results:
        plot(results, args.out / "calibrated_tip_rms.png")
    write_text_atomic(args.out / "summary.json", json.dumps(numbers, indent=1, allow_nan=False) + "\n")
    print(f"plot: {args.out / 'calibrated_tip_rms.png'}; summary: {args.out / 'summary.json'}")
    return 0 if failed == 0 else 2


if __name__ == "__main__":
    raise SystemExit(main())
