"""Cost of the needle-tip workspace (thesis ch. III): the thesis's 1 deg sweep against the faster methods.

1. The 5-axis joint sweep: one Pinocchio closure a pose against the vectorised closed form, the
   grids from 10 deg down; the 2 and 1 deg grids (about 2e8 and 7e9 poses) are EXTRAPOLATED from
   the measured per-pose cost, not run.
2. The reduced sweep (theta1, theta2 on a grid, back axes and insertion in closed form; see
   ``obr_pin.design.reachability``) at 1 deg, per tested point: plain (every pose of the 1 deg
   front grid for every point) against adaptive (square needle first, then nested grids from 20 deg
   down to 1 deg, only for the points not yet reached), on random points in the tips' bounding box.
3. The largest cube to 1 mm (``largest_reachable_cube``) against the extrapolated 1 deg 5-axis sweep,
   from one start and from six (the multi-start scan across the front plane; skipped with --quick).

Run:  python benchmarks/workspace.py [--quick]
"""

from __future__ import annotations

import time

import numpy as np
from _timing import benchmark_arguments

import obr_pin
from obr_pin.design import largest_reachable_cube, reachable
from obr_pin.design.workspace import admissible_tips, grid_thetas, tip_cloud
from obr_pin.errors import JointLimitError, NeedleDisengagedError


def main() -> None:
    args = benchmark_arguments(__doc__)
    robot = obr_pin.load()
    thetas = np.random.default_rng(0).uniform(robot.theta_lower, robot.theta_upper, (100_000, 5))
    start = time.perf_counter()
    for theta in thetas[: args.poses]:
        try:
            robot.needle_tip(theta)
        except (JointLimitError, NeedleDisengagedError):
            pass
    pinocchio_us = (time.perf_counter() - start) / args.poses * 1e6
    start = time.perf_counter()
    for _ in range(args.repeat):
        admissible_tips(robot, thetas)
    vector_us = (time.perf_counter() - start) / (args.repeat * len(thetas)) * 1e6
    print("obr-pin workspace")
    print("1. 5-axis joint sweep")
    print(f"  Pinocchio closure per pose        {pinocchio_us:9.2f} us/pose")
    print(f"  vectorised closed form per pose   {vector_us:9.3f} us/pose   ratio {pinocchio_us / vector_us:6.0f}")
    step_list = (10.0,) if args.quick else (10.0, 6.0, 4.0)
    cloud = None
    for step in step_list:
        start = time.perf_counter()
        cloud = tip_cloud(robot, step=np.deg2rad(step))
        elapsed = time.perf_counter() - start
        print(
            f"  {step:4.0f} deg grid: {cloud.evaluated:12d} poses in {elapsed:7.2f} s"
            f" ({elapsed / cloud.evaluated * 1e6:.3f} us/pose with the bookkeeping)"
        )
    sweep_1deg = 0.0
    for step in (2.0, 1.0):
        poses = int(np.prod([len(axis) for axis in grid_thetas(robot, np.deg2rad(step))]))
        seconds = poses * vector_us * 1e-6
        sweep_1deg = seconds
        print(
            f"  {step:4.0f} deg grid: {poses:12.3e} poses: EXTRAPOLATED {seconds / 3600:7.2f} h vectorised, "
            f"{poses * pinocchio_us * 1e-6 / 86400:7.1f} days with Pinocchio"
        )

    assert cloud is not None
    count = 20 if args.quick else 400
    low, high = cloud.tip.min(axis=0), cloud.tip.max(axis=0)
    points = np.random.default_rng(1).uniform(low, high, (count, 3))
    step = np.deg2rad(1.0)
    plain_us, adaptive_us = [], []
    for _ in range(args.repeat):
        start = time.perf_counter()
        plain = reachable(robot, points, front_step=step, adaptive=False)
        plain_us.append((time.perf_counter() - start) / count * 1e6)
        start = time.perf_counter()
        adaptive = reachable(robot, points, front_step=step)
        adaptive_us.append((time.perf_counter() - start) / count * 1e6)
    plain_median, adaptive_median = float(np.median(plain_us)), float(np.median(adaptive_us))
    print(f"2. reduced sweep at 1 deg, {count} random points in the tips' bounding box")
    print(f"  plain (all 1 deg front poses)     {plain_median:9.1f} us/point   reachable {plain.mean():.3f}")
    print(
        f"  adaptive (square, 20 .. 1 deg)    {adaptive_median:9.1f} us/point   reachable {adaptive.mean():.3f}"
        f"   ratio {plain_median / adaptive_median:6.1f}"
    )
    if args.quick:
        print("3. largest cube to 1 mm: skipped with --quick")
        return
    start = time.perf_counter()
    cube = largest_reachable_cube(robot, voxel=0.02, tolerance=0.001, spacing=0.001)
    elapsed = time.perf_counter() - start
    print(
        f"3. largest cube to 1 mm: {cube.side * 1e3:.1f} mm in {elapsed:.1f} s ({cube.checks} cube checks);"
        f" the 1 deg 5-axis sweep (EXTRAPOLATED) takes {sweep_1deg / elapsed:.0f} x longer"
    )
    start = time.perf_counter()
    multi = largest_reachable_cube(robot, voxel=0.02, tolerance=0.001, spacing=0.001, starts=6)
    multi_elapsed = time.perf_counter() - start
    print(
        f"   multi-start: {multi.side * 1e3:.1f} mm over {multi.starts} starts in {multi_elapsed:.1f} s"
        f" ({multi.checks} cube checks, {multi.scanned} centres scanned), {multi_elapsed / elapsed:.1f} x one start"
    )


if __name__ == "__main__":
    main()
