"""``slfm reproduce``: every run, figure and table of the paper and of our corrections.

Stages (each writes under ``OUT/`` and returns a JSON summary), a dependency graph
(:attr:`Stage.after`: a video or an overlay once the runs it reads are saved) run on
``--jobs`` worker processes, one stage each, one per core by default (:func:`default_jobs`);
the outputs do not depend on the count (tested against ``--jobs 1``):

=====================  =====================================================================
stage                  what it does
=====================  =====================================================================
table1-printed         Table 1 as printed (``form = printed``) on the fractional plant: it
                       stops at t = 0; the report says where and why
table1-tuned-PLANT     ``table1-tuned``, proposed, on mujoco, fractional, integer; Figs. 4-12
table2-printed-P       ``slfm compare`` of ``table2`` on mujoco and fractional; Figs. 4-14
table2-tuned-P         ``slfm compare`` of ``table2-tuned`` on mujoco and fractional
closed-loop            the three table1-tuned runs overlaid, with their differences
open-loop              :func:`~slfm_mujoco.sim.open_loop.open_loop_traces` on mujoco, integer,
                       fractional and the 10-segment beam, overlaid, with their differences
beam                   beam frequencies against N (figure, errors, orders) and table1-tuned
                       in closed loop on the 10-segment beam
beam-output            the proposed design and DSC, SMC, LQR on the beam's output
                       y = θ + λ x3 (BEAM.md §11-12) on table1-beam and table1-beam-rig
video-beam             the beam bending under the proposed design on y (``beam.mp4``, the
                       first 4 s of table1-beam)
video                  :func:`~slfm_mujoco.outputs.video.render_video` of the table1-tuned
                       MuJoCo run, and one frame as PNG
rig-table1             ``slfm compare`` of ``table1-rig`` on mujoco (every controller on the
                       rig: torque limit, sensors, delay, link damping), with the rig figures
rig-quanser            every controller on ``quanser-rig`` (SRV02 DC motor at ±10 V, 500 Hz)
video-plants           model vs physics: the table1-tuned runs of mujoco, fractional and
                       integer in one scene, with the strip chart (``plants.mp4``)
video-controllers      proposed, DSC and SMC on table2-tuned MuJoCo in one scene, with the
                       strip chart (``controllers.mp4``)
video-rig-controllers  proposed, LQR, MPC and RL on the table1-rig rig in one scene
                       (``rig-controllers.mp4``)
=====================  =====================================================================

Then ``OUT/report.md`` and ``OUT/report.html`` (:mod:`slfm_mujoco.outputs.report`, one text)
show it all beside the paper's numbers, a one-screen summary first. Nothing downstream of a
run re-simulates: figures, tables and the video read the saved traces.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, wait
from pathlib import Path
from typing import Any

import numpy as np

from slfm_mujoco.checks import cores
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.outputs.report import REPORT_FILE, REPORT_HTML, write_report
from slfm_mujoco.sim.provenance import command_line, provenance, record_command
from slfm_mujoco.sim.run_dir import RunDirectory, check_out, save_run
from slfm_mujoco.sim.trace import Trace, atomic_path, write_json
from slfm_mujoco.workers import process_pool

SUMMARY_FILE = "reproduce.json"
VIDEO_FILE = "arm.mp4"
FRAME_FILE = "arm_frame.png"
FRAME_TIME = 0.5
"""Fraction of the video run's span at which the README frame is taken."""
COMPARISON_VIDEOS = {
    "plants": (
        "table1-tuned",
        ("mujoco", "fractional", "integer"),
        "model vs physics: table1-tuned, proposed, on each plant",
    ),
    "controllers": (
        "table2-tuned/mujoco",
        ("proposed", "dsc", "smc"),
        "controllers: table2-tuned on MuJoCo",
    ),
    "rig-controllers": (
        "rig-table1/mujoco",
        ("proposed", "lqr", "mpc", "rl"),
        "on the table1-rig rig: the proposed design, LQR, constrained MPC and the RL policy",
    ),
}
"""Comparison video name → (folder under OUT, its run folders = legend labels, title)."""
COMPARISON_OPTIONS: dict[str, Any] = {
    "width": 480,
    "height": 360,
    "fps": 15.0,
    "samples": 0,
    "panel": True,
}
"""Size and speed of the comparison videos: small, no anti-aliasing, so that both fit in
the job's time budget with a software OpenGL (``scripts/bench_render.py``)."""
COMPARISON_SECONDS = 5.0
"""Span of the comparison videos [s] from t = 0: the transient and two periods of y_d."""

QUICK_OVERRIDES = {"simulation.t_end": 2.0}
"""What ``--quick`` sets on every scenario."""

CLOSED_LOOP_PLANTS = ("mujoco", "fractional", "integer")
COMPARE_PLANTS = ("mujoco", "fractional")
BEAM_SEGMENTS = 10


# -- stages (run in workers: module-level functions of plain arguments) ----------------------


def _scenario(name: str, overrides: dict[str, Any]):
    from slfm_mujoco.scenario.scenario import load_scenario

    return load_scenario(name, overrides)


def _rel(path: Path, out: Path) -> str:
    return path.relative_to(out).as_posix()


def stage_table1_printed(out: Path, overrides: dict[str, Any], full_trace: bool = False) -> dict:
    """Table 1 as printed on the fractional plant, and its figures."""
    from slfm_mujoco.outputs.figures import plot_run
    from slfm_mujoco.sim.closed_loop import simulate

    scenario = _scenario("table1", overrides)
    run_dir = out / "table1-printed" / "fractional"
    run = simulate(scenario, "fractional", "proposed", form="printed")
    metrics = save_run(run_dir, run, full_trace)
    figs = plot_run(run_dir)
    return {
        "metrics": {"fractional": metrics},
        "figures": [_rel(p, out) for p in figs],
        "diagnosis": printed_diagnosis(scenario),
    }


def stage_table1_tuned(
    out: Path, overrides: dict[str, Any], plant: str, full_trace: bool = False
) -> dict:
    """``table1-tuned``, proposed, on one plant, and its figures."""
    from slfm_mujoco.outputs.figures import plot_run
    from slfm_mujoco.sim.closed_loop import simulate

    scenario = _scenario("table1-tuned", overrides)
    run_dir = out / "table1-tuned" / plant
    metrics = save_run(run_dir, simulate(scenario, plant, "proposed"), full_trace)
    figs = plot_run(run_dir)
    return {"metrics": {plant: metrics}, "figures": [_rel(p, out) for p in figs]}


def stage_compare(
    out: Path,
    overrides: dict[str, Any],
    scenario_name: str,
    plant: str,
    folder: str,
    full_trace: bool = False,
) -> dict:
    """What ``slfm compare --scenario NAME --plant PLANT --out DIR`` writes, and the figures."""
    from slfm_mujoco.outputs.figures import plot_run
    from slfm_mujoco.sim.compare import compare, write_compare

    scenario = _scenario(scenario_name, overrides)
    run_dir = out / folder / plant
    results = compare(scenario, plant, None, False)
    metrics, table = write_compare(run_dir, scenario, plant, results, full_trace)
    figs = plot_run(run_dir)
    extra = {}
    if scenario_name == "table2":
        extra["diagnosis"] = printed_diagnosis(scenario)
    return {
        "metrics": metrics,
        "paper": scenario.paper,
        "table": table,
        "figures": [_rel(p, out) for p in figs],
        **extra,
    }


def _overlay(traces: dict[str, Trace], fig_dir: Path, title: str) -> tuple[list[Path], dict]:
    from slfm_mujoco.outputs.comparisons import write_plant_comparison

    return write_plant_comparison(traces, fig_dir, title=title)


def stage_closed_loop(out: Path, overrides: dict[str, Any]) -> dict:
    """The table1-tuned runs of the three plants overlaid, with their differences."""
    base = out / "table1-tuned"
    traces = {p: Trace.load(base / p) for p in CLOSED_LOOP_PLANTS}
    written, table = _overlay(
        traces,
        base / "figures",
        "Model vs physics, closed loop: table1-tuned, proposed controller, on each plant",
    )
    return {"figures": [_rel(p, out) for p in written if p.suffix == ".png"], "differences": table}


def stage_open_loop(out: Path, overrides: dict[str, Any], full_trace: bool = False) -> dict:
    """The multisine torque into MuJoCo, the integer and fractional models and the beam."""
    from slfm_mujoco.sim.open_loop import OPEN_LOOP_PLANTS, open_loop_traces

    scenario = _scenario("table1-tuned", overrides)
    traces = open_loop_traces(scenario, OPEN_LOOP_PLANTS, segments=BEAM_SEGMENTS)
    base = out / "open-loop"
    for name, tr in traces.items():
        tr.save(base / name, full=full_trace)
    written, table = _overlay(
        traces,
        base / "figures",
        f"Model vs physics, open loop: the same torque into each plant (beam N = {BEAM_SEGMENTS})",
    )
    return {
        "figures": [_rel(p, out) for p in written if p.suffix == ".png"],
        "differences": table,
        "status": {k: tr.meta["status"] for k, tr in traces.items()},
        "duration": scenario.simulation.t_end,
    }


BEAM_FREQUENCY_SEGMENTS = (2, 5, 10, 20, 40)
"""Segment counts of the beam-frequency figure."""


def stage_beam(out: Path, overrides: dict[str, Any], full_trace: bool = False) -> dict:
    """Beam frequencies against N, and table1-tuned in closed loop on the N = 10 beam."""
    from slfm_mujoco.outputs.comparisons import beam_frequency_figure
    from slfm_mujoco.outputs.plotting import save_figure
    from slfm_mujoco.plant.beam import BeamParams, frequency_table
    from slfm_mujoco.sim.closed_loop import simulate

    table = frequency_table(BeamParams.from_plant(), BEAM_FREQUENCY_SEGMENTS, 3)
    figure = save_figure(beam_frequency_figure(table), out / "beam" / "frequencies.png")
    scenario = _scenario("table1-tuned", overrides)
    run = simulate(scenario, "beam", "proposed", segments=BEAM_SEGMENTS)
    metrics = save_run(out / "beam" / "closed-loop", run, full_trace)
    return {"figures": [_rel(figure, out)], **table.as_dict(), "metrics": metrics}


BEAM_OUTPUT_DESIGNS = ("proposed_y", "dsc_y", "smc_y", "lqr_y")
"""The designs on the beam's redefined output y = θ + λ x3 (BEAM.md §11-12)."""
BEAM_OUTPUT_SCENARIOS = ("table1-beam", "table1-beam-rig")
"""Where the beam-output stage runs them (N = BEAM_SEGMENTS); BEAM.md §12 adds N = 20 and
ζ = 0.01 (``scripts/beam_baselines.py --runs``), left out here to keep reproduce short."""
BEAM_VIDEO_FILE = "beam.mp4"
BEAM_VIDEO_SECONDS = 4.0
"""Span of the beam video [s] from t = 0: the start transient and most of a y_d period."""


@dataclasses.dataclass(frozen=True)
class _VideoOptions:
    """Frame size [px], frame rate [1/s], the trail's samples and the panel of a video."""

    width: int
    height: int
    fps: float
    samples: int
    panel: bool


BEAM_VIDEO_OPTIONS = _VideoOptions(width=480, height=360, fps=15.0, samples=0, panel=True)
"""As :data:`COMPARISON_OPTIONS`: small, so that it costs seconds with a software OpenGL."""


def stage_beam_output(out: Path, overrides: dict[str, Any], full_trace: bool = False) -> dict:
    """The proposed design and DSC, SMC, LQR on y on the N = BEAM_SEGMENTS beam (§12)."""
    from slfm_mujoco.sim.closed_loop import simulate

    metrics = {}
    for name in BEAM_OUTPUT_SCENARIOS:
        scenario = _scenario(name, overrides)
        for design in BEAM_OUTPUT_DESIGNS:
            run = simulate(scenario, "beam", design, segments=BEAM_SEGMENTS)
            run_dir = out / "beam-output" / name / design
            metrics[f"{name}, {design}"] = save_run(run_dir, run, full_trace)
    return {"metrics": metrics, "segments": BEAM_SEGMENTS}


def _video_summary(
    out: Path,
    stats: Any,
    video: str,
    frame_file: str,
    frame: np.ndarray,
    when: float,
    **extra: Any,
) -> dict:
    """Save a video's poster ``frame`` (PNG, atomically) and the stage's summary of both.

    ``extra`` (a title, the runs) follows the frame's time, as the report reads it.
    """
    from matplotlib.image import imsave

    with atomic_path(out / frame_file) as tmp:
        imsave(tmp, frame, format="png")
    return {
        "video": video,
        "frame": frame_file,
        "frame_time": when,
        **extra,
        "frames": stats.frames,
        "width": stats.width,
        "height": stats.height,
        "fps": stats.fps,
        "render_fps": stats.frames_per_second,
        "backend": stats.backend,
    }


def stage_beam_video(out: Path, overrides: dict[str, Any]) -> dict:
    """Video of the beam bending under the proposed design on y (``table1-beam``), a frame."""
    from slfm_mujoco.outputs.video import render_video

    trace = Trace.load(out / "beam-output" / "table1-beam" / "proposed_y")
    start = float(trace.t[0])
    end = min(float(trace.t[-1]), start + BEAM_VIDEO_SECONDS)
    when = start + FRAME_TIME * (end - start)
    o = BEAM_VIDEO_OPTIONS
    stats = render_video(
        trace,
        out / BEAM_VIDEO_FILE,
        width=o.width,
        height=o.height,
        fps=o.fps,
        start=start,
        end=end,
        samples=o.samples,
        panel=o.panel,
        stills=[when],
    )
    frame = stats.stills[0]
    title = f"table1-beam, proposed on y = θ + λ x3, N = {BEAM_SEGMENTS} beam"
    summary = _video_summary(
        out,
        stats,
        BEAM_VIDEO_FILE,
        "beam_frame.png",
        frame,
        when,
        title=title,
        runs=["proposed_y"],
    )
    return {**summary, "start": stats.start, "end": stats.end}


def stage_video(out: Path, overrides: dict[str, Any]) -> dict:
    """Video of the table1-tuned MuJoCo run (default size) and one frame as PNG."""
    from slfm_mujoco.outputs.video import render_video

    trace = Trace.load(out / "table1-tuned" / "mujoco")
    when = float(trace.t[0] + FRAME_TIME * (trace.t[-1] - trace.t[0]))
    stats = render_video(trace, out / VIDEO_FILE, stills=[when])
    frame = stats.stills[0]
    return _video_summary(out, stats, VIDEO_FILE, FRAME_FILE, frame, when)


def stage_rig_quanser(out: Path, overrides: dict[str, Any], full_trace: bool = False) -> dict:
    """Every registered feedback controller on ``quanser-rig``, each with its figures."""
    from slfm_mujoco.control import feedback_controllers
    from slfm_mujoco.outputs.figures import plot_run
    from slfm_mujoco.sim.closed_loop import simulate

    scenario = _scenario("quanser-rig", overrides)
    base = out / "rig-quanser"
    metrics = {
        name: save_run(base / name, simulate(scenario, "mujoco", name), full_trace)
        for name in feedback_controllers()
    }
    figs = plot_run(base)
    return {
        "metrics": metrics,
        "figures": [_rel(p, out) for p in figs],
        "voltage_limit": scenario.rig.voltage_limit,
    }


def stage_comparison_video(out: Path, overrides: dict[str, Any], name: str) -> dict:
    """One video of several saved runs in one scene (:data:`COMPARISON_VIDEOS`), and a frame."""
    from slfm_mujoco.outputs.video import common_span, render_video

    folder, runs, title = COMPARISON_VIDEOS[name]
    traces = [Trace.load(out / folder / run) for run in runs]
    start, end = common_span(traces)
    end = min(end, start + COMPARISON_SECONDS)
    video, frame_file = f"{name}.mp4", f"{name}_frame.png"
    when = start + FRAME_TIME * (end - start)
    stats = render_video(
        traces,
        out / video,
        start=start,
        end=end,
        labels=list(runs),
        stills=[when],
        **COMPARISON_OPTIONS,
    )
    frame = stats.stills[0]
    summary = _video_summary(
        out, stats, video, frame_file, frame, when, title=title, runs=list(runs)
    )
    return {**summary, "start": stats.start, "end": stats.end}


@dataclasses.dataclass(frozen=True)
class Stage:
    """One unit of work: ``fn(out, overrides, *args) -> summary``, after ``after`` are done.

    A stage that writes runs (:attr:`traces`) also takes ``full_trace`` (``--full-trace``).
    """

    name: str
    title: str
    fn: Callable[..., dict]
    args: tuple = ()
    after: tuple[str, ...] = ()
    traces: bool = True


def stages() -> list[Stage]:
    """Every stage in priority order: a free worker takes the first one whose inputs exist.

    Longest first so that two workers finish together; the arm video (the longest stage
    with a software OpenGL) right after the run it shows.
    """
    out = [
        Stage("table1-tuned-mujoco", "Table 1 tuned on mujoco", stage_table1_tuned, ("mujoco",)),
        Stage(
            "table2-tuned-mujoco",
            "Table 2 tuned on mujoco",
            stage_compare,
            ("table2-tuned", "mujoco", "table2-tuned"),
        ),
        Stage(
            "video",
            "video of the Table 1 tuned mujoco run",
            stage_video,
            after=("table1-tuned-mujoco",),
            traces=False,
        ),
    ]
    out += [
        Stage(
            f"table2-tuned-{p}",
            f"Table 2 tuned on {p}",
            stage_compare,
            ("table2-tuned", p, "table2-tuned"),
        )
        for p in COMPARE_PLANTS
        if p != "mujoco"
    ]
    out += [
        Stage(f"table1-tuned-{p}", f"Table 1 tuned on {p}", stage_table1_tuned, (p,))
        for p in CLOSED_LOOP_PLANTS
        if p != "mujoco"
    ]
    out.append(
        Stage(
            "rig-table1",
            "every controller on the table1-rig rig",
            stage_compare,
            ("table1-rig", "mujoco", "rig-table1"),
        )
    )
    out.append(Stage("rig-quanser", "every controller on the Quanser rig", stage_rig_quanser))
    out.append(
        Stage(
            "video-controllers",
            "comparison video of the controllers",
            stage_comparison_video,
            ("controllers",),
            after=("table2-tuned-mujoco",),
            traces=False,
        )
    )
    out.append(
        Stage(
            "video-rig-controllers",
            "comparison video of the controllers on the rig (MPC and RL among them)",
            stage_comparison_video,
            ("rig-controllers",),
            after=("rig-table1",),
            traces=False,
        )
    )
    out.append(
        Stage(
            "video-plants",
            "comparison video of the plants",
            stage_comparison_video,
            ("plants",),
            after=tuple(f"table1-tuned-{p}" for p in CLOSED_LOOP_PLANTS),
            traces=False,
        )
    )
    out.append(
        Stage("open-loop", "open loop on mujoco, integer, fractional, beam", stage_open_loop)
    )
    out += [
        Stage(
            f"table2-printed-{p}",
            f"Table 2 printed on {p}",
            stage_compare,
            ("table2", p, "table2-printed"),
        )
        for p in COMPARE_PLANTS
    ]
    out.append(Stage("table1-printed", "Table 1 printed on fractional", stage_table1_printed))
    out.append(
        Stage(
            "beam",
            f"beam frequencies, and Table 1 tuned on the N = {BEAM_SEGMENTS} beam",
            stage_beam,
        )
    )
    out.append(
        Stage(
            "beam-output",
            "the designs on the beam's output y (table1-beam, -rig)",
            stage_beam_output,
        )
    )
    out.append(
        Stage(
            "video-beam",
            "video of the beam under the proposed design on y",
            stage_beam_video,
            after=("beam-output",),
            traces=False,
        )
    )
    out.append(
        Stage(
            "closed-loop",
            "model vs physics, closed loop",
            stage_closed_loop,
            after=tuple(f"table1-tuned-{p}" for p in CLOSED_LOOP_PLANTS),
            traces=False,
        )
    )
    return out


def _run_stage(
    stage: Stage, out: Path, overrides: dict[str, Any], command: str, full_trace: bool = False
) -> dict:
    """Run one stage; never raises (the failure is the summary), so the others go on.

    ``command`` is the command line of the parent process, for the runs' provenance;
    ``full_trace`` goes to a stage that writes runs (:attr:`Stage.traces`).
    """
    record_command(command)
    began = time.perf_counter()
    # A worker process prints no warning of its own: they travel in the summary.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            options = {"full_trace": True} if full_trace and stage.traces else {}
            summary = stage.fn(out, overrides, *stage.args, **options)
            summary["ok"] = True
        except Exception as exc:  # a failed stage is reported, not fatal to the others
            first = " ".join(str(exc).split()) or type(exc).__name__
            summary = {
                "ok": False,
                "error": f"{type(exc).__name__}: {first}",
                "traceback": traceback.format_exc(),
            }
    summary["warnings"] = list(dict.fromkeys(str(w.message) for w in caught))
    summary["wall_time_s"] = time.perf_counter() - began
    return summary


# -- the printed design's failure, from the scenario's numbers -------------------------------


def printed_diagnosis(scenario) -> dict:
    """Numbers behind the printed design's failure at t = 0 (eq. 9 and Table 1 or 2)."""
    p = scenario.plant
    c1 = float(scenario.controllers["proposed"]["c"][0])
    s1 = float(scenario.x0[0] - scenario.reference.value(0.0))
    return {
        "k_s_over_j_l": p.k_s / p.j_l,
        "c1": c1,
        "S1_0": s1,
        "z1_0": -c1 * s1,
        "kc2_0": float(scenario.constraints.kc(0.0)[1]),
    }


# -- driver ---------------------------------------------------------------------------------


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


class _InlineExecutor:
    """The executor of ``jobs = 1``: ``submit`` runs the call at once, in this process."""

    def __enter__(self) -> _InlineExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def submit(self, fn: Callable[..., dict], *args: Any) -> Future:
        future: Future = Future()
        future.set_result(fn(*args))  # _run_stage never raises
        return future


def _executor(jobs: int):
    if jobs == 1:
        return _InlineExecutor()
    # Spawned workers (slfm_mujoco.workers): pymittagleffler's thread pool (and MuJoCo's GL
    # state) do not survive a fork, and a forked worker can hang on an inherited lock.
    return process_pool(jobs)


def run_stages(
    todo: Iterable[Stage],
    out: Path,
    settings: dict[str, Any],
    jobs: int,
    log: Callable[[str], None],
    full_trace: bool = False,
) -> dict[str, dict]:
    """Run every stage once its ``after`` stages are done, on ``jobs`` workers.

    One scheduling path for any ``jobs``: with 1 the executor runs each stage inline.
    ``full_trace``: the runs' traces in the full format (:mod:`slfm_mujoco.sim.trace`).

    Returns:
        Stage name → summary, in the order the stages finished.
    """
    waiting = list(todo)
    n = len(waiting)
    results: dict[str, dict] = {}
    running: dict[Future, Stage] = {}
    began = time.perf_counter()
    command = command_line()
    with _executor(jobs) as pool:
        while waiting or running:
            # One stage per free worker, in priority order: a queued stage would hold its
            # place even when a more urgent one becomes ready.
            ready = [s for s in waiting if all(a in results for a in s.after)]
            for stage in ready[: max(0, jobs - len(running))]:
                waiting.remove(stage)
                running[pool.submit(_run_stage, stage, out, settings, command, full_trace)] = stage
            if not running:
                raise SlfmError(
                    "stages wait on stages that never run: " + ", ".join(s.name for s in waiting)
                )
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                stage = running.pop(future)
                summary = results[stage.name] = future.result()
                state = "done" if summary["ok"] else f"FAILED ({summary['error']})"
                log(
                    f"[{len(results)}/{n}] {stage.title}: {state} in "
                    f"{summary['wall_time_s']:.1f} s (elapsed {time.perf_counter() - began:.1f} s)"
                )
                for message in summary["warnings"]:
                    log(f"  warning: {message}")
    return results


def _settings(quick: bool, overrides: dict[str, Any] | None) -> dict[str, Any]:
    """The overrides of every scenario, checked here in one line rather than in every stage."""
    settings = {**(QUICK_OVERRIDES if quick else {}), **(overrides or {})}
    for name in ("table1", "table1-tuned", "table2", "table2-tuned"):
        _scenario(name, settings)
    return settings


def write_summary(
    out: Path,
    results: dict[str, dict],
    total: float,
    quick: bool,
    settings: dict[str, Any],
    record: dict[str, Any],
) -> dict:
    """``OUT/reproduce.json``: every stage's summary (without tracebacks) and the provenance."""
    summary = {
        "stages": {
            k: {kk: vv for kk, vv in v.items() if kk != "traceback"} for k, v in results.items()
        },
        "wall_time_s": total,
        "quick": quick,
        "overrides": settings,
        "report": REPORT_FILE,
        "report_html": REPORT_HTML,
        "provenance": record,
    }
    write_json(out / SUMMARY_FILE, json.loads(json.dumps(summary, default=_jsonable)))
    return summary


def reproduce(
    out: str | Path,
    quick: bool = False,
    overrides: dict[str, Any] | None = None,
    jobs: int | None = None,
    progress: bool = True,
    full_trace: bool = False,
) -> dict:
    """Run every stage into ``out`` and write ``out/report.md`` and ``.html``; the summary.

    Args:
        out: Output directory, written as one unit (:class:`RunDirectory`): it holds the
            previous run until this one is complete.
        quick: Shorten every run (:data:`QUICK_OVERRIDES`), for tests.
        overrides: Extra dotted-key scenario overrides applied to every scenario.
        jobs: Worker processes, one stage each (1: every stage in this process, through the
            same scheduler); default :func:`default_jobs`.
        progress: One line on stderr as each stage ends.
        full_trace: Write every run's trace in the full format (``--full-trace``; the
            compact one by default, :mod:`slfm_mujoco.sim.trace`).

    Returns:
        ``{"stages": {name: summary}, "wall_time_s": total, "report": path,
        "report_html": path, ...}``.
    """
    out = check_out(out)
    most = len(stages())  # more workers than stages would never run
    jobs = default_jobs() if jobs is None else jobs
    if isinstance(jobs, bool) or not isinstance(jobs, int) or not 1 <= jobs <= most:
        raise SlfmError(
            f"jobs must be an integer in [1, {most}] (one per stage at most), got {jobs!r}"
        )
    settings = _settings(quick, overrides)
    with RunDirectory(out) as stage:
        summary = _run_all(stage, quick, settings, jobs, progress, full_trace)
    return {**summary, "report": out / REPORT_FILE, "report_html": out / REPORT_HTML}


def default_jobs() -> int:
    """One worker per core available to this process, at most one per stage."""
    return min(cores(), len(stages()))


def _run_all(
    out: Path,
    quick: bool,
    settings: dict[str, Any],
    jobs: int,
    progress: bool,
    full_trace: bool = False,
) -> dict:
    """Every stage into ``out`` (a staging directory), then the summary and the report."""
    log = _log if progress else (lambda message: None)
    todo = stages()
    began = time.perf_counter()
    finished = run_stages(todo, out, settings, jobs, log, full_trace)
    total = time.perf_counter() - began
    results = {s.name: finished[s.name] for s in todo}
    record = provenance()
    summary = write_summary(out, results, total, quick, settings, record)
    write_report(
        out, results, total, settings, quick, record, jobs=jobs, beam_segments=BEAM_SEGMENTS
    )
    for name, r in results.items():
        if not r["ok"]:
            log(f"stage {name} failed:\n{r['traceback']}")
    return summary


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON: {type(value).__name__}")


__all__ = [
    "REPORT_FILE",
    "REPORT_HTML",
    "Stage",
    "default_jobs",
    "printed_diagnosis",
    "reproduce",
    "run_stages",
    "stages",
    "write_summary",
]
