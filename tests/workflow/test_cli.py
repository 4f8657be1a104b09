"""The examples' shared command-line pieces (obr_pin.workflow.cli)."""

from __future__ import annotations

import argparse

import pytest

from obr_pin.errors import InputError, TaskError
from obr_pin.workflow.cli import add_campaign_arguments, axes_argument, campaign_seeds, report_failures


def test_axes_are_distinct_numbers_one_to_five() -> None:
    assert axes_argument("4") == (4,) and axes_argument("1,3,5") == (1, 3, 5)
    for text in ("", "0", "6", "1,1", "a", "1;2"):
        with pytest.raises(argparse.ArgumentTypeError):
            axes_argument(text)


def test_campaign_options_and_seeds() -> None:
    parser = argparse.ArgumentParser()
    add_campaign_arguments(parser, seeds=7, out="out/x")
    args = parser.parse_args(["--first-seed", "3", "--workers", "2"])
    assert (args.seeds, args.first_seed, str(args.out), args.workers, args.scheduler) == (7, 3, "out/x", 2, None)
    assert list(campaign_seeds(args.seeds, args.first_seed)) == list(range(3, 10))
    for count, first in ((0, 0), (2, -1)):
        with pytest.raises(InputError, match="--seeds must be >= 1"):
            campaign_seeds(count, first)


def test_failures_are_reported_by_name(capsys) -> None:
    errors = [TaskError("seed0004", "FitError", "no resonance", "trace")]
    assert report_failures(errors) == 1 and report_failures([]) == 0
    assert capsys.readouterr().err == "seed0004: FitError: no resonance\n"
