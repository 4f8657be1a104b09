"""Real-time factor of the simulated OBR under a joint PD with gravity feed-forward at 1 kHz.

Prints the per-control-period cost broken down into the rigid-body dynamics (constraintDynamics),
the drives (tendons, friction, motors), the loop-closure upkeep (residual, projection), the limit
checks, and the rest (DAQ, controller, logging), and a line ``real-time factor: <N>x``.
Aim (issue 4): >= 20x on one core.

Run:  python benchmarks/plant.py [--seconds 10] [--substeps 1]
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import numpy as np
import pinocchio as pin

import obr_pin
from obr_pin.control import JointPD
from obr_pin.sim import Plant
from obr_pin.sim import plant as plant_module


def joint_pd(plant: Plant) -> JointPD:
    """PD on the raw encoder rate [N m/rad, N m s/rad at the links] plus the nominal model's gravity
    torque at home as a constant feed-forward (the motion stays within 5 deg of home; evaluating
    the gravity torque every period would cost a closure of the model, ~100 us)."""
    model = obr_pin.load(**dict(plant.nominal_params.model_overrides))
    return JointPD(
        model,
        plant.nominal_params.gear_ratio,
        kp=3.0,
        kd=0.08,
        rate_cutoff=None,
        gravity="none",
        bias=model.gravity_torque(model.home),
    )


def reference(home: np.ndarray):
    """5 deg, 0.5 Hz sines on all axes around home [rad]."""
    return lambda t: home + np.deg2rad(5.0) * np.sin(2 * np.pi * 0.5 * t)


def clean_run(seconds: float, substeps: int) -> tuple[float, float, dict]:
    """(wall time [s], CPU time [s], log metadata) of one uninstrumented run."""
    plant = Plant(seed=0, substeps=substeps)
    controller = joint_pd(plant)
    wall, cpu = time.perf_counter(), time.process_time()
    log = plant.run(controller, reference(plant.robot.home), seconds, progress=False)
    return time.perf_counter() - wall, time.process_time() - cpu, log.metadata


def breakdown(seconds: float, substeps: int) -> tuple[dict[str, float], float, int]:
    """Per-part times [s] of one instrumented run (the timers add ~0.3 us a call), its wall time, periods."""
    plant = Plant(seed=0, substeps=substeps)
    costs: dict[str, float] = defaultdict(float)
    real_constraint_dynamics = pin.constraintDynamics
    kernels = {name: getattr(plant_module._kernels, name) for name in ("first_half", "tendons", "second_half")}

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
    for name, kernel in kernels.items():  # the compiled drive and Verlet arithmetic
        setattr(plant_module._kernels, name, timed("drives + Verlet (compiled kernels)", kernel))
    plant._keep_closed = timed("loop upkeep (residual, pull-back)", plant._keep_closed)  # type: ignore[method-assign]
    plant._check_closed = timed("loop check (every 10 periods)", plant._check_closed)  # type: ignore[method-assign]
    plant._check_limits = timed("limit checks", plant._check_limits)  # type: ignore[method-assign]
    plant.encoder_angles = timed("encoders", plant.encoder_angles)  # type: ignore[method-assign]
    controller = joint_pd(plant)
    controller.update = timed("controller (PD + constant gravity)", controller.update)  # type: ignore[method-assign]
    start = time.perf_counter()
    try:
        log = plant.run(controller, reference(plant.robot.home), seconds, progress=False)
    finally:
        plant_module.pin.constraintDynamics = real_constraint_dynamics  # type: ignore[attr-defined]
        for name, kernel in kernels.items():
            setattr(plant_module._kernels, name, kernel)
    elapsed = time.perf_counter() - start
    costs["rest (integration, DAQ, logging, tips)"] = elapsed - sum(costs.values())
    return costs, elapsed, len(log.t)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0, help="robot time to simulate [s]")
    parser.add_argument("--substeps", type=int, default=1, help="integration steps per 1 ms period")
    parser.add_argument("--repeat", type=int, default=3, help="clean runs; the best is reported")
    parser.add_argument("--quick", action="store_true", help="0.2 s, once (a smoke test, not a measurement)")
    args = parser.parse_args()
    seconds = 0.2 if args.quick else args.seconds
    repeat = 1 if args.quick else max(1, args.repeat)

    clean_run(0.05, args.substeps)  # warm-up: numba loads its compiled kernels on first use
    costs, elapsed, periods = breakdown(min(seconds, 3.0), args.substeps)
    print(f"per-period cost, instrumented run of {periods} periods, {args.substeps} integration step(s) each:")
    for name, value in sorted(costs.items(), key=lambda item: -item[1]):
        print(f"  {name:42s} {value / periods * 1e6:8.1f} us/period  ({value / elapsed:5.1%})")
    print(f"  {'total (instrumented)':42s} {elapsed / periods * 1e6:8.1f} us/period")

    runs = [clean_run(seconds, args.substeps) for _ in range(repeat)]
    wall = min(run[0] for run in runs)
    cpu = min(run[1] for run in runs)
    metadata = runs[-1][2]
    print(f"clean runs: {repeat} x {seconds:.1f} s of robot time under the PD, best of them:")
    print(f"  wall {wall / seconds * 1e3:6.1f} us/period, CPU {cpu / seconds * 1e3:6.1f} us/period")
    print(f"  loop residual of the state (every 10 periods): {metadata['drift_max_m']:.2e} m")
    print(f"  largest residual within a step, before the pull-back: {metadata['step_excursion_max_m']:.2e} m")
    protocol = 5 * 100 * 60.0  # thesis ch. V: 100 frequencies x 60 s, per axis
    minutes = protocol * wall / seconds / 60
    print(f"  the thesis identification protocol (5 axes x 100 x 60 s): {minutes:.0f} min at this speed")
    print(f"real-time factor: {seconds / wall:.1f}x")


if __name__ == "__main__":
    main()
