"""The order sweep: what q_filter = q_adapt = q buys, with gains retuned at every order.

For each order q of ``budget.orders`` (q = 1 is the integer design, the same budget) and
each setting of :data:`SETTINGS` the study (``slfm study order-sweep``) runs, as resumable
steps (:mod:`slfm_mujoco.studies.study_steps`): a seeded TPE search of c, β and the
adaptation's Γ and σ (:data:`SPACE`; ``budget.trials`` trials, RMSE [rad] on the nominal
plant, a breach infeasible), warm started from the robust rig gains of ``table1-rig``
(:data:`WARM_START`, the same start at every order and in both settings), then the tuned
file on ``budget.samples`` Monte Carlo plants (K_s, J_l, B_eq each uniform ±20 %, seed
``budget.mc_seed``, the same plants at every order, so the points are paired). Beside it,
**at equal gains**: the warm start's gains themselves at every order on the same plants,
untuned, so that a row differs from another in the order alone (``equal_gains``). Per
order: P(finished) and P(every constraint held) with Wilson intervals, the median RMSE and
median TV(u) [N·m/s] of the finished runs with bootstrap 95 % intervals and their 5-95 %
spread.

Γ and σ are searched because the adaptation's effective rate depends on the order (D^q of
Ŵ_i = Γ_i(...) − σ_i Ŵ_i): a sweep that kept them fixed would tune an order against gains
chosen for another. Each is one value for its four entries (``Gamma[*]``, ``sigma[*]``), as
Table 1 gives them, so the search grows by two dimensions, not eight, at the same budget.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from slfm_mujoco.checks import check_count
from slfm_mujoco.control.proposed import ProposedController
from slfm_mujoco.control.search import SearchDim
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.studies.montecarlo import Study, Vary, held_counts, wilson_interval
from slfm_mujoco.studies.paired import bootstrap_ci
from slfm_mujoco.studies.study_steps import Runner, sample_step, tune_step
from slfm_mujoco.studies.tune import SCENARIO_FILE, TuneSpec

VARY = tuple(Vary(f"plant.{k}", "uniform", 0.8, 1.2) for k in ("k_s", "j_l", "b_eq"))
"""The Monte Carlo plants: K_s, J_l, B_eq each × uniform(0.8, 1.2)."""
SPACE = (
    *(d for d in ProposedController.search_space if not d.name.startswith("q_")),
    SearchDim("Gamma[*]", 3.0, 300.0, log=True),
    SearchDim("sigma[*]", 0.01, 1.0, log=True),
)
"""c, β, Γ and σ (a decade either side of Table 1's Γ = 30.2 and σ = 0.1): the orders are
the sweep's variable, not the tuner's."""
SETTINGS = {
    "rig": ("table1-rig", "mujoco", {"simulation.dt": 5e-4, "proposed.q_chain": "plant"}),
    "fractional": ("table1-fo", "fractional", {}),
}
"""setting -> (scenario, plant, overrides)."""
WARM_START = "table1-rig"
"""The scenario whose proposed c and β start every search (the robust rig gains, §7)."""


def _orders(start: float, stop: float, step: float) -> tuple[float, ...]:
    n = round((stop - start) / step)
    return tuple(round(start + k * step, 10) for k in range(n + 1))


@dataclasses.dataclass(frozen=True)
class Budget:
    """How much the sweep computes; every order gets the same."""

    orders: tuple[float, ...]
    trials: int
    """TPE trials per order and setting."""
    samples: int
    """Monte Carlo plants per order and setting."""
    overrides: tuple[tuple[str, Any], ...] = ()
    """Scenario overrides of every run (the quick budget's short runs)."""
    tuning_seed: int = 0
    mc_seed: int = 77

    def __post_init__(self) -> None:
        check_count("trials", self.trials)
        check_count("samples", self.samples)
        if not self.orders or not all(0 < q <= 1 for q in self.orders):
            raise ValueError(f"orders must be in (0, 1], got {self.orders}")


QUICK_RUN = (("simulation.t_end", 1.0), ("simulation.settle", 0.5))
"""The quick budget's runs: 1 s, settled after 0.5 s [s]."""
BUDGETS = {
    "quick": Budget(orders=(0.75, 1.0), trials=2, samples=3, overrides=QUICK_RUN),
    "full": Budget(orders=_orders(0.5, 1.0, 0.05), trials=50, samples=200),
}


WARM_KEYS = ("c", "beta", "Gamma", "sigma")
"""The searched gains, whose values in :data:`WARM_START` start every search."""


def warm_start() -> dict[str, Any]:
    """The proposed c, β, Γ and σ of :data:`WARM_START` as scenario overrides."""
    gains = load_scenario(WARM_START).raw["proposed"]
    return {f"proposed.{k}": [float(v) for v in gains[k]] for k in WARM_KEYS}


def order_overrides(setting: str, q: float, budget: Budget) -> dict[str, Any]:
    """The scenario overrides of every run at order ``q`` in ``setting`` (warm start's gains)."""
    return {
        **SETTINGS[setting][2],
        **warm_start(),
        **dict(budget.overrides),
        "proposed.q_filter": q,
        "proposed.q_adapt": q,
    }


def tune_spec(setting: str, q: float, budget: Budget) -> TuneSpec:
    """The search of c and β at order ``q`` in ``setting``."""
    scenario, plant, _ = SETTINGS[setting]
    return TuneSpec(
        controller="proposed",
        scenario=scenario,
        trials=budget.trials,
        seed=budget.tuning_seed,
        plant=plant,
        overrides=order_overrides(setting, q, budget),
        space=SPACE,
    )


def _median(values: list[float]) -> dict[str, Any] | None:
    if not values:
        return None
    q05, q50, q95 = (float(v) for v in np.quantile(values, [0.05, 0.5, 0.95]))
    return {"median": q50, "ci95": list(bootstrap_ci(values, np.median)), "q05": q05, "q95": q95}


def order_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """P(finished), P(held) with Wilson's; median RMSE [rad], TV(u) [N·m/s] of the finished."""
    ok = [r for r in rows if r["status"] == "ok"]
    counts = held_counts(rows)
    return {
        **counts,
        "p_finished": counts["finished"] / len(rows),
        "finished_wilson95": list(wilson_interval(counts["finished"], len(rows))),
        "rmse": _median([r["rmse"] for r in ok]),
        "tv_u": _median([r["total_variation_u"] for r in ok]),
    }


def run_order_sweep(budget: Budget, root: Path, runner: Runner) -> dict[str, Any]:
    """Every step of the sweep in ``root``; the tables (see the module docstring)."""
    tables: dict[str, Any] = {}
    for setting, (scenario, plant, _) in SETTINGS.items():
        by_order: dict[str, Any] = {}
        for q in budget.orders:
            tag = f"q{q:.2f}"
            equal = Study(
                scenario=scenario,
                samples=budget.samples,
                seed=budget.mc_seed,
                vary=VARY,
                plant=plant,
                controller="proposed",
                overrides=tuple(order_overrides(setting, q, budget).items()),
            )
            at_equal_gains = order_summary(
                sample_step(equal, root / "equal-gains" / setting / tag, runner)
            )
            where = root / "tunings" / setting / tag
            result = tune_step(tune_spec(setting, q, budget), where, runner)
            entry: dict[str, Any] = {
                "q": q,
                "feasible_trials": sum(r["feasible"] for r in result.trials),
                "equal_gains": at_equal_gains,
            }
            by_order[tag] = entry
            if result.best is None:
                continue
            entry["nominal_rmse"] = result.best["objective"]
            entry["gains"] = result.best["gains"]
            study = Study(
                scenario=str(where / SCENARIO_FILE),
                samples=budget.samples,
                seed=budget.mc_seed,
                vary=VARY,
                plant=plant,
            )
            entry["mc"] = order_summary(
                sample_step(study, root / "samples" / setting / tag, runner)
            )
        tables[setting] = by_order
    return tables


def identity(budget: Budget) -> dict[str, Any]:
    """What a rerun in the same ``--out`` must share (``study.json`` before the tables)."""
    return {
        "study": "order-sweep",
        "budget": {
            "orders": list(budget.orders),
            "trials": {f"q{q:.2f}": budget.trials for q in budget.orders},
            "samples": {f"q{q:.2f}": budget.samples for q in budget.orders},
            "overrides": [list(kv) for kv in budget.overrides],
            "seeds": {"tuning": budget.tuning_seed, "mc": budget.mc_seed},
        },
        "settings": {
            k: {"scenario": s, "plant": p, "overrides": o} for k, (s, p, o) in SETTINGS.items()
        },
        "warm_start": {"scenario": WARM_START, **warm_start()},
        "space": [{"name": d.name, "low": d.low, "high": d.high, "log": d.log} for d in SPACE],
        "vary": {v.key: v.describe() for v in VARY},
    }
