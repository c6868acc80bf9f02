"""The tables and the figure of the two findings studies, from their ``study.json``.

``fair_table2_markdown`` and ``order_sweep_markdown`` read the ``tables`` of a study record
(:mod:`slfm_mujoco.studies.fair_table2`, :mod:`slfm_mujoco.studies.order_sweep`);
``order_sweep_figure`` draws P(held) and P(finished), the median RMSE and the median TV(u)
of the finished runs against q, with their 95 % intervals as error bars.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from slfm_mujoco.outputs.ablations import ablations_markdown


def _f(v: float | None, fmt: str = "{:.5f}") -> str:
    return "—" if v is None else fmt.format(v)


def _ci(v: list[float] | None, fmt: str = "{:.5f}") -> str:
    return "" if v is None else f" [{fmt.format(v[0])}, {fmt.format(v[1])}]"


def fair_table2_markdown(record: dict[str, Any], steady: dict[str, Any] | None = None) -> list[str]:
    """The fair Table 2 per setting, the paired differences, the fractional column.

    The held-out RMSE is over the whole run, which the start-up dominates; the ranked
    tables of the steady state and the start-up follow, from the record's own ``ranked``
    tables or, for a record without them, from ``steady`` (a ``fair-table2-steady`` record
    of its gains, :func:`steady_state_markdown`).
    """
    b = record["budget"]
    t = record["tables"]
    lines = [
        f"Fair Table 2 (`{record['command']}`): {b['trials']['proposed']} seeded TPE trials "
        f"per searched controller and setting (seed {b['seeds']['tuning']}), objective RMSE "
        "(a learned policy's budget is its training); held-out "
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
            head = f"| {name} | {_budget_cell(e, b['trials'].get(name))} |"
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
    if "ranked" in t:
        for setting, ranked in t["ranked"].items():
            lines += [
                "",
                f"**{setting}: the whole run, the steady state and the start-up** "
                f"(held-out plants; after settling: t ≥ 2 s)",
                "",
            ]
            lines += ranked_markdown(ranked)
    elif steady is not None:
        lines += [
            "",
            "The held-out RMSE above is over the whole run, and the start-up (S1(0) = 0.2 rad) "
            "dominates it; the steady state and the start-up, rerun from these gains:",
            "",
        ]
        lines += steady_state_markdown(steady)
    return lines


def _budget_cell(entry: dict[str, Any], trials: int | None) -> str:
    """A controller's tuning budget in the fair Table 2.

    Feasible/trials of a search (marked where it was carried from the committed record),
    or a learned policy's training in timesteps and simulated seconds.
    """
    if "training" in entry:
        t = entry["training"]
        return f"trained: {t['timesteps']} steps = {t['simulated_seconds']:g} s simulated"
    carried = " (committed search)" if "carried_from" in entry else ""
    return f"{entry['feasible_trials']}/{trials}{carried}"


RANK_LABELS = {
    "rmse": ("RMSE whole run [rad]", "{:.5f}", "{:+.5f}"),
    "rmse_after_settle": ("RMSE after 2 s [rad]", "{:.5f}", "{:+.5f}"),
    "max_abs_error_after_settle": ("max |S1| after 2 s [rad]", "{:.5f}", "{:+.5f}"),
    "band_entry_time": ("in ±0.02 rad from [s]", "{:.3f}", "{:+.3f}"),
    "overshoot": ("overshoot [rad]", "{:.4f}", "{:+.4f}"),
}
"""Metric of a ranked table → (column head, format, format of a difference)."""


def ranked_markdown(ranked: dict[str, Any]) -> list[str]:
    """One ranked table (:func:`~slfm_mujoco.studies.fair_table2.ranked_tables`).

    Each metric's mean [95 %] (n) per controller, its paired difference to the proposed
    design, and the order on each metric.
    """
    keys = [k for k in RANK_LABELS if k in ranked]
    names = list(next(iter(ranked.values()))["by_controller"]) if ranked else []
    lines = [
        "| controller | " + " | ".join(RANK_LABELS[k][0] for k in keys) + " |",
        "|---|" + "---|" * len(keys),
    ]
    for name in names:
        cells = []
        for k in keys:
            _, fmt, dfmt = RANK_LABELS[k]
            m = ranked[k]["by_controller"].get(name)
            p = ranked[k]["paired_vs_proposed"].get(name)
            cell = (
                "—" if m is None else f"{fmt.format(m['mean'])}{_ci(m['ci95'], fmt)} (n {m['n']})"
            )
            if p:
                cell += f"; − proposed {dfmt.format(p['mean'])}{_ci(p['ci95'], dfmt)}"
            cells.append(cell)
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines.append("")
    lines += [
        f"- ranking by {RANK_LABELS[k][0]}: " + " < ".join(ranked[k]["ranking"]) for k in keys
    ]
    return lines


def steady_state_markdown(record: dict[str, Any]) -> list[str]:
    """The steady-state study: per setting, the nominal runs and the ranked held-out tables."""
    b = record["budget"]
    lines = [
        f"Fair Table 2, steady state beside the start-up (`{record['command']}`): the "
        f"committed gains of `{record['gains_from']['command']}` (no tuning) on the first "
        f"{b['heldout']} of its held-out plants (seed {b['seeds']['heldout']}, K_s, J_l, B_eq "
        "±10 %; on the rig also the noise seed). After settling: t ≥ 2 s; start-up: the time "
        "from which |S1| ≤ 0.02 rad to the end, and the overshoot past y_d. Means over the "
        "finished runs with bootstrap 95 %; − proposed: the paired difference on the plants "
        "both finished (for the band time: both entered).",
        "",
    ]
    for setting, t in record["tables"].items():
        lines += [
            f"**{setting}, nominal plant** (one run each)",
            "",
            "| controller | status | RMSE whole run | RMSE after 2 s | max |S1| after 2 s "
            "| in ±0.02 rad from [s] | overshoot [rad] |",
            "|---|---|---|---|---|---|---|",
        ]
        for name, n in t["nominal"].items():
            lines.append(
                f"| {name} | {n['status']} | {_f(n['rmse'])} | {_f(n['rmse_after_settle'])} | "
                f"{_f(n['max_abs_error_after_settle'])} | {_f(n['band_entry_time'], '{:.3f}')} | "
                f"{_f(n['overshoot'], '{:.4f}')} |"
            )
        held = ", ".join(
            f"{name} {c['finished']}/{c['samples']} finished, {c['held']} held"
            for name, c in t["heldout"].items()
        )
        lines += ["", f"**{setting}, held-out plants** ({held})", ""]
        lines += ranked_markdown(t["ranked"]) + [""]
    return lines


def gain_sets(by_order: dict[str, Any]) -> dict[str, str]:
    """Order tag → a letter per distinct tuned gain set (A for the first q's), in q order."""
    letters: dict[str, str] = {}
    out = {}
    for tag, e in by_order.items():
        if "gains" in e:
            key = json.dumps(e["gains"], sort_keys=True)
            out[tag] = letters.setdefault(key, chr(ord("A") + len(letters)))
    return out


def order_sweep_markdown(record: dict[str, Any]) -> list[str]:
    """One row per setting and order: P(held), median RMSE and TV(u) with intervals."""
    b = record["budget"]
    names = [d["name"] for d in record.get("space", [])]
    searched = "c, β, Γ and σ" if "Gamma[*]" in names else "c and β"
    lines = [
        f"Order sweep (`{record['command']}`): q_filter = q_adapt = q, {searched} retuned per "
        f"order ({next(iter(b['trials'].values()))} seeded TPE trials, seed "
        f"{b['seeds']['tuning']}, from the robust rig gains), "
        f"{next(iter(b['samples'].values()))} Monte Carlo plants per order (K_s, J_l, B_eq "
        f"uniform ±20 %, seed {b['seeds']['mc']}).",
        "",
        "The medians are over the finished runs only; P(finished) beside them counts the "
        "plants whose run stopped (a barrier breach or a divergence), which the medians do "
        "not see. Each order has its own tuned gains: a difference between two rows compares "
        "two gain sets, not two orders at equal gains; the rows of one gain set (the same "
        "letter: the tuner kept the same best gains, e.g. its warm start) differ in the "
        "order only.",
        "",
        "| setting | q | gain set | feasible trials | nominal RMSE | P(finished) "
        "| P(held) [Wilson 95 %] | median RMSE of the finished [95 %] (5-95 %) "
        "| median TV(u) [95 %] [N·m/s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for setting, by_order in record["tables"].items():
        sets = gain_sets(by_order)
        for tag, e in by_order.items():
            head = (
                f"| {setting} | {e['q']:.2f} | {sets.get(tag, '—')} | "
                f"{e['feasible_trials']}/{b['trials'][tag]} |"
            )
            if "mc" not in e:
                lines.append(head + " no feasible trial |||||")
                continue
            s = e["mc"]
            lines.append(
                f"{head} {e['nominal_rmse']:.5f} | {s['finished']}/{s['samples']} = "
                f"{s['finished'] / s['samples']:.2f} | {s['held']}/{s['samples']} = "
                f"{s['p_held']:.2f}{_ci(s['wilson95'], '{:.2f}')} | {_medians(s)} |"
            )
    if any("equal_gains" in e for t in record["tables"].values() for e in t.values()):
        lines += ["", *_equal_gains_lines(record)]
    return lines


def _medians(s: dict[str, Any]) -> str:
    """The median RMSE and TV(u) cells of a sweep row (``order_summary``), '—' if none ran."""
    r, v = s["rmse"], s["tv_u"]
    rmse = f"{r['median']:.5f}{_ci(r['ci95'])} ({r['q05']:.4f}-{r['q95']:.4f})" if r else "—"
    return rmse + " | " + (f"{v['median']:.1f}{_ci(v['ci95'], '{:.1f}')}" if v else "—")


def _equal_gains_lines(record: dict[str, Any]) -> list[str]:
    """The sweep at equal gains: the warm start's gains, untuned, at every order."""
    lines = [
        f"At equal gains: the warm start's gains ({record['warm_start']['scenario']}: c, β, Γ, "
        "σ) at every order, untuned, on the same plants. A difference between two of these "
        "rows is the order's alone.",
        "",
        "| setting | q | P(finished) [Wilson 95 %] | P(held) [Wilson 95 %] "
        "| median RMSE of the finished [95 %] (5-95 %) | median TV(u) [95 %] [N·m/s] |",
        "|---|---|---|---|---|---|",
    ]
    for setting, by_order in record["tables"].items():
        for e in by_order.values():
            s = e.get("equal_gains")
            if s is None:
                continue
            lines.append(
                f"| {setting} | {e['q']:.2f} | {s['finished']}/{s['samples']} = "
                f"{s['p_finished']:.2f}{_ci(s['finished_wilson95'], '{:.2f}')} | "
                f"{s['held']}/{s['samples']} = {s['p_held']:.2f}{_ci(s['wilson95'], '{:.2f}')} | "
                f"{_medians(s)} |"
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
        done = np.array([e["mc"]["finished"] / e["mc"]["samples"] for e in es])
        axes[0].plot(q, done, "s--", color=f"C{k}", mfc="none", label=f"{setting}: P(finished)")
        _equal_gains_points(axes, setting, by_order, k, shift)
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
    axes[0].set_ylabel("P(held); dashed: P(finished)")
    axes[1].set_ylabel("median RMSE, finished runs [rad]")
    axes[2].set_ylabel("median TV(u) [N·m/s]")
    axes[2].set_xlabel("q = q_filter = q_adapt")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="small")
    return fig


def _equal_gains_points(
    axes: Any, setting: str, by_order: dict[str, Any], k: int, shift: float
) -> None:
    """The sweep at equal gains (``equal_gains``) as dotted lines of open markers."""
    es = [e for e in by_order.values() if "equal_gains" in e]
    if not es:
        return
    q = np.array([e["q"] for e in es]) + shift
    style = {"color": f"C{k}", "linestyle": ":", "marker": "D", "mfc": "none"}
    label = f"{setting}: equal gains"
    axes[0].plot(q, [e["equal_gains"]["p_held"] for e in es], **style, label=label)
    for ax, key in ((axes[1], "rmse"), (axes[2], "tv_u")):
        ok = [i for i, e in enumerate(es) if e["equal_gains"][key]]
        if ok:
            med = [es[i]["equal_gains"][key]["median"] for i in ok]
            ax.plot(q[ok], med, **style, label=label)


def steady_state_figure(record: dict[str, Any]) -> Figure:
    """Each ranked metric's held-out mean per controller, 95 % error bars, a row per setting."""
    tables = record["tables"]
    keys = list(RANK_LABELS)
    fig = Figure(figsize=(3.0 * len(keys), 3.0 * len(tables)), layout="constrained")
    axes = np.atleast_2d(fig.subplots(len(tables), len(keys)))
    for row, (setting, t) in zip(axes, tables.items(), strict=True):
        for ax, key in zip(row, keys, strict=True):
            by = t["ranked"][key]["by_controller"]
            names = [n for n, m in by.items() if m is not None]
            mean = np.array([by[n]["mean"] for n in names])
            lo, hi = (np.array([by[n]["ci95"][j] for n in names]) for j in (0, 1))
            ax.errorbar(range(len(names)), mean, yerr=[mean - lo, hi - mean], fmt="o", capsize=3)
            ax.set_xticks(range(len(names)), names)
            ax.set_title(f"{setting}: {RANK_LABELS[key][0]}", fontsize="small")
            ax.grid(True, alpha=0.3)
    fig.suptitle(
        f"Held-out means over the finished runs, 95 % bootstrap ({record['budget']['heldout']} "
        "plants; after settling: t ≥ 2 s)"
    )
    return fig


def committed_markdown(docs: Path) -> dict[str, str]:
    """The tables of ``docs/*.md`` from the committed records beside them (``*.json``).

    ``fair_table2.md`` (with the steady state of ``fair_table2_steady.json`` when that
    file is there), ``fair_table2_steady.md``, ``order_sweep.md`` and ``ablations.md``;
    file name → text.
    """

    def read(stem: str) -> dict[str, Any] | None:
        path = docs / f"{stem}.json"
        return json.loads(path.read_text()) if path.is_file() else None

    fair, steady, sweep = read("fair_table2"), read("fair_table2_steady"), read("order_sweep")
    out = {}
    if fair is not None:
        out["fair_table2.md"] = "\n".join(fair_table2_markdown(fair, steady)) + "\n"
    if steady is not None:
        out["fair_table2_steady.md"] = "\n".join(steady_state_markdown(steady)) + "\n"
    if sweep is not None:
        out["order_sweep.md"] = "\n".join(order_sweep_markdown(sweep)) + "\n"
    ablations = read("ablations")
    if ablations is not None:
        out["ablations.md"] = "\n".join(ablations_markdown(ablations)) + "\n"
    return out
