"""What bounds the needle tip under the best controller: each error source removed in turn, sized.

Runs :func:`obr_pin.workflow.error_budget.error_budget` on each seed (the stretch-compensated
controller with the belief a perfect identification would give, along the thesis test path, then
without quantisation, without friction, at 2 kHz, with stiff tendons, and the 2 kHz recommendation),
prints a table of the true needle-tip RMS and max of each run and each source's share, and saves a
bar chart and the JSON.

Run:  python examples/error_budget.py [--seeds 0,1,2] [--quick] [--variants a,b] [--out DIR] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from obr_pin.errors import ObrPinError
from obr_pin.io import check_writable, write_text_atomic
from obr_pin.workflow.cli import seed_list
from obr_pin.workflow.error_budget import VARIANTS, error_budget, variants_named


def _table(results: list[dict[str, Any]]) -> str:
    names = list(results[0]["runs"])
    lines = [f"{'run':<18}{'description':<36}{'true tip RMS [mm]':>19}{'max [mm]':>10}{'encoder tip RMS [mm]':>22}"]
    for name in names:
        rms = [r["runs"][name]["true_tip_rms_mm"] for r in results]
        top = [r["runs"][name]["true_tip_max_mm"] for r in results]
        metric = [r["runs"][name]["tip_rms_mm"] for r in results]
        description = results[0]["runs"][name]["description"]
        lines.append(f"{name:<18}{description:<36}{np.mean(rms):>19.3f}{np.max(top):>10.3f}{np.mean(metric):>22.3f}")
    lines.append("")
    lines.append("share of the baseline's mean-square error, sqrt(base^2 - without^2) [mm] (mean over seeds):")
    for source in results[0]["shares_mm"]:
        lines.append(f"  {source:<14}{np.mean([r['shares_mm'][source] for r in results]):.3f}")
    return "\n".join(lines)


def _plot(results: list[dict[str, Any]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results[0]["runs"])
    rms = np.array([[r["runs"][n]["true_tip_rms_mm"] for n in names] for r in results])
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.bar(names, rms.mean(axis=0), yerr=None if len(results) == 1 else rms.std(axis=0), color="tab:blue")
    ax.set_ylabel("true needle-tip RMS error [mm]")
    ax.set_title(f"Error budget of the stretch-compensated controller, seeds {[r['seed'] for r in results]}")
    ax.tick_params(axis="x", rotation=20)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="0", help="as-built seeds, comma-separated (default 0)")
    parser.add_argument("--quick", action="store_true", help="the shortened path (10 mm at 10 mm/s)")
    parser.add_argument(
        "--variants", default=",".join(v.name for v in VARIANTS), help="runs, comma-separated (baseline always)"
    )
    parser.add_argument("--out", type=Path, default=Path("out/error_budget"), help="where the plot goes")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    args = parser.parse_args(argv)
    try:
        seeds = seed_list(args.seeds)
        variants = variants_named([v for v in args.variants.split(",") if v.strip()])
        args.out.mkdir(parents=True, exist_ok=True)
        check_writable(args.out / "error_budget.png")
        if args.json is not None:
            check_writable(args.json)
        started = time.monotonic()
        results = [
            error_budget(seed, quick=args.quick, variants=variants, progress=lambda line: print(line, flush=True))
            for seed in seeds
        ]
    except ObrPinError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print()
    print(_table(results))
    print(f"\nplot: {_plot(results, args.out / 'error_budget.png')}  ({time.monotonic() - started:.0f} s)")
    if args.json is not None:
        write_text_atomic(args.json, json.dumps({"seeds": results}, indent=1, allow_nan=False) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
