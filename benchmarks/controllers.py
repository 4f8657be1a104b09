"""Per-tick cost of each controller, and the plant's real-time factor with each in the loop.

Controllers: PID + gravity, computed torque, stretch-compensated computed torque, and the last
inside the safety supervisor, each built from the design belief with its default gains. Per tick:
``update`` on a sequence of measurements and references along a 4 deg minimum-jerk move of the back
axes (every tick a new pose: no cached closure), timed by CPU time (on a shared machine it holds up
better than wall time), the median of ``--repeat`` passes; printed in us and as a multiple of one
``pin.rnea`` call on the same model timed in the same run. Aim (issue 12): computed torque
<= 50 us a tick.

Then each controller drives ``Plant(as_built(seed=0))`` along the same move for ``--seconds`` of
robot time: the real-time factor is robot time over CPU time of the whole run (plant, controller,
recording).

Run:  python benchmarks/controllers.py [--ticks 500] [--repeat 5] [--seconds 2] [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

# run as a script, this folder comes first on the path and this file would shadow python-control
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from obr_pin.control import Belief, ComputedTorque, PIDGravity, SafetySupervisor, StretchCompensated  # noqa: E402
from obr_pin.control.references import min_jerk  # noqa: E402
from obr_pin.experiment import Measurement, Reference, ReferenceTable  # noqa: E402
from obr_pin.sim import Plant, as_built  # noqa: E402


def move(belief: Belief, ticks: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A minimum-jerk move of axes 3-5 by (2, 4, -4) deg over ``ticks`` periods: theta, dtheta, ddtheta."""
    duration = ticks * 1e-3
    s, ds, dds = min_jerk(np.arange(ticks) / ticks)
    delta = np.deg2rad([0.0, 0.0, 2.0, 4.0, -4.0])
    return (
        belief.robot.home + np.outer(s, delta),
        np.outer(ds / duration, delta),
        np.outer(dds / duration**2, delta),
    )


def controllers(belief: Belief) -> dict[str, object]:
    return {
        "pid_gravity": PIDGravity(belief),
        "computed_torque": ComputedTorque(belief),
        "stretch_compensated": StretchCompensated(belief),
        "supervised stretch_compensated": SafetySupervisor(StretchCompensated(belief), belief),
    }


def per_tick_us(controller: object, belief: Belief, ticks: int, repeat: int) -> float:
    theta, dtheta, ddtheta = move(belief, ticks)
    counts = np.round(np.array([belief.conversion.counts(row) for row in theta])).astype(np.int64)
    # the angles themselves, not those of the rounded counts: a new pose every tick (no cached closure)
    measurements = [Measurement(c, row + 1e-7) for c, row in zip(counts, theta, strict=True)]
    references = [Reference(a, b, c) for a, b, c in zip(theta, dtheta, ddtheta, strict=True)]
    passes = []
    for _ in range(repeat):
        controller.reset()  # type: ignore[attr-defined]
        start = time.process_time()
        for k in range(ticks):
            controller.update(k * 1e-3, measurements[k], references[k])  # type: ignore[attr-defined]
        passes.append((time.process_time() - start) / ticks * 1e6)
    return statistics.median(passes)


def rnea_us(belief: Belief, calls: int = 5000) -> float:
    model = belief.robot.model
    data = model.createData()
    q, v = pin.neutral(model), np.zeros(model.nv)
    start = time.process_time()
    for _ in range(calls):
        pin.rnea(model, data, q, v, v)
    return (time.process_time() - start) / calls * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ticks", type=int, default=500)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--quick", action="store_true", help="50 ticks, 1 pass, 0.2 s runs (a smoke test)")
    args = parser.parse_args()
    if args.quick:
        args.ticks, args.repeat, args.seconds = 50, 1, 0.2
    belief = Belief.design()
    with threadpool_limits(1):
        reference_us = rnea_us(belief)
        print(f"one pin.rnea call: {reference_us:.2f} us (CPU time)")
        for name, controller in controllers(belief).items():
            cost = per_tick_us(controller, belief, args.ticks, args.repeat)
            print(f"{name + ':':32s} {cost:7.1f} us/call a tick ({cost / reference_us:6.1f} x rnea)")
    print(f"\nplant Plant(as_built(seed=0)) with each in the loop, {args.seconds:g} s of robot time:")
    ticks = max(10, round(args.seconds / 1e-3))
    params = as_built(seed=0)
    for name, controller in controllers(belief).items():
        plant = Plant(params, seed=0)
        theta, dtheta, ddtheta = move(belief, ticks)
        reference = ReferenceTable(theta, dtheta, ddtheta)
        start = time.process_time()
        plant.run(controller, reference, args.seconds, conversion=belief.conversion, start=theta[0],  # type: ignore[arg-type]
                  held_command=belief.gear_ratio * belief.gravity_torque(theta[0]), tip_every=1000)  # fmt: skip
        cpu = time.process_time() - start
        print(f"{name + ' real-time factor:':48s} {args.seconds / cpu:6.2f}x")


if __name__ == "__main__":
    main()
