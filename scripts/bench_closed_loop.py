"""Benchmark of the compiled engine: every figure a ratio of two runs made side by side here.

1. The single run (default the 20 s table1-tuned on MuJoCo) against a bare Python loop of
   ``mj_step`` at the same physics step (``set_torque`` and ``step`` per control period, no
   controller), measured before and after it.
2. The rig run (table1-rig: encoder, noisy gauge, observer, delay, 5 N·m limit) likewise.
3. The table1-tuned run on the fractional plant against real time: the first run (its
   reference table D^q y_d, 2 × 40,000 Mittag-Leffler values, included) and a second one
   (the table kept); then the same two in a fresh process with an empty disk cache
   (``SLFM_CACHE_DIR``, the table computed) and in another one after it (the table read
   from the disk cache).
4. A batch of N samples (K_s, J_l, B_eq ±10 %) on ``--threads`` threads against
   ``mujoco.batch.Batch.step`` of the same N models, the same steps, in one call, with no
   controller, on the same threads; samples per second. With ``--repeat N`` the two are
   alternated N times and the best of each compared (a shared machine's load moves both).
5. Compile time: a fresh process with an empty numba cache, then one with the cache.
6. The plug-in path: a controller written in plain Python (a PD law, ``update`` per
   sample) and a built-in controller behind it (``Sequential``), through the Python loop,
   against the same bare loop.
7. The beam: table1-beam on the N-segment beam (``--segments``, default 10) with each of
   ``--beam-controllers`` against a bare Python loop of ``mj_step`` of the same beam model
   at its physics step, the two alternated ``--repeat`` times and the best of each
   compared.
8. The whole command ``slfm montecarlo`` (``--mc-samples`` samples of ``--batch-t-end``
   s, K_s, J_l, B_eq normal(1, 0.1), ``--threads`` workers; imports, pool start, every
   sample's scenario and model, the runs, samples.csv, figures and report.html) against
   ``Batch.step`` of the same models and steps on as many threads, alternated ``--repeat``
   times, best of each; wall time and CPU time (all processes' user + system: on a shared
   machine the CPU ratio moves less than the wall one).
9. The RL policy (``--controller rl``) on table1-rig and table2-tuned: its compiled run
   against the same policy in numpy through the Python loop (``NumpyRlController``, what
   ``rl`` ran as before its kernel) and the bare mj_step loop, alternated ``--repeat``
   times, best of each; the largest difference of the two runs' x relative to max |x|.

    python scripts/bench_closed_loop.py [--t-end 20] [--samples 1000] [--batch-t-end 20]
        [--threads 2] [--repeat 1] [--skip 4,5] [--segments 10] [--mc-samples 200]
        [--beam-controllers proposed,lqr]
"""

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from mujoco import batch as mj_batch

import slfm_mujoco
from slfm_mujoco.control import Controller
from slfm_mujoco.control.base import Sequential
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import (
    make_controller,
    run_loop,
    run_one,
    scenario_disturbance,
    simulate,
    simulate_batch,
)
from slfm_mujoco.sim.plants import make_plant


def bare_loop(scenario) -> float:
    """Wall time of the Python mj_step loop of the scenario's run, no controller [s]."""
    sim = scenario.simulation
    plant = make_plant("mujoco", scenario)
    plant.reset(scenario.x0)
    start = time.perf_counter()
    for _ in range(sim.n_control):
        plant.set_torque(0.01)
        plant.step(sim.substeps)
    return time.perf_counter() - start


def bare_beam(scenario, segments: int) -> float:
    """Wall time of the Python mj_step loop of the beam's run at its physics step [s]."""
    plant = make_plant("beam", scenario, segments)
    plant.reset(scenario.x0)
    substeps = int(round(scenario.simulation.control_period / plant.timestep))
    start = time.perf_counter()
    for _ in range(scenario.simulation.n_control):
        plant.set_torque(0.01)
        plant.step(substeps)
    return time.perf_counter() - start


def beam(t_end: float, segments: int, controllers: list[str], repeat: int) -> None:
    """Part 7: each controller's run and the bare beam loop alternated, best of each."""
    scenario = load_scenario("table1-beam", {"simulation.t_end": t_end})
    short = load_scenario("table1-beam", {"simulation.t_end": 0.01})
    for c in controllers:  # compile and load before timing
        simulate(short, "beam", c, segments)
    bares: list[float] = []
    walls: dict[str, list[float]] = {c: [] for c in controllers}
    status = {}
    for _ in range(repeat):
        bares.append(bare_beam(scenario, segments))
        for c in controllers:  # the loop's wall time, as part 1 (the plant's build apart)
            result = simulate(scenario, "beam", c, segments)
            walls[c].append(result.metrics["wall_time_s"])
            status[c] = result.metrics["status"]
    bare = min(bares)
    for c in controllers:
        wall = min(walls[c])
        print(
            f"table1-beam on the {segments}-segment beam, {c}, {t_end:g} s: {wall:.2f} s, "
            f"{wall / bare:.2f}x the bare mj_step loop of the beam ({bare:.2f} s), best of "
            f"{repeat} (runs {', '.join(f'{w:.2f}' for w in walls[c])} s; bare "
            f"{', '.join(f'{b:.2f}' for b in bares)} s); {status[c]}"
        )


def single(name: str, t_end: float) -> None:
    """Parts 1 and 2: the run between two bare loops."""
    scenario = load_scenario(name, {"simulation.t_end": t_end})
    simulate(load_scenario(name, {"simulation.t_end": 0.01}), "mujoco", "proposed")  # load
    before = bare_loop(scenario)
    result = simulate(scenario, "mujoco", "proposed")
    after = bare_loop(scenario)
    wall, bare = result.metrics["wall_time_s"], min(before, after)
    sim = scenario.simulation
    print(
        f"{name} on mujoco, {t_end:g} s ({sim.n_control} updates x {sim.substeps} steps of "
        f"{sim.dt:g} s): {wall:.3f} s, {wall / bare:.2f}x the bare mj_step loop "
        f"({before:.3f} s before, {after:.3f} s after); {t_end / wall:.1f}x real time; "
        f"{result.metrics['status']}"
    )


def fractional(t_end: float) -> None:
    """Part 3."""
    scenario = load_scenario("table1-tuned", {"simulation.t_end": t_end})
    with tempfile.TemporaryDirectory() as cache:  # the table computed, not read
        saved = os.environ.get("SLFM_CACHE_DIR")
        os.environ["SLFM_CACHE_DIR"] = cache
        try:
            first = simulate(scenario, "fractional", "proposed").metrics["wall_time_s"]
            second = simulate(scenario, "fractional", "proposed").metrics["wall_time_s"]
        finally:
            if saved is None:
                del os.environ["SLFM_CACHE_DIR"]
            else:
                os.environ["SLFM_CACHE_DIR"] = saved
    print(
        f"table1-tuned on the fractional plant, {t_end:g} s: first run {first:.3f} s "
        f"({t_end / first:.0f}x real time, its D^q y_d table computed), second "
        f"{second:.3f} s ({t_end / second:.0f}x real time, the table kept)"
    )
    fractional_processes(t_end)


FRACTIONAL_RUNS = """
import sys
from slfm_mujoco.sim.closed_loop import simulate
from slfm_mujoco.scenario.scenario import load_scenario
s = load_scenario("table1-tuned", {"simulation.t_end": float(sys.argv[1])})
print(*(simulate(s, "fractional", "proposed").metrics["wall_time_s"] for _ in range(2)))
"""


def fractional_processes(t_end: float) -> None:
    """Part 3, across processes: an empty disk cache, then the table read from it."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "SLFM_CACHE_DIR": cache}
        for label in ("a fresh process, empty disk cache", "a fresh process, table on disk"):
            out = subprocess.run(
                [sys.executable, "-c", FRACTIONAL_RUNS, str(t_end)],
                env=env,
                check=True,
                capture_output=True,
                text=True,
            ).stdout.split()
            first, second = map(float, out)
            print(
                f"  {label}: first run {first:.3f} s ({t_end / first:.0f}x real time), "
                f"second {second:.3f} s ({t_end / second:.0f}x real time)"
            )


MONTECARLO = (
    "import sys; from slfm_mujoco.cli import entry; sys.argv[0] = 'slfm'; sys.exit(entry())"
)
MC_VARY = ("plant.k_s=normal(1,0.1)", "plant.j_l=normal(1,0.1)", "plant.b_eq=normal(1,0.1)")


def montecarlo_command(t_end: float, n: int, threads: int, repeat: int) -> None:
    """Part 8: the whole ``slfm montecarlo`` command and Batch.step of its samples."""
    from slfm_mujoco.studies.montecarlo import (
        Study,
        Vary,
        nominal_values,
        sample_scenario,
        sample_seed,
        sample_values,
    )

    study = Study(
        "table1-tuned",
        n,
        vary=tuple(map(Vary.parse, MC_VARY)),
        overrides=(("simulation.t_end", t_end),),
    )
    nominal = nominal_values(study)
    scenarios = [
        sample_scenario(study, sample_values(study, nominal, i, sample_seed(study, i)))
        for i in range(n)
    ]
    args = ["--samples", str(n), "--set", f"simulation.t_end={t_end:g}", "--quiet"]
    args += [f"--vary={v}" for v in MC_VARY] + ["--workers", str(threads)]
    walls, cpus, floor_walls, floor_cpus = [], [], [], []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as out:
            before = os.times()
            start = time.perf_counter()
            subprocess.run(
                [sys.executable, "-c", MONTECARLO, "montecarlo", *args, "--out", out],
                check=True,
                capture_output=True,
            )
            walls.append(time.perf_counter() - start)
            after = os.times()
            cpus.append(
                after.children_user
                + after.children_system
                - before.children_user
                - before.children_system
            )
        cpu = time.process_time()
        floor_walls.append(bare_batch(scenarios, threads))
        floor_cpus.append(time.process_time() - cpu)  # the models' build included: small
    wall, floor, cpu, floor_cpu = min(walls), min(floor_walls), min(cpus), min(floor_cpus)
    print(
        f"slfm montecarlo, {n} samples of {t_end:g} s, {threads} workers, best of {repeat}: "
        f"{wall:.2f} s wall, {wall / floor:.2f}x Batch.step of the same models and steps "
        f"({floor:.2f} s); CPU {cpu:.1f} s, {cpu / floor_cpu:.2f}x Batch.step's "
        f"({floor_cpu:.1f} s) (commands {', '.join(f'{w:.2f}' for w in walls)} s; "
        f"Batch.step {', '.join(f'{f:.2f}' for f in floor_walls)} s)"
    )


def samples(t_end: float, n: int, seed: int = 0) -> list:
    """N scenarios of table1-tuned with K_s, J_l, B_eq drawn ±10 %."""
    rng = np.random.default_rng(seed)
    base = load_scenario("table1-tuned", {"simulation.t_end": t_end})
    out = []
    for _ in range(n):
        f = rng.normal(1.0, 0.1, 3)
        out.append(
            load_scenario(
                "table1-tuned",
                {
                    "simulation.t_end": t_end,
                    "plant.k_s": base.plant.k_s * f[0],
                    "plant.j_l": base.plant.j_l * f[1],
                    "plant.b_eq": base.plant.b_eq * f[2],
                },
            )
        )
    return out


def bare_batch(scenarios, threads: int) -> float:
    """Wall time of one ``Batch.step`` of every model over the run's steps [s]."""
    plants = [make_plant("mujoco", s) for s in scenarios]
    sim = scenarios[0].simulation
    b = mj_batch.Batch(plants[0].model, len(plants), nthread=threads)
    b.set_models([p.model for p in plants])
    qpos, qvel = b.bind("qpos"), b.bind("qvel")
    for i, (p, s) in enumerate(zip(plants, scenarios, strict=True)):
        p.reset(s.x0)
        qpos[i], qvel[i] = p.data.qpos, p.data.qvel
    b.forward()
    start = time.perf_counter()
    b.step(nstep=sim.n_control * sim.substeps)
    return time.perf_counter() - start


def batch(t_end: float, n: int, threads: int, repeat: int) -> None:
    """Part 4: batch and Batch.step alternated ``repeat`` times, the best of each compared."""
    scenarios = samples(t_end, n)
    floors, walls = [], []
    for _ in range(repeat):
        floors.append(bare_batch(scenarios, threads))
        start = time.perf_counter()
        results = simulate_batch(scenarios, "mujoco", "proposed", record=False, nthread=threads)
        walls.append(time.perf_counter() - start)
    wall, floor = min(walls), min(floors)
    ok = sum(r.metrics["status"] == "ok" for r in results)
    print(
        f"batch of {n} x table1-tuned, {t_end:g} s each, {threads} threads, best of "
        f"{repeat}: {wall:.2f} s, {wall / floor:.2f}x Batch.step of the same models and "
        f"steps ({floor:.2f} s); {n / wall:.1f} samples/s (Batch.step {n / floor:.1f}/s); "
        f"{ok} of {n} ok (runs {', '.join(f'{w:.2f}' for w in walls)} s; Batch.step "
        f"{', '.join(f'{f:.2f}' for f in floors)} s)"
    )


RUNS = """
import time
from slfm_mujoco.sim.closed_loop import simulate
from slfm_mujoco.scenario.scenario import load_scenario
def runs():
    t = time.perf_counter()
    for name, plant in (("table1-tuned", "mujoco"), ("table1-rig", "mujoco"),
                        ("table1-tuned", "fractional")):
        for c in ("proposed", "dsc", "smc", "lqr"):
            simulate(load_scenario(name, {"simulation.t_end": 0.01}), plant, c)
    return time.perf_counter() - t
print(runs(), runs())
"""


def compile_times() -> None:
    """Part 5: 12 short runs (every built-in controller), cold and from the cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        passes = [
            [
                float(v)
                for v in subprocess.run(
                    [sys.executable, "-c", RUNS],
                    env=env,
                    check=True,
                    capture_output=True,
                    text=True,
                ).stdout.split()
            ]
            for _ in range(2)
        ]
    (cold, warm), (cached, again) = passes
    print(
        f"12 short runs, first in a fresh process: {cold:.1f} s with an empty numba cache "
        f"(compiling; {cold - warm:.1f} s more than the same runs again), {cached:.1f} s "
        f"from the cache ({cached - again:.1f} s more than again: what a cached start adds)"
    )


class Pd(Controller):
    """u = kp (y_d − θ) + kd (ẏ_d − θ̇): a plug-in controller in plain Python."""

    name = "pd"

    @dataclasses.dataclass(frozen=True)
    class gains_type:  # noqa: N801 - the Controller interface's name
        kp: float = 5.0
        kd: float = 1.0

    def reset(self, t0, x0):
        self.signals = {}

    def update(self, t, x):
        yd, rate = (float(self.task.reference.value(t, k)) for k in (0, 1))
        return self.gains.kp * (yd - x[0] + x[2]) + self.gains.kd * (rate - x[1] + x[3])


def plug_in(t_end: float) -> None:
    """Part 6."""
    scenario = load_scenario("table1-tuned", {"simulation.t_end": t_end})
    sim = scenario.simulation
    bare = bare_loop(scenario)
    for label, ctrl in (
        ("a plain-Python PD plug-in", Sequential([Pd(scenario.task())])),
        ("proposed behind the plug-in path", Sequential([make_controller("proposed", scenario)])),
    ):
        rec = run_loop(
            [make_plant("mujoco", scenario)],
            ctrl,
            np.array([scenario.x0]),
            sim.n_control,
            sim.control_period,
            scenario_disturbance(scenario, sim.n_control),
            rig=scenario.rig,
        )
        print(
            f"{label}, table1-tuned on mujoco, {t_end:g} s: {rec.wall:.2f} s, "
            f"{rec.wall / bare:.1f}x the bare mj_step loop "
            f"({1e6 * (rec.wall - bare) / sim.n_control:.0f} µs per update above it)"
        )


def rl_policy(t_end: float, repeat: int) -> None:
    """Part 9: the rl policy compiled, in numpy through the Python loop, the bare loop."""
    from slfm_mujoco.control.rl import NumpyRlController

    for name in ("table1-rig", "table2-tuned"):
        scenario = load_scenario(name, {"simulation.t_end": t_end})
        sim = scenario.simulation
        simulate(load_scenario(name, {"simulation.t_end": 0.01}), "mujoco", "rl")  # load
        walls: dict[str, list[float]] = {"compiled": [], "numpy": [], "bare": []}
        for _ in range(repeat):
            compiled = simulate(scenario, "mujoco", "rl")
            walls["compiled"].append(compiled.metrics["wall_time_s"])
            ctrl = NumpyRlController(scenario.task(), scenario.controllers.get("rl"))
            body, d = make_plant("mujoco", scenario), scenario_disturbance(scenario, sim.n_control)
            numpy = run_one(
                body, ctrl, scenario.x0, sim.n_control, sim.control_period, d, None, scenario.rig
            )
            walls["numpy"].append(numpy.wall)
            walls["bare"].append(bare_loop(scenario))
        best = {k: min(v) for k, v in walls.items()}
        x = compiled.trace.x
        diff = np.max(np.abs(x - numpy.x)) / np.max(np.abs(x))
        print(
            f"rl on {name}, mujoco, {t_end:g} s, best of {repeat}: compiled "
            f"{best['compiled']:.2f} s, numpy in the Python loop {best['numpy']:.2f} s "
            f"({best['numpy'] / best['compiled']:.1f}x), bare mj_step loop {best['bare']:.2f} s "
            f"(runs: compiled {', '.join(f'{w:.2f}' for w in walls['compiled'])}; numpy "
            f"{', '.join(f'{w:.2f}' for w in walls['numpy'])}); max |Δx|/max |x| = {diff:.1e}; "
            f"{compiled.metrics['status']}, {numpy.status}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-end", type=float, default=20.0)
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--batch-t-end", type=float, default=20.0)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="part 4: alternate batch and Batch.step this many times",
    )
    parser.add_argument("--skip", default="", help="parts to skip, e.g. 4,5")
    parser.add_argument("--segments", type=int, default=10, help="part 7: beam segments N")
    parser.add_argument("--mc-samples", type=int, default=200, help="part 8: samples")
    parser.add_argument(
        "--beam-controllers", default="proposed,lqr", help="part 7: controllers, comma-separated"
    )
    args = parser.parse_args()
    skip = {int(p) for p in args.skip.split(",") if p}
    # from a git worktree, set PYTHONPATH to it: an editable install may import another tree
    print(f"slfm_mujoco from {os.path.dirname(slfm_mujoco.__file__)}")
    if 1 not in skip:
        single("table1-tuned", args.t_end)
    if 2 not in skip:
        single("table1-rig", args.t_end)
    if 3 not in skip:
        fractional(args.t_end)
    if 4 not in skip:
        batch(args.batch_t_end, args.samples, args.threads, args.repeat)
    if 5 not in skip:
        compile_times()
    if 6 not in skip:
        plug_in(args.t_end)
    if 7 not in skip:
        beam(args.t_end, args.segments, args.beam_controllers.split(","), args.repeat)
    if 8 not in skip:
        montecarlo_command(args.batch_t_end, args.mc_samples, args.threads, args.repeat)
    if 9 not in skip:
        rl_policy(args.t_end, args.repeat)


if __name__ == "__main__":
    main()
