"""The identification campaign's summary and plot (obr_pin.workflow.identification_campaign) on
given grades, the shared aim table, and the example's refusals; a whole seed runs in
tests/test_examples.py (slow) and the chain itself in tests/test_identify_example.py."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from obr_pin.errors import InputError
from obr_pin.workflow.aim_table import aim_summary
from obr_pin.workflow.identification_campaign import AIMS, identify_seed, plot, summary
from obr_pin.workflow.identify import identify, simulated_rigs

ROOT = Path(__file__).resolve().parents[2]


def _result(seed: int, friction: list[float], **others: float | None) -> dict[str, object]:
    row: dict[str, object] = {name: 0.5 * aim for name, aim in AIMS.items()}
    row.update(seed=seed, protocol="quick", friction_rms_rel=friction, friction_rms_rel_max=max(friction))
    row.update(base_params_heldout_rel_err=0.002, nominal_heldout_rel_err=0.2)
    row.update(others)
    return row


def test_the_summary_counts_the_seeds_within_each_aim_per_axis_too() -> None:
    results = [
        _result(0, [0.01, 0.02, 0.03, 0.01, 0.01]),
        _result(1, [0.01, 0.02, 0.14, 0.01, 0.01], frf_freq_rel_err_max=None),
        _result(2, [0.05, 0.02, 0.03, 0.01, 0.01], heldout_identified_over_nominal=1.2),
    ]
    table, numbers = summary(results)
    assert numbers["friction_rms_rel_max"]["met"] == 2 and numbers["friction_rms_rel_max"]["worst_seeds"][0] == 1
    assert numbers["frf_freq_rel_err_max"]["seeds"] == 2  # None: not graded on that seed
    assert numbers["heldout_identified_over_nominal"]["met"] == 2
    assert numbers["friction_rms_rel_per_axis"]["max"] == [0.05, 0.02, 0.14, 0.01, 0.01]
    assert math.isclose(numbers["friction_rms_rel_per_axis"]["median"][2], 0.03)
    assert "friction_rms_rel per axis" in table and "2/3" in table
    json.dumps(numbers, allow_nan=False)


def test_the_aim_table_refuses_nothing_and_writes_strict_json_for_missing_figures() -> None:
    with pytest.raises(InputError, match="no results"):
        aim_summary([], {"x": 1.0})
    with pytest.raises(InputError, match="no aims"):
        aim_summary([{"seed": 0, "x": 1.0}], {})
    _, numbers = aim_summary([{"seed": 4, "x": math.nan}], {"x": 1.0, "y": 2.0}, failed=1)
    assert numbers["x"]["seeds"] == 0 and numbers["y"]["max"] is None and numbers["failed"] == 1
    json.dumps(numbers, allow_nan=False)


def test_the_plot_is_written_and_needs_friction_figures(tmp_path) -> None:
    path = tmp_path / "summary.png"
    plot([_result(k, [0.01 * (k + 1)] * 5) for k in range(8)], path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000
    with pytest.raises(InputError, match="no result"):
        plot([{"seed": 0}], tmp_path / "none.png")


def test_a_missing_calibration_file_is_refused_before_anything_runs(tmp_path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        identify_seed(0, out_dir=tmp_path, calibration=tmp_path / "nowhere.json")
    assert not list(tmp_path.iterdir())


def test_identify_refuses_a_calibration_that_is_not_one(tmp_path) -> None:
    from obr_pin.sim import as_built, nominal

    with pytest.raises(InputError, match="calibration must be a Calibration"):
        identify(simulated_rigs(as_built(seed=0), seed=0, frf=False), nominal=nominal(), out_dir=tmp_path,
                 calibration="calibration.json")  # type: ignore[arg-type]  # fmt: skip


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--seeds", "0"], "--seeds must be >= 1"),
        (["--seeds", "2", "--calibrations", "{tmp}"], "has no calibration.json for seeds [0, 1]"),
    ],
)
def test_the_example_refuses_bad_arguments(tmp_path, arguments, message) -> None:
    command = [sys.executable, str(ROOT / "examples/identification_monte_carlo.py"), "--out", str(tmp_path / "out")]
    command += [a.replace("{tmp}", str(tmp_path)) for a in arguments]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 1 and message in result.stderr, result.stderr
