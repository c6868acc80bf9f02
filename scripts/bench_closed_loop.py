"""Benchmark of the engine: every figure a ratio of two runs made side by side here.

1. One run of the scenario (default the 20 s table1-tuned on MuJoCo) against real time and
   against a bare MuJoCo loop (``mj_step`` per control period, constant torque, no
   controller) at the same physics step.
2. A batch of N samples (K_s, J_l, B_eq ±10 %, run in batches of ``--block``) against
   ``mujoco.rollout`` stepping the same N models the same number of steps with no
   controller (one call per ``--chunk`` steps, the same threads): the cost of the feedback.
3. The same study on 1 and on 2 local worker processes.
4. Local workers against a 2-worker ``dask.distributed.LocalCluster`` on this machine.

    python scripts/bench_closed_loop.py [--scenario table1-tuned] [--t-end 20]
        [--samples 1000] [--block 32] [--study-samples 64] [--study-t-end 2]
"""

import argparse
import time

import mujoco
import numpy as np
from mujoco import rollout

from slfm_mujoco.sim.closed_loop import simulate, simulate_batch
from slfm_mujoco.sim.montecarlo import Study, Vary, rows_to_csv, run_study
from slfm_mujoco.sim.plants import make_plant
from slfm_mujoco.sim.scenario import load_scenario

VARY = ("plant.k_s=normal(1,0.1)", "plant.j_l=normal(1,0.1)", "plant.b_eq=normal(1,0.1)")


def bare_loop(scenario) -> float:
    sim = scenario.simulation
    plant = make_plant("mujoco", scenario)
    plant.reset(scenario.x0)
    start = time.perf_counter()
    for _ in range(sim.n_control):
        plant.set_torque(0.01)
        plant.step(sim.substeps)
    return time.perf_counter() - start


def sample_scenarios(name: str, t_end: float, n: int, seed: int = 0) -> list:
    rng = np.random.default_rng(seed)
    base = load_scenario(name, {"simulation.t_end": t_end})
    out = []
    for _ in range(n):
        f = rng.normal(1.0, 0.1, 3)
        out.append(load_scenario(name, {"simulation.t_end": t_end,
                                        "plant.k_s": base.plant.k_s * f[0],
                                        "plant.j_l": base.plant.j_l * f[1],
                                        "plant.b_eq": base.plant.b_eq * f[2]}))
    return out


def bare_rollout(scenarios, nthread: int, chunk: int) -> float:
    """The same models, the same steps, zero torque, no feedback."""
    plants = [make_plant("mujoco", s) for s in scenarios]
    models = [p.model for p in plants]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty((len(plants), mujoco.mj_stateSize(models[0], spec)))
    for b, p in enumerate(plants):
        p.reset(scenarios[b].x0)
        mujoco.mj_getState(p.model, p.data, state[b], spec)
    datas = [mujoco.MjData(models[0]) for _ in range(max(nthread, 1))]
    sim = scenarios[0].simulation
    total = sim.n_control * sim.substeps
    pool = rollout.Rollout(nthread=nthread)
    control = np.zeros((len(plants), chunk, models[0].nu))
    out = np.empty((len(plants), chunk, state.shape[1]))
    start = time.perf_counter()
    done = 0
    while done < total:
        n = min(chunk, total - done)
        pool.rollout(models, datas, state, control[:, :n], nstep=n, skip_checks=True,
                     state=out[:, :n])
        state = out[:, n - 1].copy()
        done += n
    return time.perf_counter() - start


def batch_run(scenarios, controller: str, block: int, nthread: int) -> tuple[float, dict]:
    start = time.perf_counter()
    statuses: dict[str, int] = {}
    for a in range(0, len(scenarios), block):
        for r in simulate_batch(scenarios[a : a + block], "mujoco", controller, record=False,
                                nthread=nthread):
            statuses[r.metrics["status"]] = statuses.get(r.metrics["status"], 0) + 1
    return time.perf_counter() - start, statuses


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="table1-tuned")
    parser.add_argument("--controller", default="proposed")
    parser.add_argument("--t-end", type=float, default=20.0)
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--block", type=int, default=32)
    parser.add_argument("--threads", type=int, default=2, help="rollout threads (part 2)")
    parser.add_argument("--chunk", type=int, default=1000, help="bare rollout steps per call")
    parser.add_argument("--study-samples", type=int, default=64)
    parser.add_argument("--study-t-end", type=float, default=2.0)
    parser.add_argument("--skip", default="", help="parts to skip, e.g. 2,4")
    args = parser.parse_args()
    skip = {int(p) for p in args.skip.split(",") if p}

    scenario = load_scenario(args.scenario, {"simulation.t_end": args.t_end})
    sim = scenario.simulation
    print(f"{scenario.name}, {args.controller}, {args.t_end:g} s: {sim.n_control} updates x "
          f"{sim.substeps} physics steps (dt = {sim.dt:g} s, T_c = {sim.control_period:g} s)")
    if 1 not in skip:
        bare = bare_loop(scenario)
        result = simulate(scenario, "mujoco", args.controller)
        wall = result.metrics["wall_time_s"]
        print(f"1. single run: {args.t_end / wall:.2f}x faster than real time "
              f"({1e6 * wall / sim.n_control:.1f} us per update, {result.metrics['status']}); "
              f"{wall / bare:.2f}x the bare MuJoCo loop ({args.t_end / bare:.2f}x real time)")
    if 2 not in skip:
        scenarios = sample_scenarios(args.scenario, args.t_end, args.samples)
        floor = bare_rollout(scenarios, args.threads, args.chunk)
        wall, statuses = batch_run(scenarios, args.controller, args.block, args.threads)
        print(f"2. batch of {args.samples} (blocks of {args.block}, {args.threads} rollout "
              f"threads): {wall / floor:.2f}x the bare rollout of the same models; "
              f"{args.samples / wall:.2f} samples/s (bare rollout {args.samples / floor:.2f}"
              f"/s); statuses {statuses}")
    study = Study(args.scenario, samples=args.study_samples, seed=1, controller=args.controller,
                  overrides=(("simulation.t_end", args.study_t_end),),
                  vary=tuple(Vary.parse(v) for v in VARY), block=max(1, args.study_samples // 8))
    walls, csvs = {}, {}
    if 3 not in skip or 4 not in skip:
        for workers in (1, 2):
            r = run_study(study, workers=workers)
            walls[workers], csvs[workers] = r.wall, rows_to_csv(r.rows)
        print(f"3. study of {study.size} x {args.study_t_end:g} s: 2 workers take "
              f"{walls[2] / walls[1]:.2f}x the time of 1 ({study.size / walls[1]:.2f} vs "
              f"{study.size / walls[2]:.2f} samples/s); identical samples.csv: "
              f"{csvs[1] == csvs[2]}")
    if 4 not in skip:
        from distributed import Client, LocalCluster

        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            run_study(Study(args.scenario, samples=2, overrides=study.overrides), dask=client)
            r = run_study(study, dask=client)
        print(f"4. the same study on a 2-worker Dask LocalCluster: {r.wall / walls[2]:.2f}x "
              f"the time of 2 local workers; identical samples.csv: "
              f"{rows_to_csv(r.rows) == csvs[1]}")


if __name__ == "__main__":
    main()
