"""Benchmark: the 20 s table1-tuned run on the MuJoCo plant against a bare MuJoCo loop.

Prints wall time, real-time factor (simulated seconds per wall second), and the ratio of
the closed loop to a bare loop that steps the same plant the same number of physics steps
in the same control-period chunks with a constant torque. Run side by side in one process:

    python scripts/bench_closed_loop.py [--scenario table1-tuned] [--t-end 20]
"""

import argparse
import time

from slfm_mujoco.sim.closed_loop import simulate
from slfm_mujoco.sim.plants import make_plant
from slfm_mujoco.sim.scenario import load_scenario


def bare_loop(scenario) -> float:
    sim = scenario.simulation
    plant = make_plant("mujoco", scenario)
    plant.reset(scenario.x0)
    start = time.perf_counter()
    for _ in range(sim.n_control):
        plant.set_torque(0.01)
        plant.step(sim.substeps)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="table1-tuned")
    parser.add_argument("--t-end", type=float, default=20.0)
    parser.add_argument("--controller", default="proposed")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario, {"simulation.t_end": args.t_end})
    sim = scenario.simulation
    bare = bare_loop(scenario)
    result = simulate(scenario, "mujoco", args.controller)
    wall = result.metrics["wall_time_s"]
    print(f"scenario {scenario.name}, controller {args.controller}, {args.t_end:g} s simulated, "
          f"{sim.n_control} control updates x {sim.substeps} physics steps "
          f"(dt = {sim.dt:g} s, control period = {sim.control_period:g} s)")
    print(f"  closed loop : {wall:8.3f} s wall, real-time factor {args.t_end / wall:7.2f}x, "
          f"{1e6 * wall / sim.n_control:7.1f} us per control update, status "
          f"{result.metrics['status']}")
    print(f"  bare MuJoCo : {bare:8.3f} s wall, real-time factor {args.t_end / bare:7.2f}x")
    print(f"  ratio closed loop / bare MuJoCo: {wall / bare:.1f}x")


if __name__ == "__main__":
    main()
