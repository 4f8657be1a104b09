"""Computed torque from thesis eq. 48 as printed to the main job's, one change at a time.

Runs :func:`obr_pin.workflow.ablation.computed_torque_ablation` on each seed (the main job's
calibration, identification and path, resumed from ``--out/seedN`` when ``examples/insert_needle.py
--out`` the same folder left them), prints the true needle-tip RMS and max of each variant with the
thesis's 0.678 mm beside, and saves a bar chart and the JSON.

Run:  python examples/computed_torque_ablation.py [--seeds 0,1] [--quick] [--out out/insert_needle]
          [--json PATH]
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
from obr_pin.workflow.ablation import VARIANTS, computed_torque_ablation
from obr_pin.workflow.cli import seed_list

THESIS_COMPUTED_TORQUE_MM = 0.678  # thesis Table 7, needle tip RMS


def _table(results: list[dict[str, Any]]) -> str:
    head = "".join(f"{'seed ' + str(r['seed']):>16}" for r in results)
    lines = [f"{'true tip RMS (max) [mm]':<44}{head}"]
    for name, description, *_ in VARIANTS:
        cells = []
        for r in results:
            run = r["variants"].get(name)
            cells.append("skipped" if run is None else f"{run['true_tip_rms_mm']:.3f} ({run['true_tip_max_mm']:.2f})")
        lines.append(f"{description:<44}" + "".join(f"{c:>16}" for c in cells))
    lines.append(f"{'thesis Table 7, computed torque':<44}{THESIS_COMPUTED_TORQUE_MM:>16.3f}")
    return "\n".join(lines)


def _plot(results: list[dict[str, Any]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 1.2 + 0.6 * len(VARIANTS)))
    height = 0.8 / len(results)
    rows = np.arange(len(VARIANTS))[::-1]  # the printed form on top
    for k, r in enumerate(results):
        values = [r["variants"].get(name, {}).get("true_tip_rms_mm", np.nan) for name, *_ in VARIANTS]
        ax.barh(rows - k * height, values, height, label=f"seed {r['seed']}")
    ax.axvline(THESIS_COMPUTED_TORQUE_MM, color="k", linestyle="--", label="thesis Table 7 (0.678 mm)")
    labels = [d + (" (skipped)" if all(n in r["skipped"] for r in results) else "") for n, d, *_ in VARIANTS]
    ax.set_yticks(rows - 0.4 + height / 2, labels)
    ax.set_xlabel("true needle-tip RMS error [mm]")
    ax.set_title("Computed torque, eq. 48 as printed to the main job's")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="0", help="as-built seeds, comma-separated (default 0)")
    parser.add_argument("--quick", action="store_true", help="the main job's quick settings (tests)")
    parser.add_argument("--out", type=Path, default=Path("out/insert_needle"), help="the main job's --out")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    try:
        seeds = seed_list(args.seeds)
        if args.json is not None:
            check_writable(args.json)
        results = []
        for seed in seeds:
            results.append(
                computed_torque_ablation(
                    seed,
                    out_dir=args.out / f"seed{seed}",
                    quick=args.quick,
                    log=lambda line, s=seed: print(f"[{time.perf_counter() - started:6.1f} s] seed {s}: {line}"),
                )
            )
    except ObrPinError as error:
        print(f"{type(error).__name__}: {error}", file=sys.stderr)
        return 1
    print()
    print(_table(results))
    print(f"plot: {_plot(results, args.out / 'computed_torque_ablation.png')}")
    if args.json is not None:
        write_text_atomic(args.json, json.dumps({"seeds": results}, indent=1))
        print(f"results: {args.json}")
    print(f"done in {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
