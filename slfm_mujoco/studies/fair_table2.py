"""The fair Table 2: every controller tuned with one budget for the setting it runs on.

For each controller of :data:`COMPARED` and each setting of
:data:`SETTINGS` the study (``slfm study fair-table2``) runs, as resumable steps
(:mod:`slfm_mujoco.studies.study_steps`):

1. for each controller of :data:`SEARCHED`, a seeded TPE search of ``budget.trials`` trials
   from the file's gains, objective RMSE [rad] (``mujoco``: nominal ``table2-tuned``;
   ``rig``: ``table2-rig`` with the goals :data:`RIG_GOALS` as limits and the worst RMSE
   over ``budget.noise_seeds`` sensor-noise seeds as the objective). A search that the
   committed record (``docs/fair_table2.json``) made at this very budget is carried from
   it rather than spent again (:func:`carried_search`: seeded, so running it again gives
   the same trials), and its nominal run is checked against the record's. The
   controllers of :data:`LEARNED` are not searched: their budget is their training;
2. the tuned file on its own setting (one run), and the ``mujoco`` tuning on the
   fractional plant (the fractional column);
3. the tuned file on ``budget.heldout`` held-out plants (K_s, J_l, B_eq each uniform
   ±10 %, seed ``budget.heldout_seed``, which no tuning saw; on the rig the noise seed is
   drawn too), the same plants for every controller, so that the differences to the
   proposed design are paired (:func:`~slfm_mujoco.studies.paired.paired_difference`).

:func:`run_fair_table2` returns the tables of ``study.json``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from slfm_mujoco.checks import check_count
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.studies.montecarlo import Study, Vary, held_counts
from slfm_mujoco.studies.paired import bootstrap_ci, paired_difference
from slfm_mujoco.studies.study_steps import Runner, sample_step, tune_step
from slfm_mujoco.studies.tune import SCENARIO_FILE, TuneSpec

SEARCHED = ("proposed", "dsc", "smc", "lqr", "mpc")
"""The controllers tuned by the search, ``budget.trials`` trials each (MPC: its horizon and
weights)."""
LEARNED = ("rl",)
"""The controllers whose budget is their training, not a search: ``rl`` runs the committed
policy (``slfm train-rl``; its timesteps and simulated seconds are in the table)."""
COMPARED = (*SEARCHED, *LEARNED)
"""The controllers of the table (the registry's others are excitations, not designs)."""
HELDOUT_VARY = tuple(Vary(f"plant.{k}", "uniform", 0.9, 1.1) for k in ("k_s", "j_l", "b_eq"))
"""The held-out plants: K_s, J_l, B_eq each × uniform(0.9, 1.1)."""
NOISE_VARY = Vary("rig.seed", "integers", 0, 1_000_000, relative=False)
"""The rig's sensor-noise seed, drawn per sample."""
RIG_GOALS = (
    ("max_abs_tip_deflection_after_settle", 0.045),
    ("max_abs_error_after_settle", 0.02),
)
"""The rig tuning's limits [rad]: the goals ``table1-rig`` was tuned with (DESIGN.md §7)."""


COMMITTED = Path(__file__).resolve().parent.parent / "docs" / "fair_table2.json"
"""The committed fair Table 2 whose gains the study reruns."""


@dataclasses.dataclass(frozen=True)
class Setting:
    """Where a controller is tuned and run."""

    scenario: str
    limits: tuple[tuple[str, float], ...] = ()
    """(metric, bound [rad]) limits of the tuning (``slfm tune --limit``)."""
    noisy: bool = False
    """Whether the sensor-noise seed is varied (robust tuning, held-out plants)."""


SETTINGS = {
    "mujoco": Setting("table2-tuned"),
    "rig": Setting("table2-rig", RIG_GOALS, noisy=True),
}
"""Setting name → where it tunes; every setting runs on the MuJoCo plant."""


@dataclasses.dataclass(frozen=True)
class Budget:
    """How much the study computes; every controller gets the same."""

    trials: int
    """TPE trials per controller and setting."""
    heldout: int
    """Held-out plants per controller and setting."""
    noise_seeds: int
    """Noise seeds of the rig tuning's robust objective (worst RMSE over them)."""
    overrides: tuple[tuple[str, Any], ...] = ()
    """Scenario overrides of every run (the quick budget's short runs)."""
    tuning_seed: int = 0
    noise_seed: int = 1
    """Seed of the rig tuning's noise seeds (``TuneSpec.robust_seed``)."""
    heldout_seed: int = 2026

    def __post_init__(self) -> None:
        check_count("trials", self.trials)
        check_count("heldout", self.heldout)
        check_count("noise_seeds", self.noise_seeds)


QUICK_RUN = (("simulation.t_end", 1.0), ("simulation.dt", 5e-4), ("simulation.settle", 0.5))
"""The quick budget's runs: 1 s at 5e-4 s, settled after 0.5 s [s]."""
BUDGETS = {
    "quick": Budget(trials=2, heldout=3, noise_seeds=2, overrides=QUICK_RUN),
    "full": Budget(trials=200, heldout=1000, noise_seeds=3),
}

NOMINAL_KEYS = (
    "status",
    "rmse",
    "rmse_after_settle",
    "max_abs_error_after_settle",
    "band_entry_time",
    "overshoot",
    "max_abs_tip_deflection_after_settle",
    "constraints_satisfied",
    "peak_applied_torque",
    "rms_applied_torque",
    "total_variation_u",
    "saturation_fraction",
)
"""The columns of a single run kept in the tables."""


def tune_spec(controller: str, setting: str, budget: Budget) -> TuneSpec:
    """The search of ``controller`` in ``setting`` at ``budget``."""
    s = SETTINGS[setting]
    return TuneSpec(
        controller=controller,
        scenario=s.scenario,
        trials=budget.trials,
        seed=budget.tuning_seed,
        overrides=dict(budget.overrides),
        limits=s.limits,
        robust=budget.noise_seeds if s.noisy else 0,
        robust_vary=(NOISE_VARY,),
        robust_seed=budget.noise_seed,
    )


def committed_record(path: Path = COMMITTED) -> dict[str, Any]:
    """The committed fair Table 2 record."""
    try:
        record: dict[str, Any] = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SlfmError(f"cannot read the committed fair Table 2 {str(path)!r}: {exc}") from None
    return record


def same_search(record: dict[str, Any], controller: str, budget: Budget) -> bool:
    """Whether ``record`` searched ``controller`` with this budget's trials and seeds."""
    b = record.get("budget", {})
    seeds = b.get("seeds", {})
    return (
        b.get("trials", {}).get(controller) == budget.trials
        and b.get("noise_seeds") == budget.noise_seeds
        and seeds.get("tuning") == budget.tuning_seed
        and seeds.get("noise") == budget.noise_seed
        and not b.get("overrides")
        and not budget.overrides
    )


def carried_search(controller: str, setting: str, budget: Budget) -> dict[str, Any] | None:
    """The committed record's search of ``controller`` in ``setting`` if it is this budget's.

    Its feasible trials, objective and gains, with ``carried_from`` (the command and wall
    time of the record that searched, kept through records that carried it) and
    ``committed_nominal`` (the record's nominal run, which
    :func:`run_fair_table2` checks a fresh run against); None where the record has no
    such search (another budget, another seed, or a controller it did not tune). The
    search spaces of the four designs the record of 65c221e tuned are unchanged since.
    """
    if not COMMITTED.is_file():
        return None
    record = committed_record()
    entry = record.get("tables", {}).get("settings", {}).get(setting, {}).get(controller)
    if not same_search(record, controller, budget) or not entry or "gains" not in entry:
        return None
    return {
        "feasible_trials": entry["feasible_trials"],
        "objective": entry["objective"],
        "gains": entry["gains"],
        "carried_from": entry.get("carried_from")  # the search's own record, kept
        or {"command": record.get("command"), "wall_s": record.get("wall_s")},
        "committed_nominal": entry.get("nominal"),
    }


def training(controller: str) -> dict[str, Any]:
    """What a controller of :data:`LEARNED` was trained with: its policy file's ``meta``.

    The algorithm, timesteps, simulated seconds, wall time, scenario and seed
    (``slfm train-rl``), the budget that stands in the table beside the others' trials.
    """
    from slfm_mujoco.control.rl import MlpPolicy, RlGains

    gains = RlGains()
    meta = MlpPolicy.load(gains.path).meta
    keys = ("algorithm", "timesteps", "simulated_seconds", "wall_time_s", "scenario", "seed")
    return {"policy": gains.policy, **{k: meta.get(k) for k in keys}}


def heldout_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean RMSE [rad] with its bootstrap 95 %, P(held) with Wilson's, torques, TV(u)."""
    ok = [r for r in rows if r["status"] == "ok"]

    def mean(key: str) -> float | None:
        v = [r[key] for r in ok if r[key] is not None]
        return float(np.mean(v)) if v else None

    rmse = [r["rmse"] for r in ok]
    return {
        **held_counts(rows),
        "rmse_mean": float(np.mean(rmse)) if rmse else None,
        "rmse_ci95": list(bootstrap_ci(rmse)) if rmse else None,
        "peak_applied_torque_mean": mean("peak_applied_torque"),
        "peak_applied_torque_max": max((r["peak_applied_torque"] for r in ok), default=None),
        "rms_applied_torque_mean": mean("rms_applied_torque"),
        "total_variation_u_mean": mean("total_variation_u"),
    }


RANKED = {
    "rmse": "RMSE, whole run [rad]",
    "rmse_after_settle": "RMSE after settling, t ≥ 2 s [rad]",
    "max_abs_error_after_settle": "max |S1| after settling, t ≥ 2 s [rad]",
    "band_entry_time": "start-up: time to enter and stay in |S1| ≤ 0.02 rad [s]",
    "overshoot": "start-up: overshoot past y_d [rad]",
}
"""The metrics each controller is ranked on (smaller is better): the whole run, the steady
state after the settled window's start (``simulation.settle``, 2 s) and the start-up."""


def heldout_study(
    setting: Setting,
    scenario: str,
    controller: str,
    samples: int,
    seed: int,
    overrides: tuple[tuple[str, Any], ...] = (),
) -> Study:
    """The first ``samples`` held-out plants of ``seed`` (on a noisy setting the noise seed too)."""
    return Study(
        scenario=scenario,
        samples=samples,
        seed=seed,
        vary=(*HELDOUT_VARY, NOISE_VARY) if setting.noisy else HELDOUT_VARY,
        overrides=overrides,
        controller=controller,
    )


def _column(rows: list[dict[str, Any]], key: str) -> list[float | None]:
    """``key`` of each row in sample order; None for an unfinished run or an empty value."""
    return [r[key] if r["status"] == "ok" else None for r in rows]


def _rmse(rows: list[dict[str, Any]]) -> list[float | None]:
    return _column(rows, "rmse")


def mean_ci(values: list[float | None]) -> dict[str, Any] | None:
    """Mean of the values that are not None, its bootstrap 95 % and their count; None if none."""
    v = [x for x in values if x is not None]
    if not v:
        return None
    return {"n": len(v), "mean": float(np.mean(v)), "ci95": list(bootstrap_ci(v))}


def ranked_tables(rows_by_controller: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """Per metric of :data:`RANKED`: the means, the paired differences, the order.

    Each controller's mean [95 %], its paired difference to the proposed design (on the
    plants both finished, and for ``band_entry_time`` both entered the band) and the
    controllers ordered by mean, best first.
    """
    out: dict[str, Any] = {}
    for key in RANKED:
        cols = {name: _column(rows, key) for name, rows in rows_by_controller.items()}
        means = {name: mean_ci(c) for name, c in cols.items()}
        paired = {
            name: paired_difference(cols["proposed"], c)
            for name, c in cols.items()
            if name != "proposed" and "proposed" in cols
        }
        found = {n: m["mean"] for n, m in means.items() if m is not None}
        ranked = sorted(found, key=found.__getitem__)
        out[key] = {"by_controller": means, "paired_vs_proposed": paired, "ranking": ranked}
    return out


def gain_overrides(controller: str, gains: dict[str, Any]) -> tuple[tuple[str, Any], ...]:
    """Tuned gains of ``controller`` as ``--set`` pairs (``dsc.c`` = [...])."""
    return tuple((f"{controller}.{k}", v) for k, v in gains.items())


def _tuning(
    name: str, setting: str, budget: Budget, root: Path, runner: Runner
) -> tuple[dict[str, Any], str | None, tuple[tuple[str, Any], ...]]:
    """(entry, scenario, gain overrides) of one controller in ``setting``.

    The scenario is the tuned file of a search made here, or the setting's scenario with
    the gains of a carried search (:func:`carried_search`) or, for :data:`LEARNED`, with
    none; None where no trial was feasible.
    """
    s = SETTINGS[setting]
    if name in LEARNED:
        return {"training": training(name)}, s.scenario, ()
    carried = carried_search(name, setting, budget)
    if carried is not None:
        return carried, s.scenario, gain_overrides(name, carried["gains"])
    where = root / "tunings" / setting / name
    result = tune_step(tune_spec(name, setting, budget), where, runner)
    entry: dict[str, Any] = {"feasible_trials": sum(r["feasible"] for r in result.trials)}
    if result.best is None:
        return entry, None, ()
    entry["objective"] = result.best["objective"]
    entry["gains"] = result.best["gains"]
    return entry, str(where / SCENARIO_FILE), ()


def check_same_rmse(what: str, fresh: float | None, committed: float | None) -> None:
    """Raise unless a fresh run's RMSE is the committed record's (to 1e-12 relative)."""
    same = fresh == committed or (
        fresh is not None
        and committed is not None
        and math.isclose(fresh, committed, rel_tol=1e-12)
    )
    if not same:
        raise SlfmError(
            f"{what}: a fresh run gives RMSE {fresh!r}, the committed table {committed!r}; "
            "the committed gains no longer reproduce the committed table"
        )


def run_fair_table2(budget: Budget, root: Path, runner: Runner) -> dict[str, Any]:
    """Every step of the study in ``root``; the tables (see the module docstring)."""
    tables: dict[str, Any] = {"settings": {}, "fractional": {}, "ranked": {}}
    for setting, s in SETTINGS.items():
        by_controller: dict[str, Any] = {}
        heldout_rmse: dict[str, list[float | None]] = {}
        heldout_rows: dict[str, list[dict[str, Any]]] = {}
        for name in COMPARED:
            entry, scenario, gains = _tuning(name, setting, budget, root, runner)
            by_controller[name] = entry
            if scenario is None:
                continue
            one = Study(scenario=scenario, samples=1, controller=name, overrides=gains)
            (row,) = sample_step(one, root / "nominal" / setting / name, runner)
            entry["nominal"] = {k: row[k] for k in NOMINAL_KEYS}
            committed = entry.pop("committed_nominal", None)
            if committed is not None:
                check_same_rmse(f"{setting}/{name}", row["rmse"], committed["rmse"])
            if setting == "mujoco":
                frac = dataclasses.replace(one, plant="fractional")
                (row,) = sample_step(frac, root / "fractional" / name, runner)
                tables["fractional"][name] = {k: row[k] for k in NOMINAL_KEYS}
            heldout = heldout_study(s, scenario, name, budget.heldout, budget.heldout_seed, gains)
            rows = sample_step(heldout, root / "heldout" / setting / name, runner)
            entry["heldout"] = heldout_summary(rows)
            heldout_rmse[name] = _rmse(rows)
            heldout_rows[name] = rows
        for name, rmse in heldout_rmse.items():
            if name != "proposed" and "proposed" in heldout_rmse:
                by_controller[name]["paired_vs_proposed"] = paired_difference(
                    heldout_rmse["proposed"], rmse
                )
        tables["settings"][setting] = by_controller
        tables["ranked"][setting] = ranked_tables(heldout_rows)
    return tables


def identity(budget: Budget) -> dict[str, Any]:
    """What a rerun in the same ``--out`` must share (``study.json`` before the tables)."""
    return {
        "study": "fair-table2",
        "budget": {
            "trials": {c: budget.trials for c in SEARCHED},
            "training": {c: training(c) for c in LEARNED},
            "heldout": budget.heldout,
            "noise_seeds": budget.noise_seeds,
            "overrides": [list(kv) for kv in budget.overrides],
            "seeds": {
                "tuning": budget.tuning_seed,
                "noise": budget.noise_seed,
                "heldout": budget.heldout_seed,
            },
        },
        "settings": {
            k: {"scenario": s.scenario, "limits": dict(s.limits), "noisy": s.noisy}
            for k, s in SETTINGS.items()
        },
        "heldout_vary": {v.key: v.describe() for v in (*HELDOUT_VARY, NOISE_VARY)},
    }
