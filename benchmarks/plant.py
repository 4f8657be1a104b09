"""Real-time factor of the simulated OBR at 1 kHz, under a joint PD and under computed torque.

The rig: ``Plant(as_built(seed=0))`` read through its design conversion; the reference: 5 deg,
0.5 Hz sines on every axis about home (out of phase), a ``ReferenceTable`` with rates and
accelerations. The controllers: a :class:`~obr_pin.control.JointPD` on the measured angles (raw
rate, the nominal gravity torque at home as a constant feed-forward), and a
:class:`~obr_pin.control.ComputedTorque` from the design belief (its default gains; M, h and G of
the believed model at the measured state every period, the robot's one-call dynamics), the run
started at rest on the reference's first row.

Prints, per controller, the per-period cost of an instrumented run broken down (the compiled
segments of :mod:`obr_pin.sim.segment`, the loop keeper's refreshes and checks among them; the periods
the Python loop runs, the loop itself and the run's set-up), then the best of ``--repeat`` clean runs as a time per
period and as a multiple of one ``pin.constraintDynamics`` call on the plant's links timed in the
same process right after each run (wall and CPU time: on a shared machine the CPU ratio holds up
better), and the lines ``real-time factor: <N>x`` (PD) and ``real-time factor (computed torque):
<N>x`` (wall time). Aims (issue 11): >= 50x under the PD, >= 25x under computed torque, on an idle
core.

By default the benchmark runs once per core it may use, each time in a child process pinned to that
core, and reports the factors of the idle core, the one whose stand-alone constraintDynamics call ran
fastest, with the other cores' on a line each (on a virtual machine one core may run much slower
at times: it shares a physical core with a busy neighbour, or takes the interrupts). ``--cpu N``
runs on core N only (this process pins itself after its imports: start it under ``taskset -c N``
to pin the threads those start too), ``--quick`` in this process.

Run:  python benchmarks/plant.py [--seconds 10] [--repeat 3] [--substeps 1] [--cpu N] [--quick]
"""

from __future__ import annotations

import argparse
import functools
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from threadpoolctl import threadpool_limits

import obr_pin
import obr_pin.sim.segment as segment
from obr_pin.control import Belief, ComputedTorque, JointPD
from obr_pin.experiment import EncoderConversion, ReferenceTable
from obr_pin.sim import Plant, TruthRecord, as_built, nominal
from obr_pin.sim.mechanics import PROXIMAL_SETTINGS  # the plant's own settings of its dynamics call

DYNAMICS_CALLS = 2000  # per timing pass of the stand-alone constraintDynamics
CONTROLLERS = ("PD", "computed torque")


def joint_pd(conversion: EncoderConversion) -> JointPD:
    """PD on the raw encoder rate [N m/rad, N m s/rad at the links] plus the nominal model's gravity
    torque at home as a constant feed-forward (the motion stays within 5 deg of home)."""
    model = obr_pin.load(**nominal().load_arguments)
    return JointPD(
        model, conversion.gear_ratio, kp=3.0, kd=0.08, period=1e-3, rate_cutoff=None, gravity="none",
        bias=model.gravity_torque(model.home),
    )  # fmt: skip


def sines(seconds: float, period: float) -> ReferenceTable:
    """5 deg, 0.5 Hz sines about home [rad], axis i a radian of phase behind axis i - 1, one row a
    period, with their rates and accelerations."""
    t = np.arange(max(1, round(seconds / period)))[:, None] * period
    home, omega, amplitude = np.deg2rad(obr_pin.HOME_DEG), 2 * np.pi * 0.5, np.deg2rad(5.0)
    phase = omega * t - np.arange(5)
    return ReferenceTable(
        home + amplitude * np.sin(phase),
        dtheta=amplitude * omega * np.cos(phase),
        ddtheta=-amplitude * omega**2 * np.sin(phase),
    )


def run(
    kind: str, seconds: float, substeps: int, plant: Plant | None = None
) -> tuple[float, float, Plant, TruthRecord]:
    """(wall time [s], CPU time [s], the plant, its truth record) of one run under ``kind``."""
    plant = Plant(as_built(seed=0), substeps=substeps) if plant is None else plant
    reference = sines(seconds, plant.control_period)
    options: dict[str, Any] = {}
    if kind == "PD":
        controller: object = joint_pd(plant.design_conversion())
    else:
        belief = Belief.design()
        controller = ComputedTorque(belief)
        start = reference.theta[0]
        options = {"start": start, "held_command": belief.gear_ratio * belief.gravity_torque(start)}
    wall, cpu = time.perf_counter(), time.process_time()
    plant.run(controller, reference, seconds, progress=False, **options)  # type: ignore[arg-type]
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    assert plant.last_truth is not None
    return wall, cpu, plant, plant.last_truth


def constraint_dynamics_us(plant: Plant, passes: int = 3) -> tuple[float, float]:
    """One ``pin.constraintDynamics`` call, wall and CPU time [us] (each the best of ``passes`` means over
    DYNAMICS_CALLS calls), on the plant's links (``plant.robot``: its model and loop constraints) at its
    present state, as the plant's own call is made (proximal solve, PROXIMAL_SETTINGS)."""
    robot = plant.robot
    model, data = robot.model, robot.model.createData()
    constraints = pin.StdVec_RigidConstraintModel()
    constraint_data = pin.StdVec_RigidConstraintData()
    for constraint in robot.constraint_models:
        constraints.append(constraint)
        constraint_data.append(constraint.createData())
    pin.initConstraintDynamics(model, data, constraints, constraint_data)
    settings = pin.ProximalSettings(*PROXIMAL_SETTINGS)
    q, v, tau = plant.q, plant.v, np.zeros(model.nv)
    wall = cpu = float("inf")
    for _ in range(passes):
        start, start_cpu = time.perf_counter(), time.process_time()
        for _ in range(DYNAMICS_CALLS):
            pin.constraintDynamics(model, data, q, v, tau, constraints, constraint_data, settings)
        wall = min(wall, (time.perf_counter() - start) / DYNAMICS_CALLS)
        cpu = min(cpu, (time.process_time() - start_cpu) / DYNAMICS_CALLS)
    return wall * 1e6, cpu * 1e6


def breakdown(kind: str, seconds: float, substeps: int) -> tuple[dict[str, float], float, int, int]:
    """Per-part times [s] of one instrumented run, its wall time, its periods and how many of them
    ran compiled. Timed: the segment kernel (``obr_pin.sim.segment.run_segment``, looked up at each
    call); the rest is the Python loop's periods, the loop itself and the run's set-up."""
    plant = Plant(as_built(seed=0), substeps=substeps)
    costs = {"compiled segments (run_segment)": 0.0}

    def timed(name: str, method: Callable[..., Any]) -> Callable[..., Any]:
        def wrapper(*arguments: Any) -> Any:
            start = time.perf_counter()
            result = method(*arguments)
            costs[name] += time.perf_counter() - start
            return result

        return wrapper

    kernel = segment.run_segment
    segment.run_segment = timed("compiled segments (run_segment)", kernel)  # type: ignore[assignment]
    try:
        elapsed, _, plant, truth = run(kind, seconds, substeps, plant)
    finally:
        segment.run_segment = kernel
    costs["Python loop: its periods, the loop, the run's set-up"] = elapsed - sum(costs.values())
    periods = round(seconds / plant.control_period)
    return costs, elapsed, periods, int(truth.facts["compiled_periods"])


def measure(kind: str, seconds: float, repeat: int, substeps: int) -> tuple[float, float]:
    """Print the breakdown and the clean runs of ``kind``; returns the best wall time per period and
    of one stand-alone ``pin.constraintDynamics`` call [us]."""
    run(kind, 0.05, substeps)  # warm-up: numba loads its compiled kernels on first use
    costs, elapsed, periods, compiled = breakdown(kind, min(seconds, 3.0), substeps)
    print(f"{kind}: per-period cost, instrumented run of {periods} periods ({compiled} compiled), {substeps} step(s)")
    for name, value in sorted(costs.items(), key=lambda item: -item[1]):
        print(f"  {name:55s} {value / periods * 1e6:8.1f} us/period  ({value / elapsed:5.1%})")
    print(f"  {'total (instrumented)':55s} {elapsed / periods * 1e6:8.1f} us/period")
    walls, cpus, calls_wall, calls_cpu = [], [], [], []
    truth = None
    for _ in range(repeat):
        wall, cpu, plant, truth = run(kind, seconds, substeps)
        walls.append(wall)
        cpus.append(cpu)
        call_wall, call_cpu = constraint_dynamics_us(plant)
        calls_wall.append(call_wall)
        calls_cpu.append(call_cpu)
    assert truth is not None
    period_us, period_cpu_us = min(walls) / seconds * 1e3, min(cpus) / seconds * 1e3  # [us] per 1 ms period
    call_us, call_cpu_us = min(calls_wall), min(calls_cpu)
    print(f"  clean runs: {repeat} x {seconds:.1f} s of robot time, best: wall {period_us:6.1f} us/period, CPU "
          f"{period_cpu_us:6.1f} us/period")  # fmt: skip
    print(f"  one pin.constraintDynamics call (stand-alone, after each run, best): wall {call_us:.1f} us, CPU "
          f"{call_cpu_us:.1f} us")  # fmt: skip
    ratio, ratio_cpu = period_us / call_us, period_cpu_us / call_cpu_us
    print(f"  a period costs {ratio:.1f} such calls by wall time, {ratio_cpu:.1f} by CPU time (the plant itself makes "
          f"{substeps} a period)")  # fmt: skip
    print(f"  loop residual of the state (every 50 periods): {truth.facts['drift_max_m']:.2e} m; largest within a "
          f"step, before the pull-back: {truth.facts['step_excursion_max_m']:.2e} m")  # fmt: skip
    if truth.crash is not None:
        print(f"  the run crashed: {truth.crash}")
    return period_us, call_us


def on_this_core(seconds: float, repeat: int, substeps: int) -> None:
    """Both controllers in this process; prints their figures and the real-time factors."""
    # one BLAS thread throughout: building a controller (its stability check) otherwise leaves BLAS
    # threads spinning on the second core into the timed run
    with threadpool_limits(1):
        figures = {kind: measure(kind, seconds, repeat, substeps) for kind in CONTROLLERS}
    best = {kind: period for kind, (period, _) in figures.items()}
    protocol = 5 * 100 * 60.0  # thesis ch. V: 100 frequencies x 60 s, per axis
    minutes = protocol * best["PD"] * 1e-3 / 60
    print(f"the thesis identification protocol (5 axes x 100 x 60 s) under the PD: {minutes:.0f} min at this speed")
    print(f"{REFERENCE} {min(call for _, call in figures.values()):.2f} us")
    print(f"real-time factor: {1e3 / best['PD']:.1f}x")
    print(f"real-time factor (computed torque): {1e3 / best['computed torque']:.1f}x")


REFERENCE = "one pin.constraintDynamics call on this core, best:"
FACTORS = ("real-time factor:", "real-time factor (computed torque):")


def figures_of(output: str) -> dict[str, float]:
    """The reference call [us] and the real-time factors from a child's output, by their labels."""
    figures = {}
    for line in output.splitlines():
        if line.startswith(REFERENCE):
            figures[REFERENCE] = float(line.split()[-2])  # "... best: 10.23 us"
        elif line.startswith(FACTORS):
            label, value = line.rsplit(" ", 1)  # "real-time factor: 55.2x"
            figures[label] = float(value.rstrip("x"))
    return figures


def on_each_core(arguments: list[str], cores: list[int]) -> None:
    """The benchmark once per core, each in a child process pinned to it; then the factors on the
    idle core: the one whose stand-alone constraintDynamics call ran fastest (a core that shares its
    physical core with a busy neighbour, or takes the machine's interrupts, runs everything slower)."""
    found: dict[int, dict[str, float]] = {}
    for core in cores:
        print(f"== core {core}", flush=True)
        command = [sys.executable, str(Path(__file__).resolve()), "--cpu", str(core), *arguments]
        pin_to = functools.partial(os.sched_setaffinity, 0, {core})  # before it starts: its threads stay there
        child = subprocess.run(command, capture_output=True, text=True, check=False, preexec_fn=pin_to)
        sys.stdout.write(child.stdout)
        if child.returncode != 0:
            sys.stderr.write(child.stderr)
            raise SystemExit(f"the benchmark on core {core} failed (exit {child.returncode})")
        found[core] = figures_of(child.stdout)
        if set(found[core]) != {REFERENCE, *FACTORS}:
            raise SystemExit(f"the benchmark on core {core} printed no figures (its output is above)")
    idle = min(found, key=lambda core: found[core][REFERENCE])
    others = ", ".join(f"core {c}: {found[c][REFERENCE]:.2f} us" for c in cores if c != idle)
    print(f"== the idle core: {idle} (one constraintDynamics call {found[idle][REFERENCE]:.2f} us; {others})")
    for core in cores:
        if core != idle:
            pd, ct = (found[core][label] for label in FACTORS)
            print(f"on core {core}: {pd:.1f}x under the PD, {ct:.1f}x under computed torque")
    for label in FACTORS:
        print(f"{label} {found[idle][label]:.1f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0, help="robot time to simulate [s]")
    parser.add_argument("--substeps", type=int, default=1, help="integration steps per 1 ms period")
    parser.add_argument("--repeat", type=int, default=3, help="clean runs; the best is reported")
    parser.add_argument("--quick", action="store_true", help="0.2 s, once, in this process (a smoke test)")
    parser.add_argument("--cpu", type=int, default=None, help="run on this core only, in this process")
    args = parser.parse_args()
    cores = sorted(os.sched_getaffinity(0))
    if args.cpu is not None:
        if args.cpu not in cores:
            parser.error(f"--cpu {args.cpu}: this process may run on cores {cores}")
        os.sched_setaffinity(0, {args.cpu})
    if args.quick or args.cpu is not None or len(cores) == 1:
        seconds = 0.2 if args.quick else args.seconds
        on_this_core(seconds, 1 if args.quick else max(1, args.repeat), args.substeps)
        return
    on_each_core(
        ["--seconds", str(args.seconds), "--repeat", str(args.repeat), "--substeps", str(args.substeps)], cores
    )


if __name__ == "__main__":
    main()
