"""Real-time factor of the simulated OBR under a joint PD with gravity feed-forward at 1 kHz.

Prints the per-control-period cost broken down into the rigid-body dynamics (constraintDynamics),
the drives (tendons, friction, motors), the loop-closure upkeep (residual, projection), the limit
checks, and the rest (DAQ, controller, logging), and a line ``real-time factor: <N>x``.
Aim (issue 4): >= 20x on one core.

Run:  python benchmarks/plant.py [--seconds 10] [--substeps 2]
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import numpy as np
import pinocchio as pin

import obr_pin
from obr_pin.sim import Plant
from obr_pin.sim import plant as plant_module


class JointPD:
    """PD on the encoder angles [N m/rad, N m s/rad at the links] plus the nominal model's gravity
    torque at home as a constant feed-forward (the motion stays within 5 deg of home)."""

    def __init__(self, plant: Plant, kp: float = 3.0, kd: float = 0.08) -> None:
        model = obr_pin.load(**dict(plant.nominal_params.model_overrides))
        self.ratio, self.kp, self.kd = plant.nominal_params.gear_ratio, kp, kd
        self.feed_forward = model.gravity_torque(model.home)
        self.previous: np.ndarray | None = None

    def update(self, t: float, theta: np.ndarray, reference: np.ndarray) -> np.ndarray:
        rate = np.zeros(5) if self.previous is None else (theta - self.previous) / 1e-3
        self.previous = theta
        return self.ratio * (self.kp * (reference - theta) - self.kd * rate + self.feed_forward)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0, help="robot time to simulate [s]")
    parser.add_argument("--substeps", type=int, default=1, help="integration steps per 1 ms period")
    parser.add_argument("--quick", action="store_true", help="0.2 s (a smoke test, not a measurement)")
    args = parser.parse_args()
    seconds = 0.2 if args.quick else args.seconds

    plant = Plant(seed=0, substeps=args.substeps)
    home = plant.robot.home
    costs: dict[str, float] = defaultdict(float)
    real_constraint_dynamics = pin.constraintDynamics

    def timed_constraint_dynamics(*arguments):
        start = time.perf_counter()
        result = real_constraint_dynamics(*arguments)
        costs["dynamics (constraintDynamics)"] += time.perf_counter() - start
        return result

    def timed(name: str, method):
        def wrapper(*arguments, **keywords):
            start = time.perf_counter()
            result = method(*arguments, **keywords)
            costs[name] += time.perf_counter() - start
            return result

        return wrapper

    plant_module.pin.constraintDynamics = timed_constraint_dynamics  # type: ignore[attr-defined]
    plant._tendons = timed("drives (tendons)", plant._tendons)  # type: ignore[method-assign]
    plant._motor_kick = timed("drives (motors, friction)", plant._motor_kick)  # type: ignore[method-assign]
    plant._keep_closed = timed("loop upkeep (residual, projection)", plant._keep_closed)  # type: ignore[method-assign]
    plant._check_limits = timed("limit checks", plant._check_limits)  # type: ignore[method-assign]
    controller = JointPD(plant)
    controller.update = timed("controller (PD + constant gravity)", controller.update)  # type: ignore[method-assign]
    start = time.perf_counter()
    log = plant.run(controller, lambda t: home + np.deg2rad(5.0) * np.sin(2 * np.pi * 0.5 * t), seconds, progress=False)
    elapsed = time.perf_counter() - start
    plant_module.pin.constraintDynamics = real_constraint_dynamics  # type: ignore[attr-defined]

    periods = len(log.t)
    accounted = sum(costs.values())
    costs["rest (integration, DAQ, logging, tips)"] = elapsed - accounted
    print(f"simulated OBR: {seconds:.1f} s of robot time, {periods} control periods, {args.substeps} substeps each")
    for name, value in costs.items():
        print(f"  {name:42s} {value / periods * 1e6:8.1f} us/period")
    print(f"  {'total':42s} {elapsed / periods * 1e6:8.1f} us/period")
    print(f"  drift (largest loop residual within a period): {log.metadata['drift_max_m']:.2e} m")
    print(f"real-time factor: {seconds / elapsed:.1f}x")


if __name__ == "__main__":
    main()
