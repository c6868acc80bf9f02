"""What does the fractional order buy? An order sweep with retuned gains and Monte Carlo.

For each order q the proposed design runs with q_filter = q_adapt = q (the chain keeps the
plant's order, DESIGN.md §6; q = 1 is the integer design), in two settings:

* ``rig``: ``table1-rig`` (MuJoCo, 5 N·m limit, encoder, noisy gauge, high-pass rates,
  1 kHz, one sample of delay, link damping) at the validated physics step 5e-4 s;
* ``fractional``: ``table1-fo`` on the fractional plant (order 0.9, ideal sensing), where
  the paper's claim is consistent.

In each, the gains c, β are retuned per order by ``slfm tune`` with the same budget
(seeded TPE from the scenario's gains, RMSE on the nominal plant, a breach or unfinished
run infeasible), then run on a Monte Carlo set (K_s, J_l, B_eq each uniform ±20 %, the
same seed for every q, so the sets are paired): P(every constraint held) with its Wilson
interval, quantiles of the RMSE and of the total variation of u (the noise-driven torque
activity, N·m/s) against q. Writes DIR/<setting>/q*/ (tunings), DIR/sweep.json,
DIR/sweep.md and DIR/sweep.png; ``--reuse`` keeps the orders already in sweep.json.

    python scripts/order_sweep.py --out runs/order-sweep --orders 0.5:1.0:0.05 \\
        --trials 16 --samples 200
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from slfm_mujoco.control.proposed import ProposedController
from slfm_mujoco.sim.montecarlo import Study, Vary, run_study
from slfm_mujoco.sim.trace import write_json
from slfm_mujoco.sim.tune import SCENARIO_FILE, TuneSpec, tune, write_tuning

VARY = tuple(Vary(f"plant.{k}", "uniform", 0.8, 1.2) for k in ("k_s", "j_l", "b_eq"))
SPACE = tuple(d for d in ProposedController.search_space if not d.name.startswith("q_"))
SETTINGS = {
    "rig": ("table1-rig", "mujoco", {"simulation.dt": 5e-4, "proposed.q_chain": "plant"}),
    "fractional": ("table1-fo", "fractional", {}),
}
"""setting -> (scenario, plant, overrides)."""


def summarize(summary: dict) -> dict:
    """The sweep's entry from a study's ``summary.json`` (``sim.montecarlo.summarize``)."""

    def triple(q):
        return [q["q05"], q["q50"], q["q95"]] if q else None

    n, p = summary["samples"], summary["p_constraints_held"]
    return {
        "samples": n,
        "held": round(p * n),
        "p_held": p,
        "wilson95": summary["p_constraints_held_wilson95"],
        "rmse_q05_q50_q95": triple(summary["rmse"]),
        "tv_u_q05_q50_q95": triple(summary["total_variation_u"]),
        "peak_torque_q05_q50_q95": triple(summary["peak_torque"]),
    }


def sweep_order(setting: str, q: float, args: argparse.Namespace, out: Path) -> dict:
    scenario, plant, overrides = SETTINGS[setting]
    overrides = {**overrides, "proposed.q_filter": q, "proposed.q_adapt": q}
    spec = TuneSpec(
        controller="proposed",
        scenario=scenario,
        trials=args.trials,
        seed=args.seed,
        plant=plant,
        overrides=overrides,
        space=SPACE,
    )
    res = tune(spec)
    where = out / setting / f"q{q:.2f}"
    write_tuning(res, where)
    entry: dict = {"feasible_trials": sum(r["feasible"] for r in res.trials)}
    if res.best is None:
        return entry
    entry["nominal_rmse"] = res.best["objective"]
    entry["gains"] = res.best["gains"]
    study = Study(
        scenario=str(where / SCENARIO_FILE),
        samples=args.samples,
        seed=args.mc_seed,
        vary=VARY,
        controller="proposed",
        plant=plant,
    )
    entry["mc"] = summarize(run_study(study, workers=args.workers).summary)
    return entry


def table(report: dict) -> list[str]:
    lines = [
        f"Order sweep: q_filter = q_adapt = q over the plant-order chain, {report['trials']} "
        f"TPE trials per order (seed {report['tuning_seed']}), {report['samples']} Monte "
        f"Carlo samples per order (K_s, J_l, B_eq uniform ±20 %, seed "
        f"{report['mc_seed']}).",
        "",
        "| setting | q | feasible trials | nominal RMSE | P(held) [Wilson 95 %] "
        "| RMSE q05/q50/q95 | TV(u) q05/q50/q95 [N·m/s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for setting, by_order in report["by_setting"].items():
        for tag, e in by_order.items():
            head = f"| {setting} | {tag[1:]} | {e['feasible_trials']}/{report['trials']} |"
            if "mc" not in e:
                lines.append(head + " no feasible trial | | | |")
                continue
            s = e["mc"]
            cells = [
                f"{e['nominal_rmse']:.5f}",
                f"{s['held']}/{s['samples']} = {s['p_held']:.2f} "
                f"[{s['wilson95'][0]:.2f}, {s['wilson95'][1]:.2f}]",
            ]
            for key, fmt in (("rmse_q05_q50_q95", "{:.4f}"), ("tv_u_q05_q50_q95", "{:.0f}")):
                cells.append("/".join(fmt.format(v) for v in s[key]) if s[key] else "—")
            lines.append(head + " " + " | ".join(cells) + " |")
    return lines


def figure(report: dict, path: Path) -> None:
    fig = Figure(figsize=(7.0, 7.5), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    for k, (setting, by_order) in enumerate(report["by_setting"].items()):
        qs = np.array([float(t[1:]) for t, e in by_order.items() if "mc" in e])
        es = [e["mc"] for e in by_order.values() if "mc" in e]
        shift = (k - 0.5) * 0.008
        lost = [float(t[1:]) + shift for t, e in by_order.items() if "mc" not in e]
        if lost:
            axes[0].plot(
                lost,
                np.zeros(len(lost)),
                "x",
                color=f"C{k}",
                markersize=9,
                label=f"{setting}: no feasible trial",
            )
        if not es:
            continue
        p = np.array([e["p_held"] for e in es])
        lo, hi = (np.array([e["wilson95"][j] for e in es]) for j in (0, 1))
        axes[0].errorbar(qs + shift, p, yerr=[p - lo, hi - p], fmt="o-", capsize=3, label=setting)
        for ax, key in ((axes[1], "rmse_q05_q50_q95"), (axes[2], "tv_u_q05_q50_q95")):
            ok = [i for i, e in enumerate(es) if e[key]]
            if not ok:
                continue
            q05, med, q95 = (np.array([es[i][key][j] for i in ok]) for j in range(3))
            ax.errorbar(
                qs[ok] + shift,
                med,
                yerr=[med - q05, q95 - med],
                fmt="o-",
                capsize=3,
                label=f"{setting} (median, 5-95 %)",
            )
    axes[0].set_ylabel("P(every constraint held)")
    axes[0].set_title(
        f"Order sweep: {report['samples']} samples per point, ±20 % on K_s, J_l, B_eq"
    )
    axes[1].set_ylabel("RMSE [rad]")
    axes[2].set_ylabel("TV(u) [N·m/s]")
    axes[2].set_yscale("log")
    axes[2].set_xlabel("q = q_filter = q_adapt")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    fig.savefig(path, dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--orders", default="0.5:1.0:0.05", help="START:STOP:STEP or a,b,c")
    ap.add_argument("--settings", default=",".join(SETTINGS))
    ap.add_argument("--trials", type=int, default=16)
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--mc-seed", type=int, default=77)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--reuse", action="store_true", help="keep orders already in sweep.json")
    args = ap.parse_args()
    if ":" in args.orders:
        a, b, h = (float(v) for v in args.orders.split(":"))
        orders = [round(float(v), 10) for v in np.arange(a, b + h / 2, h)]
    else:
        orders = [float(v) for v in args.orders.split(",")]
    out = Path(args.out)
    report = {
        "orders": orders,
        "trials": args.trials,
        "samples": args.samples,
        "tuning_seed": args.seed,
        "mc_seed": args.mc_seed,
        "vary": {v.key: v.describe() for v in VARY},
        "settings": {
            k: {"scenario": s, "plant": p, "overrides": o} for k, (s, p, o) in SETTINGS.items()
        },
        "by_setting": {},
    }
    if args.reuse and (out / "sweep.json").is_file():
        report["by_setting"] = json.loads((out / "sweep.json").read_text())["by_setting"]
    for setting in args.settings.split(","):
        by_order = report["by_setting"].setdefault(setting, {})
        for q in orders:
            tag = f"q{q:.2f}"
            if tag in by_order:
                continue
            by_order[tag] = sweep_order(setting, q, args, out)
            print(setting, tag, json.dumps(by_order[tag].get("mc")), flush=True)
            write_json(out / "sweep.json", report)
    lines = table(report)
    (out / "sweep.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    figure(report, out / "sweep.png")


if __name__ == "__main__":
    main()
