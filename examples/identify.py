"""The whole identification chain on the simulated OBR, graded afterwards against its truth (issue 10).

Against ``as_built(seed)``: the kinematic calibration (sweeps, stop presses, motion capture), the
frequency responses of every axis (sine dwells, a campaign on dask), the base inertial parameters,
friction and gravity holding; only then graded against the truth. Writes the summary JSON, a
``report.md`` with the plots' links into ``--out``, and prints the metric table. A second run with
the same ``--out`` reloads the saved recordings and only fits again.

Run:  python examples/identify.py --seed 1 --out out/ident --json out/ident.json [--quick]
      [--frf-axes 1,2,3,4,5] [--no-frf] [--workers K] [--scheduler ADDR|serial]

Exit status: 0 done (aims met or not: see the table), 1 a procedure failed, 2 a bad argument.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time

from obr_pin.errors import InputError, ObrPinError
from obr_pin.workflow.cli import axes_argument
from obr_pin.workflow.identify import run_identification
from obr_pin.workflow.identify_report import metric_table, prepare_outputs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, required=True, help="the simulated robot's draw (>= 0)")
    parser.add_argument("--out", required=True, help="folder of recordings, reports and plots (resumable)")
    parser.add_argument("--json", required=True, help="the summary JSON's path")
    parser.add_argument("--quick", action="store_true", help="the quick protocols (minutes, not hours)")
    parser.add_argument("--frf-axes", type=axes_argument, default=(1, 2, 3, 4, 5), help="FRF axes, e.g. 4 or 1,4")
    parser.add_argument("--no-frf", action="store_true", help="skip the frequency responses")
    parser.add_argument("--workers", type=int, default=None, help="FRF local cluster processes")
    parser.add_argument(
        "--scheduler",
        default=None,
        help="FRF campaign: a dask scheduler address, or 'serial' (default: serial with --quick, else a local cluster)",
    )
    args = parser.parse_args(argv)
    if args.seed < 0:
        parser.error(f"--seed must be a non-negative integer, not {args.seed}")
    if args.workers is not None and args.workers < 1:
        parser.error(f"--workers must be at least 1, not {args.workers}")
    try:
        prepare_outputs(args.out, args.json)  # before anything runs
    except InputError as error:
        parser.error(str(error))
    scheduler = args.scheduler if args.scheduler is not None else ("serial" if args.quick else None)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    started = time.monotonic()

    def say(line: str) -> None:
        print(f"[{time.monotonic() - started:7.1f} s] {line}", flush=True)

    try:
        document = run_identification(
            args.seed,
            out_dir=args.out,
            json_path=args.json,
            quick=args.quick,
            frf=not args.no_frf,
            frf_axes=args.frf_axes,
            scheduler=scheduler,
            workers=args.workers,
            progress=sys.stderr.isatty(),
            log=say,
        )
    except ObrPinError as error:
        print(f"identification of seed {args.seed} failed: {error}", file=sys.stderr)
        return 1
    print()
    print(metric_table(document))
    print()
    print("timings [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in document["timings_s"].items()))
    print(f"wrote {args.json} and {args.out}/report.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
