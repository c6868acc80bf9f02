"""The margins study: how much extra delay and command gain each controller's tuning takes.

``slfm study margins`` (issue 31, item 3) runs every controller of
:data:`~slfm_mujoco.studies.robustness.STUDIED` on the nominal ``table2-rig`` plant with
the gains of the robustness study (the committed rig tuning of the fair Table 2 for
proposed, DSC, SMC and LQR; MPC's file weights and RL's committed policy) and finds, by
bisection, with every constraint held (``constraints_satisfied``: status ok, no barrier
breach, |x_i| < k_ci(t) of the true state throughout):

- the largest extra delay e [samples] added to the scenario's ``rig.delay`` (an integer
  search on [0, ``budget.max_extra_delay``]);
- the largest and the smallest factor k on the command (``rig.command_gain``), geometric
  bisection on [1, ``budget.gain_high``] and [``budget.gain_low``, 1] until the bracket's
  ratio is at most 1 + ``budget.gain_tolerance``.

Bisection takes "held" to be monotone in e and in k on each side of 1 (one change from
held to not); every run it made is in the table (``runs``), so a reader can see the
evidence. A controller that does not hold its constraints at e = 0, k = 1 has no margins.

For LQR also the margins of its linearization (:func:`lqr_linear_margins`): the discrete
loop of MPC's delayed model of the rig (``mpc.delayed_model``, the held inputs as states)
with LQR's state feedback u = −k K x on the exact state; the range of k and the delays for
which the closed loop's spectral radius is below 1. For a loop that stays in its linear
range, constraints held implies stable, not the reverse, so the simulated margins should
lie inside the linear ones; ``inside_linear`` says where they do. A loop held only by
the actuator's limit (a saturated limit cycle inside the bounds) need not: the
linearization says nothing about it.

Each run's verdict is kept in ``DIR/margins/CONTROLLER.json`` as it ends, so a rerun with
the same ``--out`` makes no run twice.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from slfm_mujoco.checks import check_count, check_positive
from slfm_mujoco.plant.rig import MAX_COMMAND_GAIN, MAX_DELAY
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.trace import write_json
from slfm_mujoco.studies.robustness import SCENARIO, STUDIED, committed_gains, tuned
from slfm_mujoco.studies.study_steps import Runner

LINEAR_DELAY_SEARCH = 200
"""Longest extra delay [samples] the linear analysis tries (beyond the rig's MAX_DELAY)."""
LINEAR_GAIN_RANGE = (1e-4, 1e4)
"""Gain factors between which the linear analysis looks for the stability bounds."""


@dataclasses.dataclass(frozen=True)
class Budget:
    """How long each run is, how far and how finely the margins are searched."""

    overrides: tuple[tuple[str, Any], ...] = ()
    """Scenario overrides of every run (the quick budget's short runs)."""
    max_extra_delay: int = MAX_DELAY - 1
    """Largest extra delay tried [samples] (the scenario's 1 plus this ≤ MAX_DELAY)."""
    gain_low: float = 0.05
    """Lower end of the bracket of the smallest gain factor."""
    gain_high: float = 20.0
    """Upper end of the bracket of the largest gain factor (≤ ``MAX_COMMAND_GAIN``)."""
    gain_tolerance: float = 0.01
    """Bisection stops when the bracket's ratio is ≤ 1 + this (1 %)."""
    controllers: tuple[str, ...] = STUDIED

    def __post_init__(self) -> None:
        check_count("max_extra_delay", self.max_extra_delay, 0, MAX_DELAY)
        check_positive("gain_low", self.gain_low)
        check_positive("gain_tolerance", self.gain_tolerance)
        if not self.gain_low < 1.0 < self.gain_high <= MAX_COMMAND_GAIN:
            raise ValueError(f"need gain_low < 1 < gain_high ≤ {MAX_COMMAND_GAIN}")


QUICK_RUN = (("simulation.t_end", 0.4), ("simulation.settle", 0.2))
"""The quick budget's runs: 0.4 s, settled after 0.2 s [s] (the pipeline, in the tests)."""
BUDGETS = {
    "quick": Budget(
        overrides=QUICK_RUN,
        max_extra_delay=2,
        gain_low=0.5,
        gain_high=2.0,
        gain_tolerance=1.0,
        controllers=("lqr",),
    ),
    "full": Budget(),
}
"""quick: LQR alone, short runs, a coarse bracket (the pipeline in seconds, a default
test); full: every controller, 20 s runs, to 1 % in the gain."""


def run_overrides(controller: str, budget: Budget, extra: int, gain: float) -> dict[str, Any]:
    """The scenario overrides of one run: the budget's, the controller's gains, e and k."""
    base = int(load_scenario(SCENARIO, {}).rig.delay)
    return {
        **dict(budget.overrides),
        **dict(committed_gains(controller)),
        "rig.delay": base + extra,
        "rig.command_gain": gain,
    }


def held(controller: str, budget: Budget, extra: int, gain: float) -> dict[str, Any]:
    """One run's verdict: status, whether every constraint held, RMSE [rad], peak torque.

    The controller is built on the nominal scenario (e = 0, k = 1) and run on the rig with
    e and k: neither is in its model (MPC, the one that models the rig's delay, models
    the scenario's). The observer is the rig's: it is fed with the input the actuator
    applies, the one leaving the delay line, so the estimator sees the extra delay.
    """
    from slfm_mujoco.sim.closed_loop import make_controller, simulate

    nominal = load_scenario(SCENARIO, run_overrides(controller, budget, 0, 1.0))
    scenario = load_scenario(SCENARIO, run_overrides(controller, budget, extra, gain))
    ctrl = make_controller(controller, nominal, "mujoco")
    m = simulate(scenario, "mujoco", ctrl).metrics
    return {
        "extra_delay": extra,
        "gain": gain,
        "status": m["status"],
        "held": bool(m["constraints_satisfied"]),
        "rmse": m["rmse"] if m["status"] == "ok" else None,
        "peak_applied_torque": m.get("peak_applied_torque"),
        "saturation_fraction": m.get("saturation_fraction"),
    }


class Runs:
    """The verdicts of one controller's runs, kept in ``path`` as each one ends."""

    def __init__(self, path: Path, run: Callable[[int, float], dict[str, Any]]) -> None:
        self.path, self.run = path, run
        self.done: dict[str, dict[str, Any]] = json.loads(path.read_text()) if path.exists() else {}

    def __call__(self, extra: int, gain: float) -> bool:
        """Whether every constraint held at extra delay ``extra`` and factor ``gain``."""
        key = f"{extra}:{gain!r}"
        if key not in self.done:
            self.done[key] = self.run(extra, gain)
            write_json(self.path, self.done)
        return bool(self.done[key]["held"])

    def table(self) -> list[dict[str, Any]]:
        """Every run, ordered by extra delay, then gain."""
        return sorted(self.done.values(), key=lambda r: (r["extra_delay"], r["gain"]))


def largest_held_delay(holds: Callable[[int], bool], top: int) -> dict[str, Any]:
    """The largest e in [0, top] that holds (e = 0 holds), by integer bisection.

    ``at_limit``: e = top held too (the margin is at least ``top``).
    """
    if holds(top):
        return {"extra_delay": top, "first_failed": None, "at_limit": True}
    lo, hi = 0, top  # lo holds, hi does not
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if holds(mid) else (lo, mid)
    return {"extra_delay": lo, "first_failed": hi, "at_limit": False}


def gain_bound(holds: Callable[[float], bool], end: float, ratio: float) -> dict[str, Any]:
    """The gain factor bound between 1 (holds) and ``end``, by geometric bisection.

    Returns ``held`` (the factor nearest ``end`` known to hold), ``failed`` (the nearest to
    1 known not to, None when ``end`` holds: the bound is beyond the bracket).
    """
    if holds(end):
        return {"held": end, "failed": None, "at_limit": True}
    good, bad = 1.0, end
    while max(good, bad) / min(good, bad) > ratio:
        mid = math.sqrt(good * bad)
        good, bad = (mid, bad) if holds(mid) else (good, mid)
    return {"held": good, "failed": bad, "at_limit": False}


def controller_margins(runs: Runs, budget: Budget) -> dict[str, Any]:
    """The delay and gain margins of one controller (module docstring)."""
    nominal = runs(0, 1.0)
    out: dict[str, Any] = {"nominal_held": nominal}
    if nominal:
        ratio = 1.0 + budget.gain_tolerance
        out["delay"] = largest_held_delay(lambda e: runs(e, 1.0), budget.max_extra_delay)
        out["gain_high"] = gain_bound(lambda k: runs(0, k), budget.gain_high, ratio)
        out["gain_low"] = gain_bound(lambda k: runs(0, k), budget.gain_low, ratio)
    out["runs"] = runs.table()
    return out


def closed_loop_radius(ad: np.ndarray, bd: np.ndarray, k_gain: np.ndarray, k: float) -> float:
    """Spectral radius of w⁺ = (A_d − k B_d [K, 0 … 0]) w: the delayed loop of u = −k K x."""
    feedback = np.zeros(ad.shape[0])
    feedback[:4] = k_gain
    return float(np.max(np.abs(np.linalg.eigvals(ad - k * np.outer(bd, feedback)))))


def _stability_edge(stable: Callable[[float], bool], inside: float, outside: float) -> float:
    """The factor between ``inside`` (stable) and ``outside`` (not) to 1e-6, geometric."""
    while max(inside, outside) / min(inside, outside) > 1 + 1e-6:
        mid = math.sqrt(inside * outside)
        inside, outside = (mid, outside) if stable(mid) else (inside, mid)
    return inside


def stable_gains(stable: Callable[[float], bool]) -> list[float] | None:
    """[k_low, k_high], the stable interval of gain factors nearest 1 (None: none).

    Found on a log grid over :data:`LINEAR_GAIN_RANGE` (20 points a decade), its ends then
    refined by bisection to 1e-6; an end at the range's edge is reported as the edge.
    """
    lo_end, hi_end = LINEAR_GAIN_RANGE
    grid = np.geomspace(lo_end, hi_end, 20 * round(math.log10(hi_end / lo_end)) + 1)
    ok = [k for k in grid if stable(float(k))]
    if not ok:
        return None
    centre = 1.0 if stable(1.0) else float(min(ok, key=lambda k: abs(math.log(k))))
    below = [k for k in grid if k < centre and not stable(float(k))]
    above = [k for k in grid if k > centre and not stable(float(k))]
    low = _stability_edge(stable, centre, float(max(below))) if below else lo_end
    high = _stability_edge(stable, centre, float(min(above))) if above else hi_end
    return [low, high]


def lqr_linear_margins(budget: Budget) -> dict[str, Any]:
    """LQR's margins from its linearization on the rig (module docstring).

    The plant is the scenario's ``[plant]`` with the rig's link damping (what MuJoCo
    simulates, linearized), the gain K the one LQR computes from its ``[model]``. Returns
    the spectral radius at the scenario's delay and k = 1, the stable gain interval there,
    the radius at k = 1 for every total delay 0 … MAX_DELAY, and the largest stable one.
    """
    from slfm_mujoco.control.lqr import LqrController
    from slfm_mujoco.control.mpc import delayed_model
    from slfm_mujoco.sim.closed_loop import make_controller

    scenario = load_scenario(SCENARIO, run_overrides("lqr", budget, 0, 1.0))
    rig, period = scenario.rig, scenario.simulation.control_period
    ts = rig.sample_period(scenario.simulation.dt, period)
    lqr = make_controller("lqr", scenario, "mujoco")
    assert isinstance(lqr, LqrController)
    k_gain = np.array(lqr.K, dtype=np.float64)  # (4,)

    def model(delay: int) -> tuple[np.ndarray, np.ndarray]:
        return delayed_model(scenario.plant, rig, period, delay * ts)

    ad, bd = model(rig.delay)
    radius = {d: closed_loop_radius(*model(d), k_gain, 1.0) for d in range(MAX_DELAY + 1)}
    stable_delays = [d for d, r in radius.items() if r < 1.0]
    return {
        "K": k_gain.tolist(),
        "radius_nominal": radius[rig.delay],
        "stable_nominal": radius[rig.delay] < 1.0,
        "stable_gains": stable_gains(lambda k: closed_loop_radius(ad, bd, k_gain, k) < 1.0),
        "radius_by_delay": [radius[d] for d in range(MAX_DELAY + 1)],
        "largest_stable_delay": max(stable_delays) if stable_delays else None,
        "largest_stable_extra_delay": (
            max(stable_delays) - rig.delay
            if stable_delays and max(stable_delays) >= rig.delay
            else None
        ),
    }


def agreement(simulated: dict[str, Any], linear: dict[str, Any]) -> dict[str, bool]:
    """Which simulated margins (constraints held) lie inside the linear ones (stable).

    ``nominal``: held at e = 0, k = 1 and stable there (False: held, yet the linearized
    loop is unstable: the actuator's limit bounds what the linear loop would grow).
    """
    if not simulated["nominal_held"]:
        return {}
    gains, extra = linear["stable_gains"], linear["largest_stable_extra_delay"]
    return {
        "nominal": bool(linear["stable_nominal"]),
        "delay": extra is not None and simulated["delay"]["extra_delay"] <= extra,
        "gain_high": gains is not None and simulated["gain_high"]["held"] <= gains[1],
        "gain_low": gains is not None and simulated["gain_low"]["held"] >= gains[0],
    }


def margins_of(controller: str, budget: Budget, path: Path) -> dict[str, Any]:
    """One controller's margins, its runs kept in ``path`` (a worker's task)."""
    runs = Runs(path, lambda extra, gain: held(controller, budget, extra, gain))
    return controller_margins(runs, budget)


def run_margins(budget: Budget, root: Path, runner: Runner) -> dict[str, Any]:
    """Every controller's margins in ``root`` (each run kept as it ends); the tables.

    The controllers run in parallel, one a worker (``runner.workers``, default the cores);
    each one's bisections are sequential.
    """
    from slfm_mujoco.studies.montecarlo import default_workers
    from slfm_mujoco.workers import process_pool

    where = root / "margins"
    where.mkdir(parents=True, exist_ok=True)
    names = budget.controllers
    workers = min(runner.workers or default_workers(), len(names))
    tables: dict[str, Any] = {}
    if workers <= 1:
        for name in names:
            if runner.on_step is not None:
                runner.on_step(f"margins {name}")
            tables[name] = margins_of(name, budget, where / f"{name}.json")
    else:
        with process_pool(workers) as pool:
            futures = {
                name: pool.submit(margins_of, name, budget, where / f"{name}.json")
                for name in names
            }
            for name in names:
                tables[name] = futures[name].result()
                if runner.on_step is not None:
                    runner.on_step(f"margins {name}")
    tables = {name: tables[name] for name in names}
    if "lqr" in names:
        linear = lqr_linear_margins(budget)
        tables["lqr"]["linear"] = linear
        tables["lqr"]["inside_linear"] = agreement(tables["lqr"], linear)
    return {"controllers": tables}


def identity(budget: Budget) -> dict[str, Any]:
    """What a rerun in the same ``--out`` must share (``study.json`` before the tables)."""
    return {
        "study": "margins",
        "scenario": SCENARIO,
        "controllers": list(budget.controllers),
        "tuned": {c: [list(kv) for kv in committed_gains(c)] for c in tuned()},
        "base_delay": int(load_scenario(SCENARIO, {}).rig.delay),
        "budget": {
            "overrides": [list(kv) for kv in budget.overrides],
            "max_extra_delay": budget.max_extra_delay,
            "gain_bracket": [budget.gain_low, budget.gain_high],
            "gain_tolerance": budget.gain_tolerance,
        },
    }
