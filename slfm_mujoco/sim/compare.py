"""Every registered controller on one plant, and the table beside the paper's Table 2."""

from __future__ import annotations

from pathlib import Path

from slfm_mujoco.control import check_controller, feedback_controllers
from slfm_mujoco.sim.run_dir import save_run
from slfm_mujoco.sim.trace import atomic_path, write_json

COMPARE_FILE = "compare.json"


def compare(
    scenario,
    plant: str,
    segments: int | None = None,
    progress: bool = False,
    names: list[str] | None = None,
) -> dict:
    """Run the controllers ``names`` (default: every registered feedback one) on ``plant``.

    Returns:
        {name: RunResult}.
    """
    from slfm_mujoco.sim.closed_loop import simulate  # the engine, once the names are good

    names = list(feedback_controllers()) if not names else names
    for name in names:
        check_controller(name)
    return {
        name: simulate(scenario, plant, name, segments=segments, progress=progress)
        for name in names
    }


def _fmt(value: float | None, digits: int = 5) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def table_markdown(metrics: dict[str, dict], paper: dict) -> str:
    """Markdown table per controller, one row each.

    RMSE and max |S1| stand beside the paper's values; the late ones (RMSE, max |S1| and
    |x3|) are over t ≥ the settling time (``settle_time``); the start-up: the time [s] from
    which |S1| ≤ 0.02 rad to the end and the overshoot [rad]; peak |x3| over the whole run;
    the applied torque and the fraction of saturated updates (rig).
    """
    settle = {m.get("settle_time") for m in metrics.values()} - {None}
    after = f"after {settle.pop():g} s" if len(settle) == 1 else "after settling"
    lines = [
        "| controller | RMSE of S1 [rad] | paper RMSE | max abs S1 [rad] | paper max "
        f"| RMSE of S1 {after} [rad] | max abs S1 {after} [rad] | in ±0.02 rad from [s] "
        f"| overshoot [rad] | max abs x3 {after} [rad] "
        "| peak abs x3 [rad] | peak applied u [N·m] | saturated | constraints | status |",
        "|---" * 15 + "|",
    ]
    for name, m in metrics.items():
        ref = paper.get(name, {})
        lines.append(
            f"| {name} | {_fmt(m['rmse'])} | {_fmt(ref.get('rmse'))} | "
            f"{_fmt(m['max_abs_error'])} | {_fmt(ref.get('max_abs_error'))} | "
            f"{_fmt(m.get('rmse_after_settle'))} | "
            f"{_fmt(m.get('max_abs_error_after_settle'))} | "
            f"{_fmt(m.get('band_entry_time'), 3)} | {_fmt(m.get('overshoot'), 4)} | "
            f"{_fmt(m.get('max_abs_tip_deflection_after_settle'))} | "
            f"{_fmt(m.get('max_abs_tip_deflection'), 4)} | "
            f"{_fmt(m['peak_applied_torque'])} | {_fmt(m['saturation_fraction'])} | "
            f"{'satisfied' if m['constraints_satisfied'] else 'violated'} | "
            f"{m['status']} |"
        )
    return "\n".join(lines) + "\n"


def table_file(scenario_name: str) -> str:
    """Name of the comparison table of a scenario, ``compare-NAME.md``."""
    return f"compare-{scenario_name}.md"


def write_compare(
    out: Path, scenario, plant: str, results: dict, full_trace: bool = False
) -> tuple[dict, str]:
    """Write OUT/NAME/{trace.npz,metrics.json}, compare.json and compare-SCENARIO.md.

    ``out`` is a staging directory of :class:`~slfm_mujoco.sim.run_dir.RunDirectory` (or a
    folder inside one); ``full_trace``: the traces' full format (:func:`save_run`).

    Returns:
        (metrics by controller, the Markdown table).
    """
    metrics = {name: save_run(out / name, r, full_trace) for name, r in results.items()}
    write_json(
        out / COMPARE_FILE,
        {
            "controllers": metrics,
            "paper": scenario.paper,
            "scenario": scenario.name,
            "plant": plant,
        },
    )
    table = table_markdown(metrics, scenario.paper)
    with atomic_path(out / table_file(scenario.name)) as tmp:
        Path(tmp).write_text(table)
    return metrics, table
