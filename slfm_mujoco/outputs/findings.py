"""The tables and the figure of the two findings studies, from their ``study.json``.

``fair_table2_markdown`` and ``order_sweep_markdown`` read the ``tables`` of a study record
(:mod:`slfm_mujoco.sim.fair_table2`, :mod:`slfm_mujoco.sim.order_sweep`);
``order_sweep_figure`` draws P(held), the median RMSE and the median TV(u) against q, with
their 95 % intervals as error bars.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure


def _f(v: float | None, fmt: str = "{:.5f}") -> str:
    return "—" if v is None else fmt.format(v)


def _ci(v: list[float] | None, fmt: str = "{:.5f}") -> str:
    return "" if v is None else f" [{fmt.format(v[0])}, {fmt.format(v[1])}]"


def fair_table2_markdown(record: dict[str, Any]) -> list[str]:
    """The fair Table 2 per setting, the paired differences, the fractional column."""
    b = record["budget"]
    t = record["tables"]
    lines = [
        f"Fair Table 2 (`{record['command']}`): {b['trials']['proposed']} seeded TPE trials "
        f"per controller and setting (seed {b['seeds']['tuning']}), objective RMSE; held-out "
        f"set {b['heldout']} plants (seed {b['seeds']['heldout']}, K_s, J_l, B_eq ±10 %; "
        f"on the rig also the noise seed); the rig tuning robust over {b['noise_seeds']} "
        "noise seeds with the goals as limits.",
        "",
    ]
    for setting, by_controller in t["settings"].items():
        lines += [
            f"**{setting}**",
            "",
            "| controller | feasible trials | RMSE (own setting) | held-out mean RMSE [95 %] "
            "| P(constraints) [Wilson 95 %] | peak applied u [N·m] | RMS applied u [N·m] "
            "| TV(u) [N·m/s] | − proposed: mean [95 %], Wilcoxon p |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for name, e in by_controller.items():
            head = f"| {name} | {e['feasible_trials']}/{b['trials'][name]} |"
            if "heldout" not in e:
                lines.append(head + " no feasible trial |||||||")
                continue
            n, h, p = e["nominal"], e["heldout"], e.get("paired_vs_proposed")
            pair = (
                f"{p['mean']:+.5f}{_ci(p['ci95'], '{:+.5f}')}, p = {p['wilcoxon_p']:.3g}"
                if p
                else "—"
            )
            lines.append(
                f"{head} {_f(n['rmse'])} ({n['status']}"
                f"{', held' if n['constraints_satisfied'] else ', NOT held'}) | "
                f"{_f(h['rmse_mean'])}{_ci(h['rmse_ci95'])} | "
                f"{h['held']}/{h['samples']} = {h['p_held']:.2f}{_ci(h['wilson95'], '{:.2f}')} | "
                f"{_f(h['peak_applied_torque_mean'], '{:.2f}')} "
                f"(max {_f(h['peak_applied_torque_max'], '{:.2f}')}) | "
                f"{_f(h['rms_applied_torque_mean'], '{:.3f}')} | "
                f"{_f(h['total_variation_u_mean'], '{:.1f}')} | {pair} |"
            )
        lines.append("")
    lines += [
        "**fractional plant** (the `mujoco` tuning on `--plant fractional`)",
        "",
        "| controller | RMSE | constraints |",
        "|---|---|---|",
    ]
    for name, m in t["fractional"].items():
        lines.append(
            f"| {name} | {_f(m['rmse'])} ({m['status']}) | "
            f"{'held' if m['constraints_satisfied'] else 'NOT held'} |"
        )
    return lines


def order_sweep_markdown(record: dict[str, Any]) -> list[str]:
    """One row per setting and order: P(held), median RMSE and TV(u) with intervals."""
    b = record["budget"]
    lines = [
        f"Order sweep (`{record['command']}`): q_filter = q_adapt = q, c and β retuned per "
        f"order ({next(iter(b['trials'].values()))} seeded TPE trials, seed "
        f"{b['seeds']['tuning']}, from the robust rig gains), "
        f"{next(iter(b['samples'].values()))} Monte Carlo plants per order (K_s, J_l, B_eq "
        f"uniform ±20 %, seed {b['seeds']['mc']}).",
        "",
        "| setting | q | feasible trials | nominal RMSE | P(held) [Wilson 95 %] "
        "| median RMSE [95 %] (5-95 %) | median TV(u) [95 %] [N·m/s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for setting, by_order in record["tables"].items():
        for tag, e in by_order.items():
            head = f"| {setting} | {e['q']:.2f} | {e['feasible_trials']}/{b['trials'][tag]} |"
            if "mc" not in e:
                lines.append(head + " no feasible trial ||||")
                continue
            s, r, v = e["mc"], e["mc"]["rmse"], e["mc"]["tv_u"]
            lines.append(
                f"{head} {e['nominal_rmse']:.5f} | {s['held']}/{s['samples']} = "
                f"{s['p_held']:.2f}{_ci(s['wilson95'], '{:.2f}')} | "
                + (
                    f"{r['median']:.5f}{_ci(r['ci95'])} ({r['q05']:.4f}-{r['q95']:.4f})"
                    if r
                    else "—"
                )
                + " | "
                + (f"{v['median']:.1f}{_ci(v['ci95'], '{:.1f}')}" if v else "—")
                + " |"
            )
    return lines


def order_sweep_figure(record: dict[str, Any]) -> Figure:
    """P(held), median RMSE and median TV(u) against q, 95 % intervals as error bars."""
    fig = Figure(figsize=(7.0, 7.5), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    for k, (setting, by_order) in enumerate(record["tables"].items()):
        shift = (k - 0.5) * 0.008
        es = [e for e in by_order.values() if "mc" in e]
        lost = [e["q"] + shift for e in by_order.values() if "mc" not in e]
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
        q = np.array([e["q"] for e in es]) + shift
        p = np.array([e["mc"]["p_held"] for e in es])
        lo, hi = (np.array([e["mc"]["wilson95"][j] for e in es]) for j in (0, 1))
        axes[0].errorbar(
            q, p, yerr=[p - lo, hi - p], fmt="o-", capsize=3, color=f"C{k}", label=setting
        )
        for ax, key in ((axes[1], "rmse"), (axes[2], "tv_u")):
            ok = [i for i, e in enumerate(es) if e["mc"][key]]
            if not ok:
                continue
            med = np.array([es[i]["mc"][key]["median"] for i in ok])
            a, b = (np.array([es[i]["mc"][key]["ci95"][j] for i in ok]) for j in (0, 1))
            ax.errorbar(
                q[ok],
                med,
                yerr=[med - a, b - med],
                fmt="o-",
                capsize=3,
                color=f"C{k}",
                label=f"{setting} (median, 95 %)",
            )
    samples = next(iter(record["budget"]["samples"].values()))
    axes[0].set_title(f"Order sweep: {samples} plants per point, ±20 % on K_s, J_l, B_eq")
    axes[0].set_ylabel("P(every constraint held)")
    axes[1].set_ylabel("median RMSE [rad]")
    axes[2].set_ylabel("median TV(u) [N·m/s]")
    axes[2].set_xlabel("q = q_filter = q_adapt")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="small")
    return fig
