"""The fair Table 2's steady state beside its start-up, rerun from the committed tunings.

The committed fair Table 2 (``slfm_mujoco/docs/fair_table2.json``, 9300 s of tuning) ranks
the controllers by the RMSE over the whole 20 s run, which the start-up offset
S1(0) = x1(0) − y_d(0) dominates. This study (``slfm study fair-table2-steady``) tunes
nothing: it runs each controller with its committed gains (``tables.settings.SETTING.
NAME.gains``, scenario overrides on the setting's scenario, the same runs as the tuned
file) on

1. its own setting (one run; its whole-run RMSE must equal the committed one exactly,
   else the study stops: the committed results do not move), and
2. the first ``budget.heldout`` plants of the committed held-out set (the same seed and
   draws, :data:`~slfm_mujoco.studies.fair_table2.HELDOUT_VARY`, on the rig also the noise
   seed): sample i is plant i of the committed 1000.

and ranks them on each metric of :data:`~slfm_mujoco.studies.fair_table2.RANKED` (the whole
run, after settling at t ≥ 2 s, and the start-up: the time to enter and stay in
|S1| ≤ 0.02 rad and the overshoot), each with its bootstrap 95 % and the paired difference
to the proposed design (:func:`~slfm_mujoco.studies.fair_table2.ranked_tables`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from slfm_mujoco.checks import check_count
from slfm_mujoco.studies.fair_table2 import (
    HELDOUT_VARY,
    NOISE_VARY,
    NOMINAL_KEYS,
    QUICK_RUN,
    SETTINGS,
    check_same_rmse,
    committed_record,
    gain_overrides,
    heldout_study,
    ranked_tables,
)
from slfm_mujoco.studies.montecarlo import Study, held_counts
from slfm_mujoco.studies.study_steps import Runner, sample_step


@dataclasses.dataclass(frozen=True)
class Budget:
    """How many of the committed held-out plants each controller runs on."""

    heldout: int
    overrides: tuple[tuple[str, Any], ...] = ()
    """Scenario overrides of every run (the quick budget's short runs)."""

    def __post_init__(self) -> None:
        check_count("heldout", self.heldout)


BUDGETS = {
    "quick": Budget(heldout=3, overrides=QUICK_RUN),
    "subset": Budget(heldout=50),
    "full": Budget(heldout=1000),
}
"""quick: the pipeline in seconds; subset: the first 50 held-out plants (8 × 50 runs of
20 s, about 11 min on one core); full: all 1000 (about 4 h on one core)."""


def run_steady_state(budget: Budget, root: Path, runner: Runner) -> dict[str, Any]:
    """Every run of the study in ``root``; the tables (see the module docstring)."""
    record = committed_record()
    heldout_seed = record["budget"]["seeds"]["heldout"]
    tables: dict[str, Any] = {}
    for setting, s in SETTINGS.items():
        nominal: dict[str, Any] = {}
        counts: dict[str, Any] = {}
        rows_by_controller: dict[str, list[dict[str, Any]]] = {}
        for name, entry in record["tables"]["settings"][setting].items():
            if "gains" not in entry:
                continue
            overrides = (*budget.overrides, *gain_overrides(name, entry["gains"]))
            one = Study(scenario=s.scenario, samples=1, controller=name, overrides=overrides)
            (row,) = sample_step(one, root / "nominal" / setting / name, runner)
            if not budget.overrides:
                check_same_rmse(f"{setting}/{name}", row["rmse"], entry["nominal"]["rmse"])
            nominal[name] = {k: row[k] for k in NOMINAL_KEYS}
            heldout = heldout_study(s, s.scenario, name, budget.heldout, heldout_seed, overrides)
            rows = sample_step(heldout, root / "heldout" / setting / name, runner)
            counts[name] = held_counts(rows)
            rows_by_controller[name] = rows
            if not budget.overrides and budget.heldout == entry["heldout"]["samples"]:
                ok = [r["rmse"] for r in rows if r["status"] == "ok"]
                check_same_rmse(
                    f"{setting}/{name} held-out mean",
                    sum(ok) / len(ok) if ok else None,
                    entry["heldout"]["rmse_mean"],
                )
        tables[setting] = {
            "nominal": nominal,
            "heldout": counts,
            "ranked": ranked_tables(rows_by_controller),
        }
    return tables


def identity(budget: Budget) -> dict[str, Any]:
    """What a rerun in the same ``--out`` must share (``study.json`` before the tables)."""
    record = committed_record()
    return {
        "study": "fair-table2-steady",
        "budget": {
            "heldout": budget.heldout,
            "overrides": [list(kv) for kv in budget.overrides],
            "seeds": {"heldout": record["budget"]["seeds"]["heldout"]},
        },
        "gains_from": {
            "file": "slfm_mujoco/docs/fair_table2.json",
            "command": record["command"],
            "gains": {
                setting: {n: e.get("gains") for n, e in by.items()}
                for setting, by in record["tables"]["settings"].items()
            },
        },
        "settings": {k: {"scenario": s.scenario, "noisy": s.noisy} for k, s in SETTINGS.items()},
        "heldout_vary": {v.key: v.describe() for v in (*HELDOUT_VARY, NOISE_VARY)},
        "settle": "t >= simulation.settle = 2 s (the quick budget: 0.5 s)",
        "band": "|S1| <= 0.02 rad",
    }
