"""Per-call times of the closed-chain dynamics at new poses, each also as a ratio to one ``pin.rnea``
call on the same cut-tree model measured in the same run (noise on a shared machine cancels).

Aims (issue 11), at a new pose: M, h and G together (``Robot.dynamics``) <= 30 us,
``inverse_dynamics`` <= 30 us, the batch form (``Robot.dynamics_batch``) <= 10 us per state (all
``--poses`` states in one call, as an identification makes it; 10-state calls are shown too).
"New pose": every call gets a different theta (the completion cache is emptied). The per-call
reference (``ClosedLoopModel``'s methods at a completed q) is timed for comparison, and so are the
thesis's closed forms of one stage. ``--busy`` measures again with a competing busy process.

Run:  python benchmarks/dynamics.py [--poses 200] [--repeat 7] [--busy]
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from _timing import RneaClock, benchmark_arguments, competing_process, report, timed

import obr_pin
from obr_pin.thesis import dynamics as thesis
from obr_pin.thesis.comparison import random_states
from obr_pin.thesis.lumped import stage_parameters
from obr_pin.thesis.rigid_stage import rigid_stage_from_robot

AIMS = {"dynamics: M, h, G": 30.0, "inverse_dynamics": 30.0, "dynamics_batch (per state)": 10.0}


def main() -> None:
    args = benchmark_arguments(__doc__)
    robot = obr_pin.load()
    states = random_states(robot, args.poses, seed=3)
    thetas = np.array([s[0] for s in states])
    dthetas = np.array([s[1] for s in states])
    completed = [(robot.complete(s[0]), s[1], s[2]) for s in states]
    back = obr_pin.load(build="back", rotor_as_armature=False)
    back_states = random_states(back, args.poses, seed=4)
    p_back = stage_parameters(back)
    rigid = rigid_stage_from_robot(back)
    clock = RneaClock(robot.model, robot.complete(robot.home))
    out = obr_pin.Dynamics.empty(5)

    def new_pose(call: Callable[[Any], object]) -> Callable[[Any], object]:
        def run(state: Any) -> object:
            robot._completion.clear()
            return call(state)

        return run

    window = 10  # states per batch call: short calls, so that single calls can be undisturbed
    windows = [(thetas[i : i + window], dthetas[i : i + window]) for i in range(0, len(thetas) - window + 1, window)]

    def batch(pair: tuple[np.ndarray, np.ndarray]) -> object:
        robot._completion.clear()
        return robot.dynamics_batch(*pair)

    def measure() -> dict[str, tuple[float, float, float]]:
        rows = {
            "dynamics: M, h, G": timed(
                new_pose(lambda s: robot.dynamics(s[0], s[1], out=out)), states, args.repeat, clock
            ),
            "inverse_dynamics": timed(new_pose(lambda s: robot.inverse_dynamics(*s)), states, args.repeat, clock),
            "mass_matrix": timed(new_pose(lambda s: robot.mass_matrix(s[0])), states, args.repeat, clock),
            "forward_dynamics (pin.constraintDynamics)": timed(
                new_pose(lambda s: robot.forward_dynamics(s[0], s[1], s[2])), states, args.repeat, clock
            ),
            "reference: loop.mass_matrix + nonlinear_effects + gravity at q": timed(
                lambda s: (
                    robot.loop.mass_matrix(s[0]),
                    robot.loop.nonlinear_effects(s[0], s[1]),
                    robot.loop.gravity(s[0]),
                ),
                completed,
                args.repeat,
                clock,
            ),
            "back stage, thesis eqs. 37-40 (numpy)": timed(
                lambda s: (
                    thesis.back_mass_matrix(s[0], p_back),
                    thesis.back_coriolis(s[0], s[1], p_back),
                    thesis.back_gravity(s[0], p_back),
                ),
                back_states,
                args.repeat,
                clock,
            ),
            "back stage, rigid closed form (sympy)": timed(
                lambda s: (rigid.mass_matrix(s[0]), rigid.coriolis_matrix(s[0], s[1]), rigid.gravity(s[0])),
                back_states,
                args.repeat,
                clock,
            ),
        }
        us, ratio, unit = timed(batch, windows or [(thetas, dthetas)], args.repeat, clock)
        size = window if windows else len(thetas)
        rows[f"dynamics_batch, {size} states a call (per state)"] = (us / size, ratio / size, unit)
        # the identification's use: all the poses in one call (the per-call checks shared)
        us, ratio, unit = timed(batch, [(thetas, dthetas)] * 5, args.repeat, clock)
        rows["dynamics_batch (per state)"] = (us / len(thetas), ratio / len(thetas), unit)
        return rows

    header = f"obr-pin dynamics, {args.poses} seeded new states, 20th percentile of single calls, {args.repeat} passes"
    rows = measure()
    report(header + " (no competing process started)", rows, AIMS)
    share = rows["dynamics: M, h, G"][0] / 1000
    print(f"  share of a 1 kHz period taken by M, h, G at a new pose: {share:.1%}")
    if args.busy:
        with competing_process(True):
            report(header + " (with a competing busy process)", measure(), AIMS)


if __name__ == "__main__":
    main()
