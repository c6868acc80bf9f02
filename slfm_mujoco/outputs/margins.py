"""The margins study's table, from its ``study.json`` (:mod:`slfm_mujoco.studies.margins`).

One row per controller: the largest extra delay [samples] and the range of the command's
gain factor with every constraint held, each with the bracket the bisection ended on; for
LQR a second table of its linearization's margins (spectral radius below 1).
"""

from __future__ import annotations

from typing import Any


def _delay(entry: dict[str, Any]) -> str:
    if entry["at_limit"]:
        return f"≥ {entry['extra_delay']}"
    return f"{entry['extra_delay']} (fails at {entry['first_failed']})"


def _gain(entry: dict[str, Any], above: bool) -> str:
    if entry["at_limit"]:
        return f"{'≥' if above else '≤'} {entry['held']:.3g}"
    return f"{entry['held']:.3g} (fails at {entry['failed']:.3g})"


def margins_markdown(record: dict[str, Any]) -> list[str]:
    """The simulated margins per controller, then LQR's linear ones."""
    budget = record["budget"]
    lo, hi = budget["gain_bracket"]
    lines = [
        f"Margins (`{record['command']}`, {record.get('wall_s', '?')} s): every controller on "
        f"the nominal `{record['scenario']}` plant (its delay {record['base_delay']} sample), "
        "proposed, DSC, SMC, LQR with their committed rig tuning (fair Table 2), MPC with the "
        "file's weights, RL with its committed policy. Held: status ok and every constraint "
        "|x_i| < k_ci(t) of the true state throughout. Bisection: the extra delay over "
        f"[0, {budget['max_extra_delay']}] samples, the gain factor k on the command "
        f"geometrically over [{lo:g}, 1] and [1, {hi:g}] to a ratio of "
        f"1 + {budget['gain_tolerance']:g}; it takes held to change once on each side.",
        "",
        "| controller | held at e = 0, k = 1 | largest extra delay [samples] | smallest k "
        "| largest k | runs |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    tables = record["tables"]["controllers"]
    for name, t in tables.items():
        if t["nominal_held"]:
            row = f"{_delay(t['delay'])} | {_gain(t['gain_low'], False)} | "
            row += f"{_gain(t['gain_high'], True)}"
        else:
            row = "— | — | —"
        lines.append(
            f"| {name} | {'yes' if t['nominal_held'] else 'no'} | {row} | {len(t['runs'])} |"
        )
    lin = tables.get("lqr", {}).get("linear")
    if lin:
        gains = lin["stable_gains"]
        span = "none" if gains is None else f"[{gains[0]:.4g}, {gains[1]:.4g}]"
        inside = tables["lqr"].get("inside_linear", {})
        radius = ", ".join(f"{r:.4f}" for r in lin["radius_by_delay"])
        lines += [
            "",
            "LQR's linearization: the delayed model of the rig (`mpc.delayed_model`, the held "
            "inputs as states) in closed loop with u = −k K x on the exact state "
            f"(K = {', '.join(f'{v:.4g}' for v in lin['K'])}).",
            "",
            "| spectral radius at e = 0, k = 1 | stable k (e = 0) | largest stable delay "
            "(total) [samples] | simulated inside linear |",
            "| --- | --- | --- | --- |",
            f"| {lin['radius_nominal']:.5f} | {span} | {lin['largest_stable_delay']} | "
            + (", ".join(f"{k}: {'yes' if v else 'no'}" for k, v in inside.items()) or "—")
            + " |",
            "",
            f"Spectral radius at k = 1 for a total delay of 0, 1, 2, … samples: {radius}.",
        ]
    return lines
