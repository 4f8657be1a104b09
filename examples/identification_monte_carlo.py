"""The whole identification over many drawn robots (issue 10's aims "for any seed").

Each seed is one task (:func:`obr_pin.workflow.identification_campaign.identify_seed`: calibration,
the FRF of ``--frf-axes``, base parameters, friction and gravity holding on ``as_built(seed)``,
graded on the truth after it has returned), run on a dask cluster through
:func:`obr_pin.experiment.campaign.run_tasks` (a local cluster of ``--workers`` by default, or the
scheduler at ``--scheduler``). ``--calibrations DIR`` reuses the calibrations of
``examples/calibration_monte_carlo.py --out DIR`` (``DIR/seedNNNN/calibration.json``) instead of
calibrating again. Each seed's grades are saved as they arrive under ``--out/results`` and its
recordings under ``--out/seedNNNN``: a re-run resumes. Then the table per graded figure (median,
95th percentile, max, the aim and the seeds that met it), the worst seeds, each axis's friction
error and a figure.

Run:  python examples/identification_monte_carlo.py [--seeds 20] [--first-seed 0] [--full]
          [--frf-axes 1,2,3,4,5 | --no-frf] [--calibrations DIR]
          [--out out/identification_monte_carlo] [--workers 2] [--scheduler tcp://host:8786]

Exit status: 0 every task ran (aims met or not: see the table), 1 a bad argument or nothing to
summarise, 2 some tasks failed (the table covers the others).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from obr_pin.errors import InputError, ObrPinError
from obr_pin.experiment.campaign import Task, run_tasks_collect
from obr_pin.io import write_text_atomic
from obr_pin.workflow.cli import add_campaign_arguments, axes_argument, campaign_seeds, report_failures
from obr_pin.workflow.identification_campaign import identify_seed, plot, summary


def _arguments(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_campaign_arguments(parser, seeds=20, out="out/identification_monte_carlo")
    parser.add_argument("--full", action="store_true", help="the full protocols instead of the quick ones")
    parser.add_argument("--frf-axes", type=axes_argument, default=(1, 2, 3, 4, 5), help="FRF axes, e.g. 4 or 1,4")
    parser.add_argument("--no-frf", action="store_true", help="skip the frequency responses")
    parser.add_argument("--calibrations", type=Path, default=None, help="a calibration campaign's --out to reuse")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = _arguments(argv)
    failed = 0
    try:
        seeds = campaign_seeds(args.seeds, args.first_seed)
        if args.calibrations is not None:
            missing = [s for s in seeds if not (args.calibrations / f"seed{s:04d}" / "calibration.json").is_file()]
            if missing:
                raise InputError(f"--calibrations {args.calibrations} has no calibration.json for seeds {missing}")
        tasks = [
            Task(
                f"seed{seed:04d}",
                identify_seed,
                (seed,),
                {
                    "out_dir": str(args.out / f"seed{seed:04d}"),
                    "quick": not args.full,
                    "frf_axes": () if args.no_frf else args.frf_axes,
                    "calibration": None
                    if args.calibrations is None
                    else str(args.calibrations / f"seed{seed:04d}" / "calibration.json"),
                },
            )
            for seed in seeds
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
        if isinstance(entry, dict) and "met" in entry and entry["met"] < entry["seeds"]:
            print(f"{name}: above its aim on {entry['seeds'] - entry['met']} seeds; worst {entry['worst_seeds']}")
    args.out.mkdir(parents=True, exist_ok=True)
    figure = args.out / "identification_summary.png"
    if results:
        plot(results, figure)
    write_text_atomic(args.out / "summary.json", json.dumps(numbers, indent=1, allow_nan=False) + "\n")
    print(f"plot: {figure}; summary: {args.out / 'summary.json'}")
    return 0 if failed == 0 else 2


if __name__ == "__main__":
    raise SystemExit(main())
