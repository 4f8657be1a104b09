"""The calibration campaign's summary and plot (obr_pin.workflow.calibration_campaign) on given
grades; the chain itself is graded in tests/identification/test_chain.py and the example in
tests/test_examples.py."""

from __future__ import annotations

import math

import pytest

from obr_pin.errors import InputError
from obr_pin.workflow.calibration_campaign import AIMS, plot, summary


def _result(seed: int, tip: float, **others: float) -> dict[str, float]:
    row = {name: 0.5 * aim for name, aim in AIMS.items()}
    row.update(seed=seed, calibrated_tip_rms_mm=tip, **others)
    return row


def test_the_summary_counts_the_seeds_within_each_aim_and_names_the_worst() -> None:
    results = [_result(0, 0.10), _result(1, 0.25, stage_transform_err_deg=0.06), _result(2, 0.15), _result(3, 0.05)]
    table, numbers = summary(results, failed=1)
    tip = numbers["calibrated_tip_rms_mm"]
    assert tip["seeds"] == 4 and tip["met"] == 3 and tip["max"] == 0.25 and tip["worst_seeds"][:2] == [1, 2]
    assert math.isclose(tip["median"], 0.125)
    assert numbers["stage_transform_err_deg"]["met"] == 3 and numbers["gear_ratio_rel_err_max"]["met"] == 4
    assert numbers["failed"] == 1 and numbers["seeds"] == [0, 1, 2, 3]
    assert "calibrated_tip_rms_mm" in table and "3/4" in table and "tasks that failed: 1" in table


def test_an_aim_is_met_at_equality_and_nan_grades_are_not_counted() -> None:
    results = [_result(0, AIMS["calibrated_tip_rms_mm"]), _result(1, 0.1, limits_err_deg_max=math.nan)]
    _, numbers = summary(results)
    assert numbers["calibrated_tip_rms_mm"]["met"] == 2
    assert numbers["limits_err_deg_max"]["seeds"] == 1


def test_a_campaign_where_every_task_failed_still_summarises_as_strict_json() -> None:
    import json

    table, numbers = summary([], failed=2)
    assert "tasks that failed: 2" in table and numbers["calibrated_tip_rms_mm"]["max"] is None
    json.dumps(numbers, allow_nan=False)  # what the example writes


def test_nothing_to_summarise_is_an_error() -> None:
    with pytest.raises(InputError, match="no results"):
        summary([])


def test_the_plot_is_written(tmp_path) -> None:
    path = tmp_path / "tip.png"
    plot([_result(k, 0.05 + 0.01 * k) for k in range(10)], path)
    assert path.stat().st_size > 10_000
