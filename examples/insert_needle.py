"""The controlled needle insertion (thesis ch. VI, Table 7) on a simulated as-built robot.

What it does (:func:`obr_pin.workflow.insertion.run_job`): draws the as-built robot of ``--seed``,
calibrates it (the kinematic chain, quick protocol; or loads ``--calibration``, or resumes the one
saved in ``--out``), identifies the drives' friction the controllers feed forward (the dynamics
chain's quick protocols; ``--quick``: its friction ramps alone), builds the controllers' belief
from those results only, plans the thesis test path on the calibrated model (30 deg insertion
angle, 25 mm into the tissue at 10 mm/s, the same line back, home) and runs it with each
controller on the simulated robot. Afterwards it grades each run twice: the thesis's metric
(encoder angles against the reference through the calibrated model, Table 7's layout, the
thesis's values beside) and the TRUE needle tip of the simulated robot against the target path,
also for the same controller without calibration. Plots like thesis Figs. 31-33 and the true tip
error over time go into ``--out``. The controller runs are shared between this process and
``--workers`` - 1 spawned ones (default: the usable cores; the runs without calibration start
while this process calibrates).

Run:  python examples/insert_needle.py [--seed 0] [--controllers pid_gravity,computed_torque]
          [--quick] [--viewer] [--json report.json] [--out out/insert_needle] [--calibration FILE]
          [--angle-deg 30] [--depth-mm 25] [--speed-mm-s 10] [--workers N]
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

from obr_pin.errors import InputError, ObrPinError
from obr_pin.workflow.insertion import CONTROLLERS, PathSettings, run_job


def _arguments(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help="as-built robot draw (>= 0)")
    parser.add_argument(
        "--controllers", default=",".join(CONTROLLERS), help="comma-separated, from: " + ", ".join(CONTROLLERS)
    )
    parser.add_argument("--quick", action="store_true", help="friction-only identification, 10 mm path (tests)")
    parser.add_argument("--viewer", action="store_true", help="animate the runs in meshcat")
    parser.add_argument("--json", type=Path, default=None, help="write the report here")
    parser.add_argument("--out", type=Path, default=Path("out/insert_needle"), help="calibration, recordings, plots")
    parser.add_argument("--calibration", type=Path, default=None, help="a saved calibration.json to use")
    parser.add_argument("--angle-deg", type=float, default=None, help="insertion angle below horizontal [deg]")
    parser.add_argument("--depth-mm", type=float, default=None, help="depth into the tissue [mm]")
    parser.add_argument("--speed-mm-s", type=float, default=None, help="peak insertion speed [mm/s]")
    parser.add_argument(
        "--workers", type=int, default=None, help="processes for the controller runs (default: the usable cores)"
    )
    return parser.parse_args(argv)


def _check_json_target(path: Path | None) -> None:
    if path is None:
        return
    parent = path.resolve().parent
    if path.is_dir() or not parent.is_dir():
        raise InputError(f"--json {str(path)!r}: not a file in an existing directory")
    probe = parent / f".{path.name}.probe"
    try:
        probe.write_text("")
        probe.unlink()
    except OSError as error:
        raise InputError(f"--json {str(path)!r} is not writable ({error})") from None


def main(argv: list[str] | None = None) -> int:
    args = _arguments(argv)
    logging.basicConfig(level=logging.WARNING)
    started = time.perf_counter()
    try:
        _check_json_target(args.json)
        controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
        settings = PathSettings.quick() if args.quick else PathSettings()
        changes = {
            k: v
            for k, v in (("angle_deg", args.angle_deg), ("depth_mm", args.depth_mm), ("speed_mm_s", args.speed_mm_s))
            if v is not None
        }
        for key, value in changes.items():
            if not math.isfinite(value):
                raise InputError(f"--{key.replace('_', '-')} must be a finite number, not {value!r}")
        settings = replace(settings, **changes)
        out = args.out / f"seed{args.seed}"
        job = run_job(
            args.seed,
            quick=args.quick,
            controllers=controllers,
            out_dir=out,
            calibration=args.calibration,
            progress=sys.stderr.isatty(),
            path=settings,
            workers=args.workers,
            log=lambda line: print(f"[{time.perf_counter() - started:6.1f} s] {line}", flush=True),
        )
    except ObrPinError as error:
        print(f"{type(error).__name__}: {error}", file=sys.stderr)
        return 1
    report = job.report
    print()
    print(f"seed {report['seed']}: path {report['path']['duration_s']:.1f} s, {settings.depth_mm:g} mm at "
          f"{settings.speed_mm_s:g} mm/s, {settings.angle_deg:g} deg; calibration's true tip residual "
          f"{report['calibration']['calibrated_tip_rms_mm']:.3f} mm RMS")  # fmt: skip
    from obr_pin.workflow.insertion_report import table7, write_plots

    print(table7(report))
    plots = write_plots(job, out)
    print(f"plots: {', '.join(str(p) for p in plots)}")
    if args.json is not None:
        from obr_pin.io import write_text_atomic

        write_text_atomic(args.json, json.dumps(report, indent=1, sort_keys=True))
        print(f"report: {args.json}")
    if args.viewer:
        _animate(job)
    print(f"done in {time.perf_counter() - started:.1f} s")
    return 0


def _animate(job: object) -> None:
    """Play each run's true motion in meshcat, one after the other (the simulated robot's geometry)."""
    from obr_pin.sim import as_built
    from obr_pin.viz import Viewer

    runs = getattr(job, "runs", {})
    seed = job.report["seed"]  # type: ignore[attr-defined]
    viewer = Viewer(as_built(seed=seed).robot())
    print(f"meshcat: {viewer.url}")
    for name, run in runs.items():
        if run.truth is None:
            continue
        _wait(f"press Enter to play {name} ...")
        tip = run.trajectory.tip
        viewer.set_target(tip[len(tip) // 2], run.trajectory.direction[len(tip) // 2])
        viewer.animate(run.truth)
    _wait("press Enter to close the viewer")
    viewer.close()


def _wait(prompt: str) -> None:
    """Wait for Enter on a terminal; without one (a pipe, a batch job) go on at once."""
    if not sys.stdin.isatty():
        print(prompt.replace("press Enter to", "(no terminal:)"), flush=True)
        return
    try:
        input(prompt)
    except EOFError:
        pass


if __name__ == "__main__":
    raise SystemExit(main())
