"""``slfm reproduce``: every run, figure and table of the paper and of our corrections.

Stages (each writes under ``OUT/`` and returns a JSON summary; independent ones run in
worker processes):

===================  =====================================================================
stage                what it does
===================  =====================================================================
table1-printed       Table 1 as printed (``form = printed``) on the fractional plant: it
                     stops at t = 0; the report says where and why
table1-tuned-PLANT   ``table1-tuned``, proposed, on mujoco, fractional, integer; Figs. 4-12
table2-printed-P     ``slfm compare`` of ``table2`` on mujoco and fractional; Figs. 4-14
table2-tuned-P       ``slfm compare`` of ``table2-tuned`` on mujoco and fractional
closed-loop          the three table1-tuned runs overlaid, with their differences
open-loop            :func:`~slfm_mujoco.sim.open_loop.open_loop_traces` on mujoco, integer,
                     fractional and the 10-segment beam, overlaid, with their differences
beam                 beam frequencies against N (figure, errors, orders) and table1-tuned
                     in closed loop on the 10-segment beam
video                :func:`~slfm_mujoco.outputs.render.render_video` of the table1-tuned MuJoCo
                     run, and one frame as PNG
rig-table1           ``slfm compare`` of ``table1-rig`` on mujoco (every controller on the
                     rig: torque limit, sensors, delay, link damping), with the rig figures
rig-quanser          every controller on ``quanser-rig`` (SRV02 DC motor at ±10 V, 500 Hz)
video-plants         model vs physics: the table1-tuned runs of mujoco, fractional and integer
                     in one scene, with the strip chart (``plants.mp4``)
video-controllers    proposed, DSC and SMC on table2-tuned MuJoCo in one scene, with the
                     strip chart (``controllers.mp4``)
===================  =====================================================================

Then ``OUT/report.md`` shows it all beside the paper's numbers. Nothing downstream of a
run re-simulates: figures, tables and the video read the saved traces.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import multiprocessing
import os
import sys
import time
import traceback
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

import numpy as np

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.sim.trace import METRICS_FILE, Trace, atomic_path, write_json

REPORT_FILE = "report.md"
SUMMARY_FILE = "reproduce.json"
VIDEO_FILE = "arm.mp4"
FRAME_FILE = "arm_frame.png"
FRAME_TIME = 0.5
"""Fraction of the video run's span at which the README frame is taken."""
COMPARISON_VIDEOS = {
    "plants": ("table1-tuned", ("mujoco", "fractional", "integer"),
               "model vs physics: table1-tuned, proposed, on each plant"),
    "controllers": ("table2-tuned/mujoco", ("proposed", "dsc", "smc"),
                    "controllers: table2-tuned on MuJoCo"),
}
"""Comparison video name → (folder under OUT, its run folders = legend labels, title)."""
COMPARISON_OPTIONS = {"width": 480, "height": 360, "fps": 15.0, "samples": 0, "panel": True}
"""Size and speed of the comparison videos: small, no anti-aliasing, so that both fit in
the job's time budget with a software OpenGL (``scripts/bench_render.py``)."""
COMPARISON_SECONDS = 5.0
"""Span of the comparison videos [s] from t = 0: the transient and two periods of y_d."""

QUICK_OVERRIDES = {"simulation.t_end": 2.0}
"""What ``--quick`` sets on every scenario."""

CLOSED_LOOP_PLANTS = ("mujoco", "fractional", "integer")
COMPARE_PLANTS = ("mujoco", "fractional")
BEAM_SEGMENTS = 10

TRACKING_CLAIM = 0.02
"""Paper: |y − y_d| < 0.02 rad (abstract, Section 5) [rad]."""
DEFLECTION_CLAIM = 0.045
"""Paper: |α| = |x3| < 0.045 rad [rad]."""


# -- stages (run in workers: module-level functions of plain arguments) ----------------------

def _scenario(name: str, overrides: dict[str, Any]):
    from slfm_mujoco.sim.scenario import load_scenario

    return load_scenario(name, overrides)


def _save_run(result, run_dir: Path) -> dict:
    result.trace.save(run_dir)
    write_json(run_dir / METRICS_FILE, result.metrics)
    return result.metrics


def _rel(path: Path, out: Path) -> str:
    return path.relative_to(out).as_posix()


def stage_table1_printed(out: Path, overrides: dict[str, Any]) -> dict:
    """Table 1 as printed on the fractional plant, and its figures."""
    from slfm_mujoco.outputs.figures import plot_run
    from slfm_mujoco.sim.closed_loop import simulate

    scenario = _scenario("table1", overrides)
    run_dir = out / "table1-printed" / "fractional"
    metrics = _save_run(simulate(scenario, "fractional", "proposed", form="printed"), run_dir)
    figs = plot_run(run_dir)
    return {"metrics": {"fractional": metrics}, "figures": [_rel(p, out) for p in figs],
            "diagnosis": printed_diagnosis(scenario)}


def stage_table1_tuned(out: Path, overrides: dict[str, Any], plant: str) -> dict:
    """``table1-tuned``, proposed, on one plant, and its figures."""
    from slfm_mujoco.outputs.figures import plot_run
    from slfm_mujoco.sim.closed_loop import simulate

    scenario = _scenario("table1-tuned", overrides)
    run_dir = out / "table1-tuned" / plant
    metrics = _save_run(simulate(scenario, plant, "proposed"), run_dir)
    figs = plot_run(run_dir)
    return {"metrics": {plant: metrics}, "figures": [_rel(p, out) for p in figs]}


def stage_compare(out: Path, overrides: dict[str, Any], scenario_name: str, plant: str,
                  folder: str) -> dict:
    """What ``slfm compare --scenario NAME --plant PLANT --out DIR`` writes, and the figures."""
    from slfm_mujoco.outputs.figures import plot_run
    from slfm_mujoco.sim.compare import compare, write_compare

    scenario = _scenario(scenario_name, overrides)
    run_dir = out / folder / plant
    metrics, table = write_compare(run_dir, scenario, plant, compare(scenario, plant, None, False))
    figs = plot_run(run_dir)
    extra = {}
    if scenario_name == "table2":
        extra["diagnosis"] = printed_diagnosis(scenario)
    return {"metrics": metrics, "paper": scenario.paper, "table": table,
            "figures": [_rel(p, out) for p in figs], **extra}


def _overlay(traces: dict[str, Trace], fig_dir: Path, title: str) -> tuple[list[Path], dict]:
    """plants.png and plants_differences.{json,md}, as figures.plot_run names them."""
    from slfm_mujoco.outputs.figures import (
        difference_table,
        format_difference_table,
        plant_overlay_figure,
        save_figure,
    )

    written = [save_figure(plant_overlay_figure(traces, "mujoco", title=title),
                           fig_dir / "plants.png")]
    try:
        table = difference_table(traces, "mujoco")
    except SlfmError as exc:  # e.g. a run that stopped at once: no common span
        return written, {"error": str(exc)}
    written.append(write_json(fig_dir / "plants_differences.json",
                              {"reference": "mujoco", "differences": table}))
    md = fig_dir / "plants_differences.md"
    with atomic_path(md) as tmp:
        Path(tmp).write_text(format_difference_table(table, "mujoco") + "\n")
    written.append(md)
    return written, table


def stage_closed_loop(out: Path, overrides: dict[str, Any]) -> dict:
    """The table1-tuned runs of the three plants overlaid, with their differences."""
    base = out / "table1-tuned"
    traces = {p: Trace.load(base / p) for p in CLOSED_LOOP_PLANTS}
    written, table = _overlay(traces, base / "figures", "Model vs physics, closed loop: "
                              "table1-tuned, proposed controller, on each plant")
    return {"figures": [_rel(p, out) for p in written if p.suffix == ".png"],
            "differences": table}


def stage_open_loop(out: Path, overrides: dict[str, Any]) -> dict:
    """The multisine torque into MuJoCo, the integer and fractional models and the beam."""
    from slfm_mujoco.sim.open_loop import OPEN_LOOP_PLANTS, open_loop_traces

    scenario = _scenario("table1-tuned", overrides)
    traces = open_loop_traces(scenario, OPEN_LOOP_PLANTS, segments=BEAM_SEGMENTS)
    base = out / "open-loop"
    for name, tr in traces.items():
        tr.save(base / name)
    written, table = _overlay(traces, base / "figures", "Model vs physics, open loop: the "
                              f"same torque into each plant (beam N = {BEAM_SEGMENTS})")
    return {"figures": [_rel(p, out) for p in written if p.suffix == ".png"],
            "differences": table,
            "status": {k: tr.meta["status"] for k, tr in traces.items()},
            "duration": scenario.simulation.t_end}


BEAM_FREQUENCY_SEGMENTS = (2, 5, 10, 20, 40)
"""Segment counts of the beam-frequency figure."""


def stage_beam(out: Path, overrides: dict[str, Any]) -> dict:
    """Beam frequencies against N, and table1-tuned in closed loop on the N = 10 beam."""
    from slfm_mujoco.outputs.figures import beam_frequency_figure, save_figure
    from slfm_mujoco.plant.beam import BeamParams, frequency_table
    from slfm_mujoco.sim.closed_loop import simulate

    table = frequency_table(BeamParams.from_plant(), BEAM_FREQUENCY_SEGMENTS, 3)
    figure = save_figure(beam_frequency_figure(table), out / "beam" / "frequencies.png")
    scenario = _scenario("table1-tuned", overrides)
    metrics = _save_run(simulate(scenario, "beam", "proposed", segments=BEAM_SEGMENTS),
                        out / "beam" / "closed-loop")
    return {"figures": [_rel(figure, out)], **table.as_dict(), "metrics": metrics}


def stage_video(out: Path, overrides: dict[str, Any]) -> dict:
    """Video of the table1-tuned MuJoCo run (default size) and one frame as PNG."""
    from matplotlib.image import imsave

    from slfm_mujoco.outputs.render import render_frames, render_video

    trace = Trace.load(out / "table1-tuned" / "mujoco")
    stats = render_video(trace, out / VIDEO_FILE)
    when = float(trace.t[0] + FRAME_TIME * (trace.t[-1] - trace.t[0]))
    frame = render_frames(trace, [when], width=stats.width, height=stats.height)[0]
    with atomic_path(out / FRAME_FILE) as tmp:
        imsave(tmp, frame, format="png")
    return {"video": VIDEO_FILE, "frame": FRAME_FILE, "frame_time": when,
            "frames": stats.frames, "width": stats.width, "height": stats.height,
            "fps": stats.fps, "render_fps": stats.frames_per_second, "backend": stats.backend}


def stage_rig_quanser(out: Path, overrides: dict[str, Any]) -> dict:
    """Every registered controller on ``quanser-rig``, each with its figures."""
    from slfm_mujoco.control import CONTROLLERS
    from slfm_mujoco.outputs.figures import plot_run
    from slfm_mujoco.sim.closed_loop import simulate

    scenario = _scenario("quanser-rig", overrides)
    base = out / "rig-quanser"
    metrics = {name: _save_run(simulate(scenario, "mujoco", name), base / name)
               for name in CONTROLLERS}
    figs = plot_run(base)
    return {"metrics": metrics, "figures": [_rel(p, out) for p in figs],
            "voltage_limit": scenario.rig.voltage_limit}


def stage_comparison_video(out: Path, overrides: dict[str, Any], name: str) -> dict:
    """One video of several saved runs in one scene (:data:`COMPARISON_VIDEOS`), and a frame."""
    from matplotlib.image import imsave

    from slfm_mujoco.outputs.render import common_span, render_frames, render_video

    folder, runs, title = COMPARISON_VIDEOS[name]
    traces = [Trace.load(out / folder / run) for run in runs]
    start, end = common_span(traces)
    end = min(end, start + COMPARISON_SECONDS)
    video, frame_file = f"{name}.mp4", f"{name}_frame.png"
    stats = render_video(traces, out / video, start=start, end=end, labels=list(runs),
                         **COMPARISON_OPTIONS)
    when = start + FRAME_TIME * (end - start)
    options = {k: v for k, v in COMPARISON_OPTIONS.items() if k != "fps"}
    frame = render_frames(traces, [when], labels=list(runs), **options)[0]
    with atomic_path(out / frame_file) as tmp:
        imsave(tmp, frame, format="png")
    return {"video": video, "frame": frame_file, "frame_time": when, "title": title,
            "runs": list(runs), "frames": stats.frames, "width": stats.width,
            "height": stats.height, "fps": stats.fps, "render_fps": stats.frames_per_second,
            "backend": stats.backend, "start": stats.start, "end": stats.end}


@dataclasses.dataclass(frozen=True)
class Stage:
    """One unit of work: ``fn(out, overrides, *args) -> summary``, after ``after`` are done."""

    name: str
    title: str
    fn: Callable[..., dict]
    args: tuple = ()
    after: tuple[str, ...] = ()


def stages() -> list[Stage]:
    """Every stage in priority order: a free worker takes the first one whose inputs exist.

    Longest first so that two workers finish together; the arm video (the longest stage
    with a software OpenGL) right after the run it shows.
    """
    out = [Stage("table1-tuned-mujoco", "Table 1 tuned on mujoco", stage_table1_tuned,
                 ("mujoco",)),
           Stage("table2-tuned-mujoco", "Table 2 tuned on mujoco", stage_compare,
                 ("table2-tuned", "mujoco", "table2-tuned")),
           Stage("video", "video of the Table 1 tuned mujoco run", stage_video,
                 after=("table1-tuned-mujoco",))]
    out += [Stage(f"table2-tuned-{p}", f"Table 2 tuned on {p}", stage_compare,
                  ("table2-tuned", p, "table2-tuned")) for p in COMPARE_PLANTS if p != "mujoco"]
    out += [Stage(f"table1-tuned-{p}", f"Table 1 tuned on {p}", stage_table1_tuned, (p,))
            for p in CLOSED_LOOP_PLANTS if p != "mujoco"]
    out.append(Stage("rig-table1", "every controller on the table1-rig rig", stage_compare,
                     ("table1-rig", "mujoco", "rig-table1")))
    out.append(Stage("rig-quanser", "every controller on the Quanser rig", stage_rig_quanser))
    out.append(Stage("video-controllers", "comparison video of the controllers",
                     stage_comparison_video, ("controllers",), after=("table2-tuned-mujoco",)))
    out.append(Stage("video-plants", "comparison video of the plants", stage_comparison_video,
                     ("plants",), after=tuple(f"table1-tuned-{p}" for p in CLOSED_LOOP_PLANTS)))
    out.append(Stage("open-loop", "open loop on mujoco, integer, fractional, beam",
                     stage_open_loop))
    out += [Stage(f"table2-printed-{p}", f"Table 2 printed on {p}", stage_compare,
                  ("table2", p, "table2-printed")) for p in COMPARE_PLANTS]
    out.append(Stage("table1-printed", "Table 1 printed on fractional", stage_table1_printed))
    out.append(Stage("beam", f"beam frequencies, and Table 1 tuned on the N = {BEAM_SEGMENTS} "
                     "beam", stage_beam))
    out.append(Stage("closed-loop", "model vs physics, closed loop", stage_closed_loop,
                     after=tuple(f"table1-tuned-{p}" for p in CLOSED_LOOP_PLANTS)))
    return out


def _run_stage(stage: Stage, out: Path, overrides: dict[str, Any]) -> dict:
    """Run one stage; never raises (the failure is the summary), so the others go on."""
    began = time.perf_counter()
    try:
        summary = stage.fn(out, overrides, *stage.args)
        summary["ok"] = True
    except Exception as exc:  # a failed stage is reported, not fatal to the others
        first = " ".join(str(exc).split()) or type(exc).__name__
        summary = {"ok": False, "error": f"{type(exc).__name__}: {first}",
                   "traceback": traceback.format_exc()}
    summary["wall_time_s"] = time.perf_counter() - began
    return summary


# -- the printed design's failure, from the scenario's numbers -------------------------------

def printed_diagnosis(scenario) -> dict:
    """Numbers behind the printed design's failure at t = 0 (eq. 9 and Table 1 or 2)."""
    p = scenario.plant
    c1 = float(scenario.controllers["proposed"]["c"][0])
    s1 = float(scenario.x0[0] - scenario.reference.value(0.0))
    return {"k_s_over_j_l": p.k_s / p.j_l, "c1": c1, "S1_0": s1, "z1_0": -c1 * s1,
            "kc2_0": float(scenario.constraints.kc(0.0)[1])}


# -- the report -----------------------------------------------------------------------------

def _f(value: Any, digits: int = 4) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{value:.{digits}g}"


def _cell(text: Any) -> str:
    """Text for a Markdown table cell (a bare | would end the cell)."""
    return str(text).replace("|", "\\|")


def _check(value: float | None, bound: float) -> str:
    if value is None:
        return ""
    return "✅" if value < bound else "❌"


def _figure_block(paths: list[str], heading: str | None = None) -> list[str]:
    pngs = [p for p in paths if p.endswith(".png")]
    if not pngs:
        return []
    lines = [f"#### {heading or 'figures'} ({len(pngs)})", ""]
    for p in pngs:
        lines += [f"![{Path(p).stem}]({p})", f"`{p}`", ""]
    return lines


def _claims_rows(label: str, m: dict) -> list[str]:
    ratio = m.get("constraint_ratio") or []
    worst = max(ratio) if ratio else None
    all_in = m.get("constraints_satisfied")
    return [
        f"| {label} | {m['status']} | {_f(m.get('max_abs_error_after_2s'))} "
        f"{_check(m.get('max_abs_error_after_2s'), TRACKING_CLAIM)} | "
        f"{_f(m.get('max_abs_error'))} | "
        f"{_f(m.get('max_abs_tip_deflection_after_2s'))} "
        f"{_check(m.get('max_abs_tip_deflection_after_2s'), DEFLECTION_CLAIM)} | "
        f"{_f(m.get('max_abs_tip_deflection'))} | "
        f"{', '.join(_f(r, 3) for r in ratio) or '—'} {'✅' if all_in else '❌'} | "
        f"{_f(worst, 3)} |"
    ]


def _rig_rows(label: str, metrics: dict[str, dict]) -> list[str]:
    rows = []
    for ctrl, m in metrics.items():
        rows.append(f"| {label}, {ctrl} | {m['status']} | {_f(m['rmse'])} | "
                    f"{_f(m['max_abs_error_after_2s'])} | "
                    f"{_f(m['max_abs_tip_deflection_after_2s'])} | "
                    f"{'held' if m['constraints_satisfied'] else 'violated'} | "
                    f"{_f(m['saturation_fraction'], 3)} | {_f(m['peak_applied_torque'], 3)} | "
                    f"{_f(m['rms_applied_torque'], 3)} | {_f(m['total_variation_u'], 4)} |")
    return rows


def _rig_section(t1: dict, quanser: dict, ideal: dict) -> list[str]:
    """Report section: the controllers on table1-rig and quanser-rig beside the ideal rig."""
    lines = ["### The rig: saturation, sensors, delay, link damping", "",
             "`table1-rig`: Table 1's plant with a 5 N·m torque limit, the SRV02 encoder "
             "(4096 counts), a noisy 16-bit strain gauge, velocities from Quanser's "
             "high-pass filter, 1 kHz with one sample of delay, link damping ζ = 0.034. "
             "`quanser-rig`: the Quanser SRV02 + Rotary Flexible Link, its DC motor at ±10 V "
             "(torque C1·V − C2·θ̇ applied by MuJoCo), 500 Hz. The controllers see only "
             "the measurements; errors and constraints are of the true state "
             "(DESIGN.md §7). TV(u) is the total variation of the commanded "
             "torque per second (chatter).", "",
             "| run | status | RMSE [rad] | max \\|S1\\| after 2 s (< 0.02) | "
             "max \\|x3\\| after 2 s (< 0.045) | constraints | saturated | "
             "peak applied u [N·m] | RMS applied u [N·m] | TV(u) [N·m/s] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    if ideal.get("ok"):  # that stage runs the proposed design on mujoco
        lines += _rig_rows("table1-tuned, ideal rig", {"proposed": ideal["metrics"]["mujoco"]})
    for label, r in (("table1-rig", t1), ("quanser-rig", quanser)):
        if r.get("ok"):
            lines += _rig_rows(label, r["metrics"])
        else:
            lines.append(f"| {label} | stage failed: {_cell(r.get('error'))} |||||||||")
    lines.append("")
    for label, r in (("table1-rig on mujoco", t1), ("quanser-rig", quanser)):
        lines += _figure_block(r.get("figures", []), f"figures, {label}")
    return lines


def write_report(out: Path, results: dict[str, dict], total: float, overrides: dict,
                 quick: bool) -> Path:
    """``OUT/report.md`` from the stage summaries."""
    from slfm_mujoco.outputs.figures import format_difference_table

    def get(name: str) -> dict:
        return results.get(name) or {"ok": False, "error": "not run"}

    lines = ["# Reproduction of Liu, Lai, Dian (Sensors 2026) on MuJoCo", ""]
    note = " (--quick: shortened runs, not comparable with the paper)" if quick else ""
    lines += [f"Written by `slfm reproduce` on {datetime.date.today().isoformat()}{note}"
              f"; total wall time **{total:.1f} s** on {os.cpu_count()} CPU(s).", ""]
    if overrides:
        lines += ["Overrides on every scenario: " + ", ".join(f"`{k}={v}`"
                                                               for k, v in overrides.items()), ""]
    failed = [n for n, r in results.items() if not r.get("ok")]
    if failed:
        lines += ["**Stages that failed:** " + "; ".join(f"`{n}`: {results[n]['error']}"
                                                       for n in failed), ""]

    # 1. printed
    lines += ["## 1. The printed design (Table 1 and Table 2 as printed)", ""]
    t1p = get("table1-printed")
    lines += ["| run | status | where and why it stopped |", "|---|---|---|"]
    if t1p.get("ok"):
        m = t1p["metrics"]["fractional"]
        lines.append(f"| table1, printed, fractional plant | {m['status']} | "
                     f"{_cell(m['message'])} |")
    for plant in COMPARE_PLANTS:
        r = get(f"table2-printed-{plant}")
        if r.get("ok"):
            for ctrl, m in r["metrics"].items():
                lines.append(f"| table2, {ctrl}, {plant} plant | {m['status']} | "
                             f"{_cell(m['message'])} |")
    lines.append("")
    d1 = t1p.get("diagnosis")
    d2 = get("table2-printed-mujoco").get("diagnosis")
    if d1:
        lines += [
            "**Why.** Eq. 9 writes the deflection dynamics with a gain of +1 on x3, which hides "
            f"−K_s/J_l = −{d1['k_s_over_j_l']:.1f} s⁻² and flips the sign of the control u that "
            "the backstepping solves for. Independently of that, the first virtual control is "
            f"z1 ≈ −c1·S1: with c1 = {d1['c1']:g} and S1(0) = x1(0) − y_d(0) = {d1['S1_0']:g} rad "
            f"the initial command is z1(0) ≈ {d1['z1_0']:g} rad/s, far outside "
            f"k_c2(0) = {d1['kc2_0']:g} rad/s, so the barrier k_b2 = k_c2 − |x_d2 + r2| is "
            "negative and |v2| ≥ k_b2 at t = 0: the printed design is stopped before its first "
            "torque acts" + (f" (Table 2's c1 = {d2['c1']:g} gives z1(0) ≈ {d2['z1_0']:g} rad/s)"
                             if d2 else "") + ". The tuned scenarios use the corrected design "
            "(DESIGN.md) and c1 = 15.", ""]
    lines += _figure_block(t1p.get("figures", []), "figures of the table1 printed run")

    # 2. table 1 tuned: claims
    lines += ["## 2. Table 1 tuned: the paper's claims beside what we measured", "",
              f"Paper: tracking error < {TRACKING_CLAIM} rad, tip deflection < "
              f"{DEFLECTION_CLAIM} rad, all |x_i| < k_ci. We measure after the first 2 s "
              "(transient) and over the whole run; the constraint ratio is max_t |x_i|/k_ci(t).",
              "",
              "| run | status | max \\|S1\\| after 2 s [rad] (< 0.02) | max \\|S1\\| [rad] | "
              "max \\|x3\\| after 2 s [rad] (< 0.045) | max \\|x3\\| [rad] | "
              "max \\|x_i\\|/k_ci, i = 1..4 (< 1) | worst |", "|---|---|---|---|---|---|---|---|"]
    if t1p.get("ok"):
        lines += _claims_rows("table1 printed, fractional", t1p["metrics"]["fractional"])
    for plant in CLOSED_LOOP_PLANTS:
        r = get(f"table1-tuned-{plant}")
        if r.get("ok"):
            lines += _claims_rows(f"table1-tuned, {plant}", r["metrics"][plant])
        else:
            lines.append(f"| table1-tuned, {plant} | stage failed: {_cell(r.get('error'))} |||||||")
    lines.append("")
    for plant in CLOSED_LOOP_PLANTS:
        lines += _figure_block(get(f"table1-tuned-{plant}").get("figures", []),
                               f"Figs. 4-12, table1-tuned on {plant}")

    # 3. table 2
    lines += ["## 3. Table 2: our comparison beside the paper's", "",
              "RMSE and max of S1 = y − y_d over the whole run; the paper's values are its "
              "Table 2 (the same for both of our scenarios).", ""]
    for folder, label in (("table2-printed", "printed gains (`table2`)"),
                          ("table2-tuned", "tuned gains, corrected design (`table2-tuned`)")):
        for plant in COMPARE_PLANTS:
            r = get(f"{folder}-{plant}")
            lines += [f"### {label}, {plant} plant", ""]
            if r.get("ok"):
                lines += [r["table"], *_figure_block(r["figures"], f"figures, {folder} on "
                                                                   f"{plant}")]
            else:
                lines += [f"stage failed: {r.get('error')}", ""]

    # 4. model vs physics
    lines += ["## 4. Model vs physics", "",
              "Differences to the MuJoCo plant (Δ = plant − mujoco) of the tip angle y, the "
              "deflection α and the torque u: max |Δ| and RMS over the common time span.", ""]
    lines += ["In the closed loop each plant's controller sees that plant's states, and "
              "Table 1's disturbance d(t) acts: the reduced models add all of d1..d4, MuJoCo "
              "only d2 and d4 (plants.py), which is the whole integer − mujoco difference "
              "(without d(t) the two agree to round-off, as in the open loop).", ""]
    for name, label in (("closed-loop", "Closed loop: table1-tuned, proposed controller on "
                         "each plant"),
                        ("open-loop", f"Open loop: the same multisine torque (validate.py), "
                         f"held per control period, into each plant from x0, no disturbance; "
                         f"beam with N = {BEAM_SEGMENTS} segments")):
        r = get(name)
        lines += [f"### {label}", ""]
        if not r.get("ok"):
            lines += [f"stage failed: {r.get('error')}", ""]
            continue
        table = r["differences"]
        if "error" in table:
            lines += [f"no difference table: {table['error']}", ""]
        else:
            lines += [format_difference_table(table, "mujoco"), ""]
        for p in r["figures"]:
            lines += [f"![{name}]({p})", ""]

    # 4b. beam
    lines += ["### The N-segment beam", ""]
    b = get("beam")
    if b.get("ok"):
        lines += ["Clamped-hub natural frequencies against Euler–Bernoulli (BEAM.md): relative "
                  "error and observed order of convergence between successive N.", "",
                  "| N | error mode 1 | error mode 2 | error mode 3 | order (1, 2, 3) |",
                  "|---|---|---|---|---|"]
        for i, n in enumerate(b["segments"]):
            errs = " | ".join("—" if e is None else f"{e:+.2e}" for e in b["errors"][i])
            orders = ("—" if i == 0 else
                      ", ".join("—" if o is None else f"{o:.2f}" for o in b["orders"][i - 1]))
            lines.append(f"| {n} | {errs} | {orders} |")
        m = b["metrics"]
        lines += ["", *[f"![beam]({p})" for p in b["figures"]], "",
                  f"Closed loop, table1-tuned on the N = {BEAM_SEGMENTS} beam: **{m['status']}** "
                  f"({m['message']}); constraint ratio "
                  f"{', '.join(f'{r:.3g}' for r in m['constraint_ratio'])}, peak torque "
                  f"{m['peak_torque']:.1f} N·m. The inner loops designed on the one-mode "
                  "model excite the beam's higher modes (spillover, BEAM.md §8).", ""]
    else:
        lines += [f"stage failed: {b.get('error')}", ""]

    # 4c. the rig
    lines += _rig_section(get("rig-table1"), get("rig-quanser"), get("table1-tuned-mujoco"))

    # 5. video
    lines += ["## 5. Video", ""]
    v = get("video")
    if v.get("ok"):
        lines += [f"[{v['video']}]({v['video']}): table1-tuned on MuJoCo, {v['frames']} frames, "
                  f"{v['width']}×{v['height']} at {v['fps']:g} fps (rendered at "
                  f"{v['render_fps']:.1f} frames/s with {v['backend']}). Frame at "
                  f"t = {v['frame_time']:.2f} s:", "", f"![frame]({v['frame']})", ""]
    else:
        lines += [f"stage failed: {v.get('error')}", ""]
    for name in COMPARISON_VIDEOS:
        c = get(f"video-{name}")
        if c.get("ok"):
            lines += [f"[{c['video']}]({c['video']}): {c['title']} ({', '.join(c['runs'])}), "
                      f"one arm per run with the strip chart of y, y_d and u, "
                      f"[{c['start']:g}, {c['end']:g}] s, {c['frames']} frames, "
                      f"{c['width']}×{c['height']} at {c['fps']:g} fps (rendered at "
                      f"{c['render_fps']:.1f} frames/s). Frame at t = {c['frame_time']:.2f} s:",
                      "", f"![{name}]({c['frame']})", ""]
        else:
            lines += [f"video-{name} failed: {c.get('error')}", ""]

    # 6. times
    lines += ["## 6. Wall time of each stage", "", "| stage | wall time [s] | result |",
              "|---|---|---|"]
    for name, r in results.items():
        lines.append(f"| {name} | {r.get('wall_time_s', 0.0):.1f} | "
                     f"{'ok' if r.get('ok') else r.get('error')} |")
    lines += [f"| **total** (2 workers in parallel) | **{total:.1f}** | |", ""]
    path = out / REPORT_FILE
    with atomic_path(path) as tmp:
        Path(tmp).write_text("\n".join(lines))
    return path


# -- driver ---------------------------------------------------------------------------------

def check_writable(out: Path) -> None:
    """Create ``out`` and write a file in it, or raise a one-line SlfmError."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".slfm-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise SlfmError(f"cannot write to --out {str(out)!r}: {exc.strerror or exc}") from None


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def reproduce(out: str | Path, quick: bool = False, overrides: dict[str, Any] | None = None,
              jobs: int = 2, progress: bool = True) -> dict:
    """Run every stage into ``out`` and write ``out/report.md``; return the summary.

    Args:
        out: Output directory (created).
        quick: Shorten every run (:data:`QUICK_OVERRIDES`), for tests.
        overrides: Extra dotted-key scenario overrides applied to every scenario.
        jobs: Worker processes (1: run in this process, in order).
        progress: One line on stderr as each stage starts and ends.

    Returns:
        ``{"stages": {name: summary}, "wall_time_s": total, "report": path}``.
    """
    out = Path(out)
    check_writable(out)
    if jobs < 1:
        raise SlfmError(f"jobs must be >= 1, got {jobs}")
    settings = {**(QUICK_OVERRIDES if quick else {}), **(overrides or {})}
    # Fail here, in one line, on a bad override rather than in every stage.
    for name in ("table1", "table1-tuned", "table2", "table2-tuned"):
        _scenario(name, settings)
    todo = stages()
    results: dict[str, dict] = {}
    began = time.perf_counter()
    log = _log if progress else (lambda message: None)
    n = len(todo)

    def finished(stage: Stage, summary: dict) -> None:
        results[stage.name] = summary
        state = "done" if summary["ok"] else f"FAILED ({summary['error']})"
        log(f"[{len(results)}/{n}] {stage.title}: {state} in {summary['wall_time_s']:.1f} s "
            f"(elapsed {time.perf_counter() - began:.1f} s)")

    def ready(stage: Stage) -> bool:
        return all(a in results for a in stage.after)

    if jobs == 1:
        pending = list(todo)
        while pending:
            stage = next(s for s in pending if ready(s))
            pending.remove(stage)
            log(f"[start] {stage.title}")
            finished(stage, _run_stage(stage, out, settings))
    else:
        # "spawn", not fork: pymittagleffler's thread pool (and MuJoCo's GL state) do not
        # survive a fork, and a forked worker can hang on an inherited lock.
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
            waiting = list(todo)
            running: dict[Future, Stage] = {}
            while waiting or running:
                # One stage per free worker, in priority order: a queued stage would hold its
                # place even when a more urgent one becomes ready.
                for stage in [s for s in waiting if ready(s)][:max(0, jobs - len(running))]:
                    waiting.remove(stage)
                    running[pool.submit(_run_stage, stage, out, settings)] = stage
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    finished(running.pop(fut), fut.result())
    total = time.perf_counter() - began
    ordered = {s.name: results[s.name] for s in todo}
    report = write_report(out, ordered, total, settings, quick)
    summary = {"stages": {k: {kk: vv for kk, vv in v.items() if kk != "traceback"}
                          for k, v in ordered.items()},
               "wall_time_s": total, "quick": quick, "overrides": settings,
               "report": REPORT_FILE}
    write_json(out / SUMMARY_FILE, json.loads(json.dumps(summary, default=_jsonable)))
    for name, r in ordered.items():
        if not r["ok"]:
            log(f"stage {name} failed:\n{r['traceback']}")
    return {**summary, "report": report}


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON: {type(value).__name__}")


__all__ = ["REPORT_FILE", "Stage", "check_writable", "printed_diagnosis", "reproduce",
           "stages", "write_report"]
