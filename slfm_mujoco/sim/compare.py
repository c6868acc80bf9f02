"""Every registered controller on one plant, and the table beside the paper's Table 2."""

from __future__ import annotations

from pathlib import Path

from slfm_mujoco.control import CONTROLLERS
from slfm_mujoco.sim.closed_loop import simulate
from slfm_mujoco.sim.trace import METRICS_FILE, atomic_path, write_json

COMPARE_FILE = "compare.json"
TABLE_FILE = "table2.md"


def compare(scenario, plant: str, segments: int | None, progress: bool) -> dict:
    """Run every registered controller on ``plant``; return {name: RunResult}."""
    results = {name: simulate(scenario, plant, name, segments=segments, progress=progress)
               for name in CONTROLLERS}
    return results


def _fmt(value: float | None) -> str:
    return "—" if value is None else f"{value:.5f}"


def table_markdown(metrics: dict[str, dict], paper: dict) -> str:
    """Markdown table per controller: errors, late errors, applied torque, saturation.

    RMSE and max |S1| stand beside the paper's values; the late ones are over t ≥ 2 s.
    """
    lines = ["| controller | RMSE of S1 [rad] | paper RMSE | max abs S1 [rad] | paper max "
             "| max abs S1, t ≥ 2 s | max abs x3, t ≥ 2 s | peak applied u [N·m] "
             "| saturated | constraints | status |", "|---" * 11 + "|"]
    for name, m in metrics.items():
        ref = paper.get(name, {})
        lines.append(f"| {name} | {_fmt(m['rmse'])} | {_fmt(ref.get('rmse'))} | "
                     f"{_fmt(m['max_abs_error'])} | {_fmt(ref.get('max_abs_error'))} | "
                     f"{_fmt(m['max_abs_error_after_2s'])} | "
                     f"{_fmt(m['max_abs_tip_deflection_after_2s'])} | "
                     f"{_fmt(m['peak_applied_torque'])} | {_fmt(m['saturation_fraction'])} | "
                     f"{'satisfied' if m['constraints_satisfied'] else 'violated'} | "
                     f"{m['status']} |")
    return "\n".join(lines) + "\n"


def write_compare(out: Path, scenario, plant: str, results: dict) -> tuple[dict, str]:
    """Write OUT/NAME/{trace.npz,metrics.json}, compare.json and table2.md; (metrics, table)."""
    metrics = {name: r.metrics for name, r in results.items()}
    for name, r in results.items():
        r.trace.save(out / name)
        write_json(out / name / METRICS_FILE, r.metrics)
    write_json(out / COMPARE_FILE, {"controllers": metrics, "paper": scenario.paper,
                                    "scenario": scenario.name, "plant": plant})
    table = table_markdown(metrics, scenario.paper)
    with atomic_path(out / TABLE_FILE) as tmp:
        Path(tmp).write_text(table)
    return metrics, table
