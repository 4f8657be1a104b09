"""Command-line pieces the examples share: the axis-list argument, a campaign's options and the
report of its failed tasks (the examples are thin command lines over :mod:`obr_pin.workflow`).

Contract: :func:`axes_argument` is an ``argparse`` type for "1,4"-style axis lists (distinct axes
1-5); :func:`add_campaign_arguments` adds ``--seeds``, ``--first-seed``, ``--out``, ``--workers`` and
``--scheduler`` to a parser; :func:`campaign_seeds` checks them and returns the seeds;
:func:`report_failures` prints each failed task's name, error type and message to stderr;
:func:`seed_list` reads a "0,1,2"-style ``--seeds`` list.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from obr_pin.errors import InputError, TaskError

__all__ = ["add_campaign_arguments", "axes_argument", "campaign_seeds", "report_failures", "seed_list"]


def axes_argument(text: str) -> tuple[int, ...]:
    """``"1,4"`` -> (1, 4): distinct axes 1-5 (an ``argparse`` type: ArgumentTypeError otherwise)."""
    try:
        axes = tuple(int(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"axes must be comma-separated numbers 1-5, not {text!r}") from None
    if not axes or any(a not in range(1, 6) for a in axes) or len(set(axes)) != len(axes):
        raise argparse.ArgumentTypeError(f"axes must be distinct numbers 1-5, not {text!r}")
    return axes


def add_campaign_arguments(parser: argparse.ArgumentParser, *, seeds: int, out: str) -> None:
    """A seed campaign's options: how many seeds from which, the output folder, the cluster."""
    parser.add_argument("--seeds", type=int, default=seeds, help="how many as-built robots")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path(out))
    parser.add_argument("--workers", type=int, default=None, help="local cluster workers (default: cores)")
    parser.add_argument("--scheduler", default=None, help="a dask scheduler address instead of a local cluster")


def campaign_seeds(count: int, first: int) -> range:
    """The seeds ``first .. first + count - 1``.

    Raises:
        InputError: fewer than one seed, or a negative first seed.
    """
    if count < 1 or first < 0:
        raise InputError(f"--seeds must be >= 1 and --first-seed >= 0, not {count}, {first}")
    return range(first, first + count)


def seed_list(text: str) -> list[int]:
    """``"0,1"`` -> [0, 1]: as-built seeds >= 0, comma-separated.

    Raises:
        InputError: not integers, none, or a negative one.
    """
    try:
        seeds = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise InputError(f"--seeds must be integers separated by commas, not {text!r}") from None
    if not seeds or any(s < 0 for s in seeds):
        raise InputError(f"--seeds must be integers >= 0, not {text!r}")
    return seeds


def report_failures(errors: Sequence[TaskError]) -> int:
    """Print each failed task (name, error type, message) to stderr; returns how many failed."""
    for error in errors:
        print(f"{error.name}: {error.error_type}: {error.detail}", file=sys.stderr)
    return len(errors)
