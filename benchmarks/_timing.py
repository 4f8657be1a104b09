"""Shared by the benchmark scripts: their command line, a per-call timer, the ratio to one
``pin.rnea`` call measured in the same run, and an optional competing busy process.

Per-call times on a shared machine move by factors of 2-10 with other jobs. Each call is timed
on its own, and a row reports the 20th percentile of its calls (the typical undisturbed call: a
pass-average or a median counts the calls that other processes interrupted) and its ratio to the
same percentile of single ``pin.rnea`` calls on the same cut-tree model, timed before and after
each pass in the same run: a slowdown that hits both cancels in the ratio.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np
import pinocchio as pin


def per_call_us(function: Callable[[Any], object], inputs: Sequence[Any], repeat: int) -> float:
    """Median over ``repeat`` passes of the mean time per call [us]."""
    passes = []
    for _ in range(repeat):
        start = time.perf_counter()
        for value in inputs:
            function(value)
        passes.append((time.perf_counter() - start) / len(inputs) * 1e6)
    return statistics.median(passes)


class RneaClock:
    """One ``pin.rnea`` call on ``model`` at fixed (q, v, a): the unit of the ratios."""

    def __init__(self, model: pin.Model, q: np.ndarray, calls: int = 500) -> None:
        self.model, self.data = model, model.createData()
        rng = np.random.default_rng(0)
        self.q, self.v, self.a = q.copy(), rng.normal(size=model.nv), rng.normal(size=model.nv)
        self.calls = calls

    def samples(self) -> list[float]:
        """``calls`` single rnea calls, each timed [us]."""
        model, data, q, v, a = self.model, self.data, self.q, self.v, self.a
        clock, times = time.perf_counter, []
        for _ in range(self.calls):
            start = clock()
            pin.rnea(model, data, q, v, a)
            times.append((clock() - start) * 1e6)
        return times


def timed(
    function: Callable[[Any], object], inputs: Sequence[Any], repeat: int, clock: RneaClock
) -> tuple[float, float, float]:
    """(20th percentile of single calls [us] over ``repeat`` passes of ``inputs``, its ratio to the
    same percentile of single rnea calls, that rnea [us]), rnea timed before and after each pass."""
    for value in inputs[: min(3, len(inputs))]:
        function(value)  # warm-up (compilation, caches)
    times: list[float] = []
    units: list[float] = []
    perf = time.perf_counter
    for _ in range(repeat):
        units += clock.samples()
        for value in inputs:
            start = perf()
            function(value)
            times.append((perf() - start) * 1e6)
        units += clock.samples()
    typical, unit = _percentile(times), _percentile(units)
    return typical, typical / unit, unit


def _percentile(values: list[float], fraction: float = 0.2) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(fraction * len(ordered)))]


@contextlib.contextmanager
def competing_process(enabled: bool) -> Iterator[subprocess.Popen[bytes] | None]:
    """With ``enabled``, a busy Python loop in another process for the duration (stopped after)."""
    if not enabled:
        yield None
        return
    process = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.5)  # let it take its core
        yield process
    finally:
        process.terminate()
        process.wait(timeout=10)


#: [us] one ``pin.rnea`` on the cut-tree model on this project's machine in the sessions the aims
#: were set in (1.7-2.1 us, even with the machine loaded; README "Benchmarks"): the machine has run
#: slower since (2.9-3.3 us), so each aim [us] is also judged as a ratio, aim / REFERENCE_RNEA_US.
REFERENCE_RNEA_US = 1.8


def report(title: str, rows: dict[str, tuple[float, float, float]], aims: dict[str, float]) -> None:
    """Print rows as: name, us/call, ratio to rnea, aim [us] and whether it is met at this run's
    speed, and the aim as a ratio (at REFERENCE_RNEA_US) and whether the row's ratio meets that."""
    print(title)
    print(f"  {'':44s} {'us/call':>9s} {'x rnea':>8s} {'aim us':>8s} {'':8s} {'aim x':>6s}")
    for name, (us, ratio, _) in rows.items():
        aim = aims.get(name)
        verdict = ""
        if aim is not None:
            in_rnea = aim / REFERENCE_RNEA_US
            here, there = ("met" if us <= aim else "NOT met"), ("met" if ratio <= in_rnea else "NOT met")
            verdict = f"{aim:8.0f} {here:8s} {in_rnea:6.1f} {there}"
        print(f"  {name:44s} {us:9.1f} {ratio:8.1f} {verdict}")
    units = [unit for _, _, unit in rows.values()]
    print(f"  (one pin.rnea on the cut-tree model: {statistics.median(units):.2f} us in this run;")
    print(f"   'aim x' is the aim in rnea calls at the {REFERENCE_RNEA_US} us the aims were set at)")


def benchmark_arguments(description: str | None) -> argparse.Namespace:
    """--poses, --repeat, --busy and --quick (5 poses, 1 pass: a smoke test, not a measurement)."""
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--poses", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--busy", action="store_true", help="measure again with a competing busy process")
    parser.add_argument("--quick", action="store_true", help="5 poses, 1 pass (a smoke test, not a measurement)")
    args = parser.parse_args()
    if args.quick:
        args.poses, args.repeat = 5, 1
    return args
