"""The error budget of the best controller (obr_pin.workflow.error_budget), graded on the true tip.

With the belief a perfect identification gives, the stretch-compensated controller's true tip error
is mostly friction's: the stick-slip of the drives that the friction law at the demanded speed
leaves. The tests pin that reading and that a 2 kHz loop with doubled gains does no worse.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from obr_pin.errors import InputError
from obr_pin.workflow.error_budget import VARIANTS, error_budget, variants_named

ROOT = Path(__file__).resolve().parents[2]


def _check(result: dict) -> None:
    runs = result["runs"]
    for name, run in runs.items():
        assert not run["crashed"] and run["saturated_fraction"] == 0.0, name
    base = runs["baseline"]["true_tip_rms_mm"]
    # friction carries most of the mean-square error: without it the tip error falls several-fold
    # (README, "What bounds the needle tip"); 0.8: what is left is tracking of the path's
    # accelerations and the tendons' dynamic stretch, smaller than the friction's share
    assert result["shares_mm"]["friction"] > 0.8 * base, result["shares_mm"]
    # the 2 kHz loop with doubled gains narrows the friction band (1 / Kp): below the baseline
    assert runs["2khz_kp_x2"]["true_tip_rms_mm"] < base, runs


def test_the_example_sizes_friction_and_the_faster_loop(tmp_path: Path) -> None:
    """examples/error_budget.py --quick on seed 0 with the baseline, the frictionless and the 2 kHz runs."""
    out = tmp_path / "out"
    result = subprocess.run(
        [sys.executable, str(ROOT / "examples/error_budget.py"), "--quick", "--variants", "no_friction,2khz_kp_x2",
         "--out", str(out), "--json", str(tmp_path / "budget.json")],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "share of the baseline's mean-square error" in result.stdout
    (budget,) = json.loads((tmp_path / "budget.json").read_text())["seeds"]
    assert list(budget["runs"]) == ["baseline", "no_friction", "2khz_kp_x2"]
    _check(budget)
    assert (out / "error_budget.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_inputs_are_typed_errors() -> None:
    with pytest.raises(InputError, match="unknown variants"):
        variants_named(["no_gravity"])
    with pytest.raises(InputError, match="seed"):
        error_budget(-1)
    with pytest.raises(InputError, match="baseline"):
        error_budget(0, variants=VARIANTS[1:2])
    result = subprocess.run(
        [sys.executable, str(ROOT / "examples/error_budget.py"), "--seeds", "0,-2"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert result.returncode == 1 and "--seeds" in result.stderr


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_the_budget_on_other_robots(seed: int) -> None:
    """Every variant on the shortened path of two more drawn robots: the same reading; quantisation
    and the halved delay alone carry no share above 0.1 mm (a count is ~0.01 deg at the links)."""
    result = error_budget(seed, quick=True)
    _check(result)
    assert result["shares_mm"]["quantisation"] < 0.1 and result["shares_mm"]["delay"] < 0.1, result["shares_mm"]
