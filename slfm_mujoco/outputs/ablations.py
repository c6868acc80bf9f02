"""The ablation study's tables and figure, from its ``study.json``.

:func:`ablations_markdown`: per variant, P(held), then per ranked metric the mean with its
bootstrap 95 % and the paired difference to the design as tuned; :func:`ablations_figure`:
each variant's paired difference in the whole-run and the settled RMSE, with its interval
(:mod:`slfm_mujoco.studies.ablations`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from slfm_mujoco.studies.fair_table2 import RANKED


def _ci(entry: dict[str, Any] | None, fmt: str = "{:.5f}") -> str:
    if entry is None:
        return "—"
    lo, hi = entry["ci95"]
    return f"{fmt.format(entry['mean'])} [{fmt.format(lo)}, {fmt.format(hi)}]"


def ablations_markdown(record: dict[str, Any]) -> list[str]:
    """The variants beside the design: constraints, each metric and its paired difference."""
    t, b = record["tables"], record["budget"]
    variants = record["variants"]
    lines = [
        f"Ablations (`{record['command']}`): the proposed design with its committed "
        f"{record['setting']} tuning on `{record['scenario']}`, as tuned and with one "
        f"ingredient off (nothing retuned), on the first {b['heldout']} held-out plants of "
        f"the fair Table 2 (seed {b['seeds']['heldout']}), paired; means over finished runs "
        "with bootstrap 95 %, differences variant − design.",
        "",
        "| variant | what | P(held) | finished | nominal RMSE [rad] | nominal held |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, h in t["heldout"].items():
        what = "as tuned" if name == "proposed" else variants[name]["what"]
        lo, hi = h["wilson95"]
        nominal = t["nominal"][name]
        rmse = "—" if nominal["rmse"] is None else f"{nominal['rmse']:.5f}"
        lines.append(
            f"| {name} | {what} | {h['p_held']:.3f} [{lo:.3f}, {hi:.3f}] | "
            f"{h['finished']}/{h['samples']} | {rmse} | {nominal['constraints_satisfied']} |"
        )
    for key, title in RANKED.items():
        ranked = t["ranked"][key]
        lines += [
            "",
            f"**{title}**",
            "",
            "| variant | mean [95 %] | − design [95 %] | design better in |",
            "| --- | --- | --- | --- |",
        ]
        for name, mean in ranked["by_controller"].items():
            paired = ranked["paired_vs_proposed"].get(name)
            better = "—" if paired is None else f"{paired['base_better_in']}/{paired['n']}"
            diff = "—" if name == "proposed" else _ci(paired)
            lines.append(f"| {name} | {_ci(mean)} | {diff} | {better} |")
    return lines


def ablations_figure(record: dict[str, Any]) -> Figure:
    """Each variant's paired RMSE difference to the design (whole run, settled), 95 %.

    A variant with no finished run has no difference: it is named at zero instead.
    """
    ranked = record["tables"]["ranked"]
    panels = (("rmse", "whole run"), ("rmse_after_settle", "after settling"))
    names = list(ranked["rmse"]["paired_vs_proposed"])
    fig = Figure(figsize=(10.0, 0.6 * len(names) + 2.0), layout="constrained")
    axes = fig.subplots(1, len(panels), sharey=True)
    y = np.arange(len(names))
    for ax, (key, what) in zip(axes, panels, strict=True):
        paired = [ranked[key]["paired_vs_proposed"].get(n) for n in names]
        mean = np.array([np.nan if p is None else p["mean"] for p in paired])
        lo = np.array([np.nan if p is None else p["mean"] - p["ci95"][0] for p in paired])
        hi = np.array([np.nan if p is None else p["ci95"][1] - p["mean"] for p in paired])
        ax.errorbar(mean, y, xerr=[lo, hi], fmt="o", capsize=3, color="C0")
        for k, p in enumerate(paired):
            if p is None:
                ax.text(0.0, k, "  no run finished", va="center", color="C3", fontsize="small")
        ax.axvline(0.0, color="0.4", linewidth=0.8)
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))
        ax.set_xlabel(f"RMSE {what}: variant − design [rad]")
        ax.grid(True, alpha=0.3)
    axes[0].set_yticks(y, names)
    axes[0].invert_yaxis()
    fig.suptitle(
        f"Ablations of the proposed design, paired on {record['budget']['heldout']} plants "
        "(95 % bootstrap)"
    )
    return fig
