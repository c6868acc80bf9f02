"""Benchmark: a run's figures at the fixed layout with decimated lines, against matplotlib's
constrained layout with every sample drawn (what the figures did before), side by side.

Simulates one 20 s ``table1-tuned`` run on MuJoCo (the compiled loop, under a second),
then builds and saves every figure of :data:`~slfm_mujoco.outputs.figures.RUN_FIGURES`
both ways in one process, each the best of ``--repeat``, and prints seconds a figure and
the ratio:

    python scripts/bench_figures.py [--repeat 3] [--t-end 20]
"""

import argparse
import io
import time
from collections.abc import Callable

import numpy as np
from matplotlib.figure import Figure

from slfm_mujoco.outputs import plotting
from slfm_mujoco.outputs.figures import RUN_FIGURES
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import simulate
from slfm_mujoco.sim.trace import Trace


def best_of(repeat: int, build: Callable[[], Figure]) -> float:
    """Least seconds of building and saving (PNG, 120 dpi) one figure."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        build().savefig(io.BytesIO(), format="png", dpi=120)
        best = min(best, time.perf_counter() - start)
    return best


def as_before(fn: Callable[[Trace], Figure], trace: Trace) -> Figure:
    """``fn(trace)`` with every sample drawn and constrained layout (the old figures)."""
    decimated = plotting.decimated
    plotting.decimated = lambda t, y, bins: (t, y)  # type: ignore[assignment]
    try:
        fig = fn(trace)
    finally:
        plotting.decimated = decimated
    fig.set_layout_engine("constrained")
    return fig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--t-end", type=float, default=20.0)
    args = parser.parse_args()
    scenario = load_scenario("table1-tuned", {"simulation.t_end": args.t_end})
    trace = simulate(scenario, "mujoco", "proposed").trace
    print(f"table1-tuned on mujoco, {len(trace)} samples, best of {args.repeat}")
    print(f"{'figure':<16} {'before [s]':>10} {'now [s]':>9} {'ratio':>6}")
    before, now = [], []
    for stem, (fn, _) in RUN_FIGURES.items():
        before.append(best_of(args.repeat, lambda fn=fn: as_before(fn, trace)))
        now.append(best_of(args.repeat, lambda fn=fn: fn(trace)))
        print(f"{stem:<16} {before[-1]:>10.3f} {now[-1]:>9.3f} {before[-1] / now[-1]:>6.2f}")
    b, n = float(np.mean(before)), float(np.mean(now))
    print(f"{'mean':<16} {b:>10.3f} {n:>9.3f} {b / n:>6.2f}")


if __name__ == "__main__":
    main()
