"""The tuning-seed study's tables and figure, from its ``study.json``.

:func:`tuning_seeds_markdown`: per seed and controller the held-out whole-run and settled
RMSE with their bootstrap 95 % and P(held), each seed's ranking, and which orderings survive
every seed; :func:`tuning_seeds_figure`: each controller's held-out means per seed, with
their intervals (:mod:`slfm_mujoco.studies.tuning_seeds`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

LABELS = {"rmse": "RMSE, whole run [rad]", "rmse_after_settle": "RMSE after settling [rad]"}
"""The ranked metrics' titles."""


def _ci(entry: dict[str, Any] | None) -> str:
    if not entry:
        return "—"
    lo, hi = entry["ci95"]
    return f"{entry['mean']:.5f} [{lo:.5f}, {hi:.5f}]"


def tuning_seeds_markdown(record: dict[str, Any]) -> list[str]:
    """Per seed the held-out results and ranking; the orderings that survive every seed."""
    b, t = record["budget"], record["tables"]
    lines = [
        f"Tuning seeds (`{record['command']}`): the fair Table 2's {record['setting']} search "
        f"({b['trials']} TPE trials, worst of {b['noise_seeds']} noise seeds, goals as limits) "
        f"for each tuning seed {', '.join(map(str, b['seeds']))}; each tuned file on the first "
        f"{b['heldout']} held-out plants of the fair Table 2 (seed {b['heldout_seed']}), the "
        "same plants for every controller and seed. Seed 0 of the fair Table 2's designs is "
        "its committed tuning (rerun, not retuned). Means over finished runs, bootstrap 95 %.",
        "",
        "| seed | controller | feasible trials | objective [rad] | P(held) | held-out RMSE "
        "[95 %] | after settling [95 %] |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for seed, s in t["seeds"].items():
        for name, e in s["controllers"].items():
            h = e.get("heldout")
            objective = f"{e['objective']:.5f}" if "objective" in e else "no feasible trial"
            held = f"{h['held']}/{h['samples']}" if h else "—"
            mark = " (committed)" if e.get("committed") else ""
            lines.append(
                f"| {seed} | {name}{mark} | {e['feasible_trials']} | {objective} | {held} | "
                f"{_ci(h and h['rmse'])} | {_ci(h and h['rmse_after_settle'])} |"
            )
    lines += ["", "Rankings, best first:", ""]
    for seed, s in t["seeds"].items():
        ranks = "; ".join(f"{LABELS[m]}: {' < '.join(r)}" for m, r in s["ranking"].items())
        lines.append(f"- {seed}: {ranks}")
    for metric, pairs in t["orderings"].items():
        lines += [
            "",
            f"**{LABELS[metric]}**: b − a per seed, paired on the plants both finished "
            "(mean [95 %]); an ordering survives when every seed's interval is on one side of 0.",
            "",
            "| a | b | " + " | ".join(t["seeds"]) + " | better in every seed |",
            "| --- | --- | " + " | ".join("---" for _ in t["seeds"]) + " | --- |",
        ]
        for p in pairs:
            cells = [
                f"{d['mean']:+.5f} [{d['ci95'][0]:+.5f}, {d['ci95'][1]:+.5f}]" if d else "—"
                for d in p["b_minus_a"].values()
            ]
            lines.append(
                f"| {p['a']} | {p['b']} | {' | '.join(cells)} | "
                f"{p['better_in_every_seed'] or 'none (not settled)'} |"
            )
    return lines


def tuning_seeds_figure(record: dict[str, Any]) -> Figure:
    """Each controller's held-out mean per seed, whole run and settled, 95 % error bars."""
    seeds = record["tables"]["seeds"]
    names = list(record["controllers"])
    fig = Figure(figsize=(9.0, 3.6))
    axes = fig.subplots(1, len(LABELS))
    for ax, (metric, label) in zip(axes, LABELS.items(), strict=True):
        for k, (seed, s) in enumerate(seeds.items()):
            x, mean, lo, hi = [], [], [], []
            for i, name in enumerate(names):
                h = s["controllers"].get(name, {}).get("heldout")
                if h and h[metric]:
                    x.append(i + 0.12 * (k - (len(seeds) - 1) / 2))
                    mean.append(h[metric]["mean"])
                    lo.append(h[metric]["mean"] - h[metric]["ci95"][0])
                    hi.append(h[metric]["ci95"][1] - h[metric]["mean"])
            ax.errorbar(x, mean, yerr=[lo, hi], fmt="o", capsize=2, label=seed)
        ax.set_xticks(np.arange(len(names)), names)
        ax.set_title(label, fontsize="small")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small", title="tuning seed")
    fig.suptitle("Held-out means per tuning seed (the fair Table 2's rig search)")
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.12, top=0.85, wspace=0.25)
    return fig
