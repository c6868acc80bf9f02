"""A fair Table 2: every controller tuned with the same budget, objective and scenario.

Each controller of the registry is tuned by ``slfm tune`` (seeded TPE, the same number of
trials, RMSE on the nominal MuJoCo plant, a breach or unfinished run infeasible), and each
tuned scenario is then run on MuJoCo, on the fractional plant, on the rig of ``--rig``
(its ``[rig]`` table and control period put under the tuned gains: gains tuned on the
ideal plant, tested on hardware-like sensing and a torque limit), and on a held-out Monte
Carlo set (K_s, J_l, B_eq each uniform ±10 %, a seed the tuner never saw; every controller
meets the same plants, so the comparison is paired). Writes DIR/<controller>/ (the tuning),
DIR/heldout/<controller>.csv, DIR/table2.json and DIR/table2.md.

    python scripts/fair_table2.py --out runs/fair-table2 --trials 24 --heldout 30
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np
from scipy import stats

from slfm_mujoco.cli.common import parse_assignments
from slfm_mujoco.control import CONTROLLERS
from slfm_mujoco.sim.closed_loop import simulate
from slfm_mujoco.sim.montecarlo import Study, Vary, rows_to_csv, run_study, wilson_interval
from slfm_mujoco.sim.scenario import load_scenario
from slfm_mujoco.sim.trace import write_json
from slfm_mujoco.sim.tune import SCENARIO_FILE, SEARCH_FILE, TuneSpec, tune, write_tuning

HELDOUT_VARY = tuple(Vary(f"plant.{k}", "uniform", 0.9, 1.1) for k in ("k_s", "j_l", "b_eq"))


def read_rows(path: Path) -> list[dict]:
    """Rows of a held-out samples.csv (status, rmse, constraints_satisfied, peak_torque)."""
    with path.open() as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r["rmse"] = float(r["rmse"]) if r["rmse"] else None
        r["peak_torque"] = float(r["peak_torque"]) if r["peak_torque"] else None
        r["constraints_satisfied"] = r["constraints_satisfied"] == "True"
    return rows


def mean_ci(values: np.ndarray, rng: np.random.Generator, n_boot: int = 4000):
    """Mean and a percentile-bootstrap 95 % interval."""
    boot = rng.choice(values, size=(n_boot, values.size)).mean(axis=1)
    return float(values.mean()), [float(v) for v in np.quantile(boot, [0.025, 0.975])]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--scenario", default="table2-tuned")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--trials", type=int, default=24)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--heldout", type=int, default=30)
    ap.add_argument("--heldout-seed", type=int, default=2026)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--rig",
        default="table2-rig",
        help="scenario whose [rig] table and control period make the rig column",
    )
    ap.add_argument(
        "--reuse",
        action="store_true",
        help="keep a controller's tuning and held-out rows already in DIR",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario override for every run (e.g. simulation.t_end=1 to try)",
    )
    args = ap.parse_args()
    out = Path(args.out)
    names = args.controllers.split(",")
    results: dict[str, dict] = {}
    heldout_rows: dict[str, list[dict]] = {}
    rig_scenario = load_scenario(args.rig)
    rig_overrides = {f"rig.{k}": v for k, v in rig_scenario.raw["rig"].items()}
    rig_overrides["simulation.control_period"] = rig_scenario.simulation.control_period
    for name in names:
        path = out / name / SCENARIO_FILE
        if args.reuse and (out / name / SEARCH_FILE).is_file():
            search = json.loads((out / name / SEARCH_FILE).read_text())
            if search["best"] is None:
                results[name] = {"feasible_trials": 0}
                continue
            best, feasible = search["best"], search["feasible_trials"]
        else:
            spec = TuneSpec(
                controller=name,
                scenario=args.scenario,
                trials=args.trials,
                seed=args.seed,
                plant="mujoco",
                overrides=parse_assignments(args.set),
            )
            res = tune(spec, progress=True)
            write_tuning(res, out / name)
            if res.best is None:
                results[name] = {"feasible_trials": 0}
                print(f"{name}: no feasible trial", flush=True)
                continue
            best, feasible = res.best, sum(r["feasible"] for r in res.trials)
        tuned = load_scenario(path)
        row = {"feasible_trials": feasible, "gains": best["gains"]}
        keys = (
            "status",
            "message",
            "rmse",
            "max_abs_error_after_settle",
            "max_abs_tip_deflection_after_settle",
            "peak_torque",
            "constraints_satisfied",
            "saturation_fraction",
            "peak_applied_torque",
        )
        for plant in ("mujoco", "fractional", "rig"):
            scenario = load_scenario(path, rig_overrides) if plant == "rig" else tuned
            m = simulate(scenario, "mujoco" if plant == "rig" else plant, name).metrics
            row[plant] = {k: m[k] for k in keys}
        csv_path = out / "heldout" / f"{name}.csv"
        if args.reuse and csv_path.is_file():
            rows = read_rows(csv_path)
        else:
            study = Study(
                scenario=str(path),
                samples=args.heldout,
                seed=args.heldout_seed,
                vary=HELDOUT_VARY,
                controller=name,
                plant="mujoco",
            )
            rows = run_study(study, workers=args.workers).rows
            csv_path.parent.mkdir(parents=True, exist_ok=True)
            csv_path.write_text(rows_to_csv(rows))
        heldout_rows[name] = rows
        held = sum(bool(r["constraints_satisfied"]) for r in rows)
        rmse = np.array([r["rmse"] if r["status"] == "ok" else np.nan for r in rows])
        finished = rmse[np.isfinite(rmse)]
        rng = np.random.default_rng(0)
        row["heldout"] = {
            "samples": len(rows),
            "p_constraints_held": held / len(rows),
            "wilson95": list(wilson_interval(held, len(rows))),
            "rmse_mean_ci95": mean_ci(finished, rng) if finished.size else None,
            "rmse_max": float(finished.max()) if finished.size else None,
        }
        results[name] = row
        print(name, json.dumps(row), flush=True)
    # Paired differences on the held-out set (same plants for every controller).
    pairs = {}
    if "proposed" in heldout_rows:
        base = np.array([r["rmse"] for r in heldout_rows["proposed"]], dtype=float)
        for name, rows in heldout_rows.items():
            if name == "proposed":
                continue
            # Sample i is the same plant for every controller (seed and index alone).
            k = min(len(rows), base.size)
            other = np.array([r["rmse"] for r in rows[:k]], dtype=float)
            both = (
                np.isfinite(base[:k])
                & np.isfinite(other)
                & np.array(
                    [
                        a["status"] == "ok" and b["status"] == "ok"
                        for a, b in zip(heldout_rows["proposed"][:k], rows[:k], strict=True)
                    ]
                )
            )
            diff = other[both] - base[:k][both]
            if diff.size >= 2:
                mean, ci = mean_ci(diff, np.random.default_rng(1))
                p = float(stats.wilcoxon(diff).pvalue) if np.any(diff != 0) else 1.0
                pairs[name] = {
                    "n": int(diff.size),
                    "mean_rmse_minus_proposed": mean,
                    "ci95": ci,
                    "wilcoxon_p": p,
                    "proposed_better_in": int(np.sum(diff > 0)),
                }
    report = {
        "scenario": args.scenario,
        "rig": args.rig,
        "trials_per_controller": args.trials,
        "tuning_seed": args.seed,
        "heldout_seed": args.heldout_seed,
        "heldout_vary": {v.key: v.describe() for v in HELDOUT_VARY},
        "controllers": results,
        "paired_vs_proposed": pairs,
    }
    write_json(out / "table2.json", report)
    lines = [
        f"Fair Table 2: scenario {args.scenario}, {args.trials} TPE trials per "
        f"controller (seed {args.seed}), objective RMSE on nominal MuJoCo; held-out set "
        f"{args.heldout} samples (seed {args.heldout_seed}, K_s, J_l, B_eq ±10 %); rig: "
        f"the [rig] of {args.rig} under the tuned gains.",
        "",
        "| controller | MuJoCo RMSE | fractional RMSE | rig RMSE (constraints, saturated) "
        "| held-out P(constraints) [95 %] "
        "| held-out mean RMSE [95 %] | held-out max RMSE | peak |u| MuJoCo |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        if "mujoco" not in r:
            lines.append(f"| {name} | no feasible trial | | | | | | |")
            continue
        h = r["heldout"]
        mci = h["rmse_mean_ci95"]
        lines.append(
            f"| {name} | {r['mujoco']['rmse']:.5f} ({r['mujoco']['status']}) | "
            f"{r['fractional']['rmse']:.5f} ({r['fractional']['status']}) | "
            f"{r['rig']['rmse']:.5f} ({r['rig']['status']}, "
            f"{'held' if r['rig']['constraints_satisfied'] else 'constraints NOT held'}, "
            f"{100 * r['rig']['saturation_fraction']:.0f} % saturated) | "
            f"{h['p_constraints_held']:.2f} [{h['wilson95'][0]:.2f}, {h['wilson95'][1]:.2f}] | "
            + (
                f"{mci[0]:.5f} [{mci[1][0]:.5f}, {mci[1][1]:.5f}] | {h['rmse_max']:.5f} | "
                if mci
                else "— | — | "
            )
            + f"{r['mujoco']['peak_torque']:.1f} |"
        )
    for name, p in pairs.items():
        diff = p["mean_rmse_minus_proposed"]
        lines.append(
            f"\n{name} − proposed, held-out RMSE: mean {diff:+.5f} rad "
            f"[{p['ci95'][0]:+.5f}, {p['ci95'][1]:+.5f}], Wilcoxon p = "
            f"{p['wilcoxon_p']:.3g}, proposed better in {p['proposed_better_in']}/"
            f"{p['n']}"
        )
    (out / "table2.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
