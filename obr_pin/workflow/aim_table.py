"""A campaign's graded figures against their aims: the table both Monte Carlo campaigns print.

:func:`aim_summary` takes one JSON-ready result per seed (each with ``seed`` and some of the graded
figures) and, per figure of ``aims`` (an upper bound each, in the figure's unit), the median, 95th
percentile and max over the seeds that have the figure (NaN and missing are not counted), how many
met it (at or below the aim) and the three worst seeds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from obr_pin.errors import InputError

__all__ = ["aim_summary"]


def aim_summary(
    results: Sequence[Mapping[str, Any]], aims: Mapping[str, float], *, failed: int = 0
) -> tuple[str, dict[str, Any]]:
    """The table (text) and its numbers (module docstring); None in the numbers where no seed has
    the figure (strict JSON); ``failed`` counts the tasks that raised.

    Raises:
        InputError: no results and no failures, or no aims.
    """
    if not results and not failed:
        raise InputError("no results to summarise")
    if not aims:
        raise InputError("no aims to summarise against")
    header = f"{'figure':34}{'seeds':>6}{'median':>10}{'p95':>10}{'max':>10}{'aim':>8}{'met':>9}"
    rows: list[str] = [header, "-" * len(header)]
    numbers: dict[str, Any] = {}
    for name, aim in aims.items():
        graded = [r for r in results if r.get(name) is not None and math.isfinite(float(r[name]))]
        values = np.array([float(r[name]) for r in graded])
        met = int(np.sum(values <= aim))
        if values.size:
            median, p95, peak = float(np.median(values)), float(np.percentile(values, 95)), float(np.max(values))
        else:
            median = p95 = peak = math.nan
        worst = [int(r["seed"]) for r in sorted(graded, key=lambda r: -float(r[name]))[:3]]
        numbers[name] = {"seeds": int(values.size), "median": _json(median), "p95": _json(p95),
                         "max": _json(peak), "aim": aim, "met": met, "worst_seeds": worst}  # fmt: skip
        rows.append(
            f"{name:34}{values.size:6d}{median:10.4f}{p95:10.4f}{peak:10.4f}{aim:8.3g}{met:5d}/{values.size:<3d}"
        )
    rows.append(f"tasks that failed: {failed}")
    numbers["failed"] = int(failed)
    numbers["seeds"] = sorted(int(r["seed"]) for r in results)
    return "\n".join(rows), numbers


def _json(value: float) -> float | None:
    return None if math.isnan(value) else value
