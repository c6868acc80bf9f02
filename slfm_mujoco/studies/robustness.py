"""The robustness study: each controller's rig tuning on held-out plants under conditions.

``slfm study robustness`` (issue 31, item 2) runs every controller of :data:`STUDIED` on
``table2-rig`` (Table 2's reference on the rig of ``table1-rig``: 5 N·m, encoder, noisy
gauge, observer, 1 kHz, one sample of delay) under each condition of :data:`CONDITIONS`,
``budget.samples`` plants a condition. Each controller the committed fair Table 2 tuned
runs with the gains of its rig tuning (``docs/fair_table2.json``, ``settings.rig``;
:func:`committed_gains`), ``rl`` with its committed policy (trained on ``table1-rig``), and
``mpc``, until a fair Table 2 that tuned it is committed, with the file's weights, not tuned
for this reference: the table says which (``tuned``). Every condition draws the plants and
the rig's noise seed from one seed (``budget.seed``), so sample i is the same plant for
every controller (paired); conditions differ in what they vary, not in the seed.

Per condition and controller (:func:`condition_summary`): P(every constraint held) with
Wilson's 95 % interval, P(finished), the whole-run RMSE and the RMSE after settling with
bootstrap 95 % intervals (over the runs that finished), peak and RMS applied torque.

The delay conditions add one or two samples to the scenario's ``rig.delay`` (1 ms each at
its 1 kHz). The tip disturbance conditions put a torque on the link at its tip (``[disturbance]
tip_torque``, on top of Table 1's d(t)) halfway through the run, in steady tracking: a step
of :data:`TIP_STEP` of the rig's torque limit (the link then holds a static deflection
τ/K_s ≈ 0.06 rad, a sixth of k_c3's mean), and a pulse of :data:`TIP_PULSE` of it lasting
:data:`TIP_PULSE_S` (an impulse of 0.05 N·m·s, a knock on the tip).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from slfm_mujoco.checks import check_count
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.studies.fair_table2 import (
    COMPARED,
    NOISE_VARY,
    committed_record,
    gain_overrides,
    mean_ci,
)
from slfm_mujoco.studies.montecarlo import Study, Vary, held_counts
from slfm_mujoco.studies.study_steps import Runner, sample_step

SCENARIO = "table2-rig"
"""Where every controller runs: the fair Table 2's rig setting."""
STUDIED = COMPARED
"""Every controller of the study, the fair Table 2's, in the table's order."""


def _spread(keys: tuple[str, ...], half: float, centre: float = 1.0) -> tuple[Vary, ...]:
    return tuple(
        Vary(f"plant.{k}", "uniform", centre * (1 - half), centre * (1 + half)) for k in keys
    )


FAIR_KEYS = ("k_s", "j_l", "b_eq")
ALL_KEYS = (*FAIR_KEYS, "j_eq")


@dataclasses.dataclass(frozen=True)
class Condition:
    """One column of the table: what varies per plant and what is set for every plant."""

    description: str
    vary: tuple[Vary, ...]
    scale: tuple[tuple[str, float], ...] = ()
    """(key, factor): the scenario's value times the factor, for every plant."""
    set: tuple[tuple[str, Any], ...] = ()
    """(key, value) for every plant."""
    add: tuple[tuple[str, int], ...] = ()
    """(key, n): the scenario's integer value plus n, for every plant (extra delay)."""
    tip: tuple[str, float, float] | None = None
    """(shape, fraction of the rig's torque limit, duration [s]) of a tip torque that
    starts halfway through the run (``disturbance.tip_*``); None: none."""


FRICTION_LOW = (("plant.friction", 0.05), ("plant.breakaway", 0.1))
"""1 % and 2 % of τ_max = 5 N·m [N·m]."""
FRICTION_HIGH = (("plant.friction", 0.2), ("plant.breakaway", 0.35))
"""4 % and 7 % of τ_max [N·m]: the real rig's fitted F_c and F_s over its drive's 1.5 N·m
(RIG.md "A real rig": 0.03-0.066 and up to 0.11 N·m)."""

TIP_STEP = 0.1
"""The tip step's size over τ_max: 0.5 N·m on the 5 N·m rig."""
TIP_PULSE = 0.5
"""The tip pulse's size over τ_max: 2.5 N·m."""
TIP_PULSE_S = 0.02
"""The tip pulse's length [s]."""

CONDITIONS = {
    "fair": Condition(
        "K_s, J_l, B_eq ±10 % (the fair Table 2's held-out set)", _spread(FAIR_KEYS, 0.1)
    ),
    "spread10": Condition("K_s, J_l, B_eq, J_eq ±10 %", _spread(ALL_KEYS, 0.1)),
    "spread20": Condition("K_s, J_l, B_eq, J_eq ±20 %", _spread(ALL_KEYS, 0.2)),
    "payload1.5": Condition(
        "payload: J_l × 1.5 (±10 %), K_s, B_eq ±10 %",
        (*_spread(("k_s", "b_eq"), 0.1), *_spread(("j_l",), 0.1, 1.5)),
    ),
    "payload2": Condition(
        "payload: J_l × 2 (±10 %), K_s, B_eq ±10 %",
        (*_spread(("k_s", "b_eq"), 0.1), *_spread(("j_l",), 0.1, 2.0)),
    ),
    "friction-low": Condition(
        "hub friction F_c 0.05, F_s 0.1 N·m; K_s, J_l, B_eq ±10 %",
        _spread(FAIR_KEYS, 0.1),
        set=FRICTION_LOW,
    ),
    "friction-high": Condition(
        "hub friction F_c 0.2, F_s 0.35 N·m; K_s, J_l, B_eq ±10 %",
        _spread(FAIR_KEYS, 0.1),
        set=FRICTION_HIGH,
    ),
    "noise3": Condition(
        "gauge noise × 3; K_s, J_l, B_eq ±10 %",
        _spread(FAIR_KEYS, 0.1),
        scale=(("rig.gauge_noise", 3.0),),
    ),
    "tip-step": Condition(
        "tip torque step 0.1 τ_max from half the run; K_s, J_l, B_eq ±10 %",
        _spread(FAIR_KEYS, 0.1),
        tip=("step", TIP_STEP, 0.0),
    ),
    "tip-pulse": Condition(
        "tip torque pulse 0.5 τ_max for 20 ms at half the run; K_s, J_l, B_eq ±10 %",
        _spread(FAIR_KEYS, 0.1),
        tip=("pulse", TIP_PULSE, TIP_PULSE_S),
    ),
    "delay+1": Condition(
        "one extra sample of delay; K_s, J_l, B_eq ±10 %",
        _spread(FAIR_KEYS, 0.1),
        add=(("rig.delay", 1),),
    ),
    "delay+2": Condition(
        "two extra samples of delay; K_s, J_l, B_eq ±10 %",
        _spread(FAIR_KEYS, 0.1),
        add=(("rig.delay", 2),),
    ),
}
"""Condition name → what it varies and sets (every one also draws the noise seed)."""


@dataclasses.dataclass(frozen=True)
class Budget:
    """How much the study computes; every controller and condition gets the same."""

    samples: int
    """Plants per condition and controller."""
    overrides: tuple[tuple[str, Any], ...] = ()
    """Scenario overrides of every run (the quick budget's short runs)."""
    seed: int = 3131

    def __post_init__(self) -> None:
        check_count("samples", self.samples)


QUICK_RUN = (("simulation.t_end", 0.4), ("simulation.settle", 0.2))
"""The quick budget's runs: 0.4 s, settled after 0.2 s [s] (the pipeline, in the tests)."""
BUDGETS = {
    "quick": Budget(samples=2, overrides=QUICK_RUN),
    "full": Budget(samples=1000),
}


def committed_gains(controller: str) -> tuple[tuple[str, Any], ...]:
    """``(controller.key, value)`` overrides of its committed rig tuning; () if it has none.

    None: ``rl`` (its policy is its training), and ``mpc`` until a fair Table 2 that
    tuned it is committed (until then it runs the file's weights).
    """
    entry = committed_record()["tables"]["settings"]["rig"].get(controller)
    return gain_overrides(controller, entry["gains"]) if entry and "gains" in entry else ()


def tuned() -> tuple[str, ...]:
    """The controllers of :data:`STUDIED` that run a committed rig tuning."""
    return tuple(c for c in STUDIED if committed_gains(c))


def _nominal(key: str) -> Any:
    node: Any = load_scenario(SCENARIO, {}).raw
    for part in key.split("."):
        node = node[part]
    return node


def condition_overrides(
    condition: Condition, budget_overrides: tuple[tuple[str, Any], ...] = ()
) -> tuple[tuple[str, Any], ...]:
    """The fixed overrides of ``condition``: its scaled, added and set keys, its tip.

    The tip torque starts at half of the run's t_end (the budget's, if it sets one).
    """
    scaled = tuple((k, float(_nominal(k)) * f) for k, f in condition.scale)
    added = tuple((k, int(_nominal(k)) + n) for k, n in condition.add)
    tip: tuple[tuple[str, Any], ...] = ()
    if condition.tip is not None:
        shape, fraction, duration = condition.tip
        t_end = dict(budget_overrides).get("simulation.t_end", _nominal("simulation.t_end"))
        tip = (
            ("plant.disturbance", True),
            ("disturbance.tip_torque", fraction * float(_nominal("rig.torque_limit"))),
            ("disturbance.tip_shape", shape),
            ("disturbance.tip_start", 0.5 * float(t_end)),
            ("disturbance.tip_duration", duration),
        )
    return (*scaled, *added, *condition.set, *tip)


def study_of(name: str, controller: str, budget: Budget) -> Study:
    """The Monte Carlo set of ``controller`` under condition ``name``."""
    condition = CONDITIONS[name]
    return Study(
        scenario=SCENARIO,
        samples=budget.samples,
        seed=budget.seed,
        vary=(*condition.vary, NOISE_VARY),
        overrides=(
            *budget.overrides,
            *condition_overrides(condition, budget.overrides),
            *committed_gains(controller),
        ),
        controller=controller,
    )


def condition_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """P(held) with Wilson's 95 %, RMSE whole and after settling with bootstrap 95 % [rad].

    Also peak and RMS applied torque [N·m]; over the runs that finished (P(finished) beside).
    """
    ok = [r for r in rows if r["status"] == "ok"]

    def finite(key: str) -> list[float | None]:
        return [float(r[key]) for r in ok if r.get(key) is not None and math.isfinite(r[key])]

    def with_ci(key: str) -> dict[str, Any]:
        return mean_ci(finite(key)) or {"n": 0, "mean": None, "ci95": None}

    counts = held_counts(rows)
    peak = finite("peak_applied_torque")
    return {
        **counts,
        "p_finished": counts["finished"] / counts["samples"],
        "rmse": with_ci("rmse"),
        "rmse_after_settle": with_ci("rmse_after_settle"),
        "peak_applied_torque_mean": with_ci("peak_applied_torque")["mean"],
        "peak_applied_torque_max": max((p for p in peak if p is not None), default=None),
        "rms_applied_torque_mean": with_ci("rms_applied_torque")["mean"],
    }


def run_robustness(budget: Budget, root: Path, runner: Runner) -> dict[str, Any]:
    """Every condition × controller in ``root`` (resumable); the tables of ``study.json``."""
    tables: dict[str, Any] = {}
    for name in CONDITIONS:
        tables[name] = {}
        for controller in STUDIED:
            rows = sample_step(study_of(name, controller, budget), root / name / controller, runner)
            tables[name][controller] = condition_summary(rows)
    return {"conditions": tables}


def identity(budget: Budget) -> dict[str, Any]:
    """What a rerun in the same ``--out`` must share (``study.json`` before the tables)."""
    return {
        "study": "robustness",
        "scenario": SCENARIO,
        "controllers": list(STUDIED),
        "tuned": {c: [list(kv) for kv in committed_gains(c)] for c in tuned()},
        "budget": {
            "samples": budget.samples,
            "seed": budget.seed,
            "overrides": [list(kv) for kv in budget.overrides],
        },
        "conditions": {
            name: {
                "description": c.description,
                "vary": {v.key: v.describe() for v in (*c.vary, NOISE_VARY)},
                "set": [list(kv) for kv in condition_overrides(c, budget.overrides)],
            }
            for name, c in CONDITIONS.items()
        },
    }
