"""Ranking uncertainty: the fair Table 2's rig tuning repeated with other tuning seeds.

``slfm study tuning-seeds`` (issue 31, item 4). The committed fair Table 2 tunes each
controller once (TPE seed 0); its paired p-values treat that tuning as fixed. This study
repeats the rig setting's search (:func:`~slfm_mujoco.studies.fair_table2.tune_spec`: the
same trials, goals as limits, worst RMSE over the same noise seeds) for every seed of
``budget.seeds`` and runs each tuned file on the first ``budget.heldout`` plants of the fair
Table 2's held-out set (its seed; the noise seed drawn too), the same plants for every
controller and seed. Seed 0 of a controller the committed fair Table 2 tuned at this budget
(``docs/fair_table2.json``, :func:`~slfm_mujoco.studies.fair_table2.same_search`) is its
committed tuning: its gains are rerun, not retuned; a controller the committed table did
not tune (MPC, until a fair Table 2 with it is committed) is tuned at seed 0 here like at
the others.

Tables (:func:`run_tuning_seeds`): per seed and controller the feasible trials, the
objective, the gains, the held-out whole-run RMSE and RMSE after settling (t ≥ 2 s) with
bootstrap 95 % and P(every constraint held); per seed the ranking on each; and per pair of
controllers and metric, the paired difference in every seed and whether one is better in
every seed (its 95 % interval on one side of 0 each time: the ordering *survives*).
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path
from typing import Any

from slfm_mujoco.checks import check_count
from slfm_mujoco.studies import fair_table2
from slfm_mujoco.studies.fair_table2 import (
    QUICK_RUN,
    SETTINGS,
    committed_record,
    gain_overrides,
    heldout_study,
    mean_ci,
)
from slfm_mujoco.studies.montecarlo import held_counts
from slfm_mujoco.studies.paired import paired_difference
from slfm_mujoco.studies.study_steps import Runner, sample_step, tune_step
from slfm_mujoco.studies.tune import SCENARIO_FILE

SETTING = "rig"
"""The fair Table 2's setting whose search is repeated."""
CONTROLLERS = fair_table2.SEARCHED
"""The tuned designs; RL's seed is its training's (``slfm train-rl --seed``), not a tuning."""
METRICS = ("rmse", "rmse_after_settle")
"""What the rankings are on: the whole run, and after settling (t ≥ 2 s) [rad]."""


@dataclasses.dataclass(frozen=True)
class Budget:
    """Seeds, and per seed the fair Table 2's rig budget."""

    seeds: tuple[int, ...]
    trials: int
    heldout: int
    noise_seeds: int
    overrides: tuple[tuple[str, Any], ...] = ()
    """Scenario overrides of every run (the quick budget's short runs)."""

    def __post_init__(self) -> None:
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct and at least one, got {self.seeds}")
        check_count("trials", self.trials)
        check_count("heldout", self.heldout)
        check_count("noise_seeds", self.noise_seeds)

    def fair(self, seed: int) -> fair_table2.Budget:
        """The fair Table 2 budget of one tuning seed (its noise and held-out seeds)."""
        return fair_table2.Budget(
            self.trials, self.heldout, self.noise_seeds, self.overrides, tuning_seed=seed
        )


BUDGETS = {
    "quick": Budget(seeds=(0, 1), trials=2, heldout=3, noise_seeds=2, overrides=QUICK_RUN),
    "full": Budget(seeds=(0, 1, 2, 3), trials=200, heldout=1000, noise_seeds=3),
}
"""full: the fair Table 2's rig budget (200 trials, 3 noise seeds, its 1000 held-out
plants) for seeds 1-3 beside the committed seed 0."""


def _committed(controller: str, seed: int, budget: Budget) -> dict[str, Any] | None:
    """The committed tuning of ``controller`` if this is it (seed 0, full budget)."""
    if seed != 0:
        return None
    record = committed_record()
    entry = record["tables"]["settings"][SETTING].get(controller)
    if not fair_table2.same_search(record, controller, budget.fair(0)) or not entry:
        return None
    return {
        "committed": True,
        "feasible_trials": entry["feasible_trials"],
        "objective": entry["objective"],
        "gains": entry["gains"],
        "committed_heldout_rmse_mean": entry["heldout"]["rmse_mean"],
    }


def _tuned(controller: str, seed: int, budget: Budget, root: Path, runner: Runner):
    """(entry, held-out study) of one controller and seed; (entry, None) if nothing feasible."""
    s = SETTINGS[SETTING]
    fair = budget.fair(seed)
    committed = _committed(controller, seed, budget)
    if committed is not None:
        gains = gain_overrides(controller, committed["gains"])
        study = heldout_study(s, s.scenario, controller, budget.heldout, fair.heldout_seed, gains)
        return committed, study
    where = root / "tunings" / f"seed{seed}" / controller
    result = tune_step(fair_table2.tune_spec(controller, SETTING, fair), where, runner)
    entry: dict[str, Any] = {"feasible_trials": sum(r["feasible"] for r in result.trials)}
    if result.best is None:
        return entry, None
    entry |= {"gains": result.best["gains"], "objective": result.best["objective"]}
    tuned = str(where / SCENARIO_FILE)
    return entry, heldout_study(s, tuned, controller, budget.heldout, fair.heldout_seed)


def _column(rows: list[dict[str, Any]], key: str) -> list[float | None]:
    return [r[key] if r["status"] == "ok" else None for r in rows]


def orderings(columns: dict[int, dict[str, list[float | None]]]) -> list[dict[str, Any]]:
    """Per pair (a, b) of controllers: b − a in every seed, and the order if it survives.

    ``columns``: seed → controller → per-plant values (None: unfinished). An order survives
    when the paired difference's 95 % interval lies on the same side of 0 in every seed.
    """
    names = sorted({n for by in columns.values() for n in by}, key=CONTROLLERS.index)
    out = []
    for a, b in itertools.combinations(names, 2):
        diffs = {
            seed: paired_difference(by[a], by[b]) if a in by and b in by else None
            for seed, by in columns.items()
        }
        signs = {
            (1 if d["ci95"][0] > 0 else -1 if d["ci95"][1] < 0 else 0) if d else 0
            for d in diffs.values()
        }
        better = (a if signs == {1} else b if signs == {-1} else None) if len(signs) == 1 else None
        out.append({"a": a, "b": b, "b_minus_a": diffs, "better_in_every_seed": better})
    return out


def _ranking(entries: dict[str, Any], metric: str) -> list[str]:
    """The controllers with a held-out mean of ``metric``, best (smallest) first."""
    means = {
        c: e["heldout"][metric]["mean"]
        for c, e in entries.items()
        if e.get("heldout", {}).get(metric)
    }
    return sorted(means, key=means.__getitem__)


def run_tuning_seeds(budget: Budget, root: Path, runner: Runner) -> dict[str, Any]:
    """Every step in ``root`` (resumable); the tables (module docstring)."""
    by_seed: dict[str, Any] = {}
    columns: dict[str, dict[int, dict[str, list[float | None]]]] = {m: {} for m in METRICS}
    for seed in budget.seeds:
        entries: dict[str, Any] = {}
        for controller in CONTROLLERS:
            entry, study = _tuned(controller, seed, budget, root, runner)
            entries[controller] = entry
            if study is None:
                continue
            rows = sample_step(study, root / "heldout" / f"seed{seed}" / controller, runner)
            entry["heldout"] = {
                **held_counts(rows),
                **{m: mean_ci(_column(rows, m)) for m in METRICS},
            }
            for m in METRICS:
                columns[m].setdefault(seed, {})[controller] = _column(rows, m)
        ranking = {m: _ranking(entries, m) for m in METRICS}
        by_seed[f"seed{seed}"] = {"controllers": entries, "ranking": ranking}
    return {
        "seeds": by_seed,
        "orderings": {m: orderings(columns[m]) for m in METRICS},
    }


def identity(budget: Budget) -> dict[str, Any]:
    """What a rerun in the same ``--out`` must share (``study.json`` before the tables)."""
    fair = fair_table2.identity(budget.fair(0))
    return {
        "study": "tuning-seeds",
        "setting": SETTING,
        "controllers": list(CONTROLLERS),
        "budget": {
            "seeds": list(budget.seeds),
            "trials": budget.trials,
            "heldout": budget.heldout,
            "noise_seeds": budget.noise_seeds,
            "overrides": [list(kv) for kv in budget.overrides],
            "heldout_seed": fair["budget"]["seeds"]["heldout"],
            "noise_seed": fair["budget"]["seeds"]["noise"],
        },
        "settings": {SETTING: fair["settings"][SETTING]},
        "heldout_vary": fair["heldout_vary"],
    }
