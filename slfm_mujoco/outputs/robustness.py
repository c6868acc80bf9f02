"""The robustness study's table and figure, from its ``study.json``.

:func:`robustness_markdown`: per condition, one row per controller (P(held) with Wilson's
95 %, P(finished), whole-run and after-settling RMSE with their bootstrap 95 %, torques);
:func:`robustness_figure`: P(held) against the condition, one line per controller, with
its interval as error bars (:mod:`slfm_mujoco.studies.robustness`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from slfm_mujoco.outputs.plotting import COLORS


def _f(v: float | None, fmt: str = "{:.5f}") -> str:
    return "—" if v is None else fmt.format(v)


def _mean_ci(entry: dict[str, Any]) -> str:
    if entry["mean"] is None:
        return "—"
    lo, hi = entry["ci95"]
    return f"{entry['mean']:.5f} [{lo:.5f}, {hi:.5f}]"


def robustness_markdown(record: dict[str, Any]) -> list[str]:
    """One table per condition, a row per controller."""
    budget = record["budget"]
    tuned = list(record.get("tuned", {}))
    untuned = [c for c in record.get("controllers", []) if c not in tuned and c != "rl"]
    lines = [
        f"Robustness (`{record['command']}`): every controller on `{record['scenario']}`, "
        f"{budget['samples']} plants a condition (seed {budget['seed']}, the same plants "
        f"for every controller); {', '.join(tuned) or 'none'} with their committed rig "
        "tuning (fair Table 2)"
        + (f", {', '.join(untuned)} with the file's weights" if untuned else "")
        + " and RL with its policy trained on table1-rig"
        + (" (neither tuned for this reference)" if untuned else "")
        + ". RMSE [rad] over the runs that finished, 95 % bootstrap intervals; P(held) "
        "with Wilson's 95 %.",
        "",
    ]
    for name, by_controller in record["tables"]["conditions"].items():
        lines += [
            f"**{name}**: {record['conditions'][name]['description']}",
            "",
            "| controller | P(held) | P(finished) | RMSE | RMSE after settling | peak τ [N·m] "
            "| RMS τ [N·m] |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for controller, s in by_controller.items():
            lo, hi = s["wilson95"]
            peak = _f(s["peak_applied_torque_max"], "{:.2f}")
            lines.append(
                f"| {controller} | {s['p_held']:.3f} [{lo:.3f}, {hi:.3f}] | "
                f"{s['p_finished']:.3f} | {_mean_ci(s['rmse'])} | "
                f"{_mean_ci(s['rmse_after_settle'])} | {peak} "
                f"| {_f(s['rms_applied_torque_mean'], '{:.3f}')} |"
            )
        lines.append("")
    return lines


def robustness_figure(record: dict[str, Any]) -> Figure:
    """P(every constraint held) against the condition, a line per controller."""
    conditions = record["tables"]["conditions"]
    names = list(conditions)
    controllers = list(next(iter(conditions.values()))) if names else []
    fig = Figure(figsize=(max(7.0, 0.9 * len(names) + 2.0), 4.2), layout="constrained")
    ax = fig.subplots()
    x = np.arange(len(names))
    for k, controller in enumerate(controllers):
        s = [conditions[n][controller] for n in names]
        p = np.array([e["p_held"] for e in s])
        lo = p - np.array([e["wilson95"][0] for e in s])
        hi = np.array([e["wilson95"][1] for e in s]) - p
        ax.errorbar(
            x + 0.06 * (k - len(controllers) / 2),
            p,
            yerr=[lo, hi],
            marker="o",
            capsize=3,
            color=COLORS.get(controller, f"C{k}"),
            label=controller,
        )
    ax.set_xticks(x, names, rotation=20)
    ax.set_ylim(-0.03, 1.03)
    ax.set_ylabel("P(every constraint held)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower left", fontsize="small")
    ax.set_title(f"Robustness on {record['scenario']}, {record['budget']['samples']} plants each")
    return fig
