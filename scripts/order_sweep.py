"""What does the fractional order buy? An order sweep with retuned gains and Monte Carlo.

For each order q the proposed design of ``table1-fo`` runs with q_filter = q_adapt = q (the
chain is the plant's order), its gains c, β retuned by ``slfm tune`` with the same budget
(seeded TPE from the table1-fo gains, RMSE on nominal MuJoCo), then a Monte Carlo set
(K_s, J_l, B_eq each uniform ±20 %, the same seed for every q, so the sets are paired) on
MuJoCo and on the fractional plant: P(every constraint held) with its Wilson interval and
RMSE quantiles against q. Writes DIR/q*/ (tunings), DIR/sweep.json, DIR/sweep.md and
DIR/sweep.png.

    python scripts/order_sweep.py --out runs/order-sweep --orders 0.5:1.0:0.05 \
        --trials 24 --samples 200
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from slfm_mujoco.control.proposed import ProposedController
from slfm_mujoco.sim.montecarlo import Study, Vary, run_study, wilson_interval
from slfm_mujoco.sim.trace import write_json
from slfm_mujoco.sim.tune import SCENARIO_FILE, TuneSpec, tune, write_tuning

VARY = tuple(Vary(f"plant.{k}", "uniform", 0.8, 1.2) for k in ("k_s", "j_l", "b_eq"))
SPACE = tuple(d for d in ProposedController.search_space if not d.name.startswith("q_"))
PLANTS = ("mujoco", "fractional")


def summarize(rows: list[dict]) -> dict:
    held = sum(bool(r["constraints_satisfied"]) for r in rows)
    lo, hi = wilson_interval(held, len(rows))
    rmse = np.array([r["rmse"] for r in rows if r["status"] == "ok"], dtype=float)
    torque = np.array([r["peak_torque"] for r in rows if r["status"] == "ok"], dtype=float)
    def quant(v):
        return [float(x) for x in np.quantile(v, [0.05, 0.5, 0.95])] if v.size else None

    return {"samples": len(rows), "p_held": held / len(rows), "wilson95": [lo, hi],
            "rmse_q05_q50_q95": quant(rmse), "peak_torque_q05_q50_q95": quant(torque)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--orders", default="0.5:1.0:0.05", help="START:STOP:STEP or a,b,c")
    ap.add_argument("--trials", type=int, default=24)
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--mc-seed", type=int, default=77)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--swept", default="q_filter,q_adapt",
                    help="the orders set to q (the others keep table1-fo's values)")
    args = ap.parse_args()
    swept = args.swept.split(",")
    if ":" in args.orders:
        a, b, h = (float(v) for v in args.orders.split(":"))
        orders = [round(v, 10) for v in np.arange(a, b + h / 2, h)]
    else:
        orders = [float(v) for v in args.orders.split(",")]
    out = Path(args.out)
    report = {"orders": orders, "swept": swept, "trials": args.trials, "samples": args.samples,
              "tuning_seed": args.seed, "mc_seed": args.mc_seed,
              "vary": {v.key: v.describe() for v in VARY}, "by_order": {}}
    for q in orders:
        overrides = {f"proposed.{name}": q for name in swept}
        spec = TuneSpec(controller="proposed", scenario="table1-fo", trials=args.trials,
                        seed=args.seed, plant="mujoco", overrides=overrides, space=SPACE)
        res = tune(spec)
        tag = f"q{q:.2f}"
        write_tuning(res, out / tag)
        entry: dict = {"feasible_trials": sum(r["feasible"] for r in res.trials)}
        if res.best is not None:
            entry["nominal_rmse"] = res.best["objective"]
            entry["gains"] = res.best["gains"]
            for plant in PLANTS:
                study = Study(scenario=str(out / tag / SCENARIO_FILE), samples=args.samples,
                              seed=args.mc_seed, vary=VARY, controller="proposed",
                              plant=plant)
                entry[plant] = summarize(run_study(study, workers=args.workers).rows)
        report["by_order"][tag] = entry
        print(tag, entry, flush=True)
        write_json(out / "sweep.json", report)
    lines = [f"Order sweep: table1-fo, {' = '.join(swept)} = q, {args.trials} TPE trials per "
             f"order, {args.samples} Monte Carlo samples (K_s, J_l, B_eq ±20 %, seed "
             f"{args.mc_seed}) per order and plant.", "",
             "| q | nominal RMSE | MuJoCo P(held) [95 %] | MuJoCo RMSE q05/q50/q95 | "
             "fractional P(held) [95 %] | fractional RMSE q05/q50/q95 |",
             "|---|---|---|---|---|---|"]
    for tag, e in report["by_order"].items():
        if "nominal_rmse" not in e:
            lines.append(f"| {tag[1:]} | no feasible trial | | | | |")
            continue
        cells = [f"{e['nominal_rmse']:.5f}"]
        for plant in PLANTS:
            s = e[plant]
            cells.append(f"{s['p_held']:.2f} [{s['wilson95'][0]:.2f}, {s['wilson95'][1]:.2f}]")
            r = s["rmse_q05_q50_q95"]
            cells.append("/".join(f"{v:.4f}" for v in r) if r else "—")
        lines.append(f"| {tag[1:]} | " + " | ".join(cells) + " |")
    (out / "sweep.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    fig = Figure(figsize=(7.0, 5.6), layout="constrained")
    ax_p, ax_r = fig.subplots(2, 1, sharex=True)
    for k, plant in enumerate(PLANTS):
        qs = [float(t[1:]) for t, e in report["by_order"].items() if plant in e]
        es = [e[plant] for e in report["by_order"].values() if plant in e]
        if not qs:
            continue
        p = np.array([e["p_held"] for e in es])
        lo = np.array([e["wilson95"][0] for e in es])
        hi = np.array([e["wilson95"][1] for e in es])
        shift = (k - 0.5) * 0.006
        ax_p.errorbar(np.array(qs) + shift, p, yerr=[p - lo, hi - p], fmt="o-", capsize=3,
                      label=plant)
        r = [e["rmse_q05_q50_q95"] for e in es]
        ok = [i for i, v in enumerate(r) if v]
        med = np.array([r[i][1] for i in ok])
        ax_r.errorbar(np.array(qs)[ok] + shift, med,
                      yerr=[med - np.array([r[i][0] for i in ok]),
                            np.array([r[i][2] for i in ok]) - med],
                      fmt="o-", capsize=3, label=f"{plant} (median, 5-95 %)")
    ax_p.set_ylabel("P(every constraint held)")
    ax_p.set_title(f"Order sweep: {args.samples} samples per point, ±20 % on K_s, J_l, B_eq")
    ax_p.legend(fontsize="small")
    ax_p.grid(True, alpha=0.3)
    ax_r.set_ylabel("RMSE [rad]")
    ax_r.set_xlabel(" = ".join(["q", *swept]))
    ax_r.legend(fontsize="small")
    ax_r.grid(True, alpha=0.3)
    fig.savefig(out / "sweep.png", dpi=120)


if __name__ == "__main__":
    main()
