"""The page of one run directory (``slfm plot RUN_DIR --html``) and of a Monte Carlo study.

Each is Markdown written as ``report.md`` and rendered as ``report.html`` beside it
(:func:`slfm_mujoco.outputs.html.write_page`), in the folder it describes, with relative
links only. A page reads saved files (metrics, summaries, figures, videos); it draws and
simulates nothing, and a folder without figures gives a page that says so.

==========================  ==================================================================
function                    page
==========================  ==================================================================
:func:`write_run_page`      a run (or a directory of runs): what each run is and how it ended,
                            its videos, its figures grouped by run
:func:`write_study_page`    ``summary.json`` of ``slfm montecarlo`` as tables, and its figures
==========================  ==================================================================
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.outputs.html import VIDEO_SUFFIXES, write_page
from slfm_mujoco.outputs.report import REPORT_FILE, _cell, _f, video_lines
from slfm_mujoco.sim.trace import METRICS_FILE, TRACE_FILE, Trace, atomic_path

POSTER_SUFFIX = "_frame.png"
"""A video's poster is ``STEM_frame.png`` beside it (as ``slfm reproduce`` names them)."""


def _figure_lines(folder: Path, figures: Sequence[str | Path], where: str, how: str) -> list[str]:
    """The PNGs of ``figures`` inline, grouped under a heading per folder (relative links)."""
    pngs = [Path(p) for p in figures if Path(p).suffix == ".png"]
    if not pngs:
        return [f"**No figures** in {where}: {how}.", ""]
    lines: list[str] = []
    groups: dict[Path, list[Path]] = {}
    for p in pngs:
        groups.setdefault(p.parent, []).append(p)
    base = os.path.commonpath([str(g) for g in groups])
    # The figures across the runs (in the common folder) first, then each run's.
    for group, paths in sorted(groups.items(), key=lambda item: str(item[0]) != base):
        if len(groups) > 1:
            name = os.path.relpath(group, base)
            lines += [f"### {'across the runs' if name == '.' else name}", ""]
        lines += [f"![{p.stem}]({os.path.relpath(p, folder)})" for p in paths]
        lines.append("")
    return lines


# -- a run ----------------------------------------------------------------------------------


def _runs(run_dir: Path) -> dict[str, Path]:
    """The run itself, or each run of a directory of runs, by folder name."""
    if (run_dir / TRACE_FILE).is_file():
        return {run_dir.name: run_dir}
    return {c.name: c for c in sorted(run_dir.iterdir()) if (c / TRACE_FILE).is_file()}


def _run_row(name: str, run: Path) -> str:
    meta = Trace.load(run).meta
    path = run / METRICS_FILE
    m = json.loads(path.read_text()) if path.is_file() else {}
    ratio = m.get("constraint_ratio") or []
    return (
        f"| {_cell(name)} | {_cell(meta.get('scenario', '—'))} | "
        f"{_cell(meta.get('plant', '—'))} | {_cell(meta.get('controller', '—'))} | "
        f"{_cell(m.get('status', meta.get('status', '—')))} | "
        f"{_cell(m.get('message', '—'))} | {_f(m.get('rmse'))} | "
        f"{_f(m.get('max_abs_error_after_settle'))} | "
        f"{_f(m.get('max_abs_tip_deflection'), 3)} | {_f(m.get('peak_torque'), 3)} | "
        f"{_f(max(ratio), 3) if ratio else '—'} |"
    )


def _read_video(video: Path) -> tuple[float, int, tuple[int, int], np.ndarray]:
    """(frame rate [1/s], frames, (width, height) [px], the middle frame) of ``video``."""
    import imageio.v2 as imageio

    try:
        reader: Any = imageio.get_reader(video, format="FFMPEG")  # the FFMPEG plugin's reader
        try:
            meta, frames = reader.get_meta_data(), reader.count_frames()
            middle = reader.get_data(frames // 2)
        finally:
            reader.close()
        fps = float(meta["fps"])
    except Exception as exc:  # imageio and ffmpeg raise many types for a broken file
        first = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise SlfmError(f"cannot read the video {str(video)!r}: {first}") from exc
    if not (frames > 0 and fps > 0):
        raise SlfmError(f"the video {str(video)!r} has no frames")
    return fps, frames, tuple(meta["size"]), middle


def _video_lines(folder: Path, video: Path) -> list[str]:
    """The video's caption and player; its poster ``STEM_frame.png``, written if missing."""
    fps, frames, (width, height), middle = _read_video(video)
    poster = video.with_name(video.stem + POSTER_SUFFIX)
    if not poster.is_file():
        import imageio.v2 as imageio

        with atomic_path(poster) as tmp:
            imageio.imwrite(tmp, middle, format="png")
    return video_lines(
        os.path.relpath(video, folder),
        os.path.relpath(poster, folder),
        "the run, rendered by slfm render",
        f"{frames} frames, {width}×{height} at {fps:g} fps "
        f"({frames / fps:.2f} s); poster: {poster.name}",
    )


def check_inside(run_dir: str | Path, path: str | Path) -> None:
    """Raise a one-line SlfmError unless ``path`` lies inside ``run_dir``.

    The page links its figures relatively, so that the folder can be moved or zipped whole.
    """
    run_dir, path = Path(run_dir).resolve(), Path(path).resolve()
    if not path.is_relative_to(run_dir):
        raise SlfmError(
            f"--html links the figures from RUN_DIR, so they must lie inside "
            f"{str(run_dir)!r}, not in {str(path)!r} (leave --out out, or give a "
            f"folder inside RUN_DIR)"
        )


def write_run_page(run_dir: str | Path, figures: Sequence[str | Path]) -> Path:
    """``RUN_DIR/report.md`` and ``report.html``: the runs, their videos and ``figures``.

    Args:
        run_dir: A run (with ``trace.npz``) or a directory of runs.
        figures: The figure files to show (:func:`~slfm_mujoco.outputs.figures.plot_run`
            returns them); they must lie inside ``run_dir`` (:func:`check_inside`).

    Returns:
        The path of ``report.html``. Videos: every ``.mp4`` and ``.webm`` directly in
        ``run_dir`` (``slfm render RUN_DIR --out RUN_DIR/arm.mp4``), each with its poster
        ``STEM_frame.png`` beside it (the video's middle frame, written if missing).
    """
    run_dir = Path(run_dir).resolve()
    runs = _runs(run_dir) if run_dir.is_dir() else {}
    if not runs:
        raise SlfmError(
            f"no {TRACE_FILE} in run directory {str(run_dir)!r} or in its subdirectories"
        )
    figures = [Path(p).resolve() for p in figures]
    for p in figures:
        check_inside(run_dir, p)
    videos = sorted(
        p for p in run_dir.iterdir() if p.suffix.lower() in VIDEO_SUFFIXES and p.is_file()
    )
    lines = [
        f"# Run {run_dir.name}",
        "",
        "How the run ended, " + ("its videos " if videos else "") + "and its figures "
        f"(`slfm plot {run_dir.name} --html`); each run's trace.npz and metrics.json "
        "are in its folder.",
        "",
        "| run | scenario | plant | controller | status | message | RMSE of S1 [rad] | "
        "max \\|S1\\| after settling [rad] | peak \\|x3\\| [rad] | peak \\|u\\| [N·m] | "
        "worst max \\|x_i\\|/k_ci |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        *(_run_row(name, run) for name, run in runs.items()),
        "",
    ]
    if videos:
        lines += ["## Videos", ""]
        for video in videos:
            lines += _video_lines(run_dir, video)
    lines += [
        "## Figures",
        "",
        *_figure_lines(
            run_dir, figures, f"`{run_dir.name}`", f"`slfm plot {run_dir.name}` draws them"
        ),
    ]
    return write_page(run_dir / REPORT_FILE, lines)[1]


# -- a Monte Carlo study --------------------------------------------------------------------

SUMMARY_FILE = "summary.json"
SAMPLES_FILE = "samples.csv"


def _quantile_row(label: str, q: dict | None) -> str:
    if not q:
        return f"| {label} | — (no sample ran to the end) |"
    return f"| {label} | {_f(q['q05'])} / {_f(q['q50'])} / {_f(q['q95'])} |"


def study_lines(summary: dict, figures: Sequence[Path], folder: Path) -> list[str]:
    """The Markdown of a study's page: ``summary.json`` as tables, then the figures."""
    lo, hi = summary["p_constraints_held_wilson95"]
    w = summary["worst_sample"]
    # a resumable study's summary holds no wall time (a resumed one must equal a whole run)
    wall, rate = summary.get("wall_time_s"), summary.get("samples_per_s")
    lines = [
        f"# Monte Carlo study: {summary['scenario']}, {summary['controller']} on "
        f"{summary['plant']}",
        "",
        f"{summary['samples']} samples, seed {summary['seed']}"
        + (f", {wall:.1f} s wall" if wall is not None else "")
        + (f" ({rate:.2f} samples/s)" if rate else "")
        + f"; every sample is a row of [{SAMPLES_FILE}]({SAMPLES_FILE}), this summary is "
        f"[{SUMMARY_FILE}]({SUMMARY_FILE}).",
        "",
        "## Summary",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| P(all constraints held) | {summary['p_constraints_held']:.3f} (Wilson 95 %: "
        f"{lo:.3f} .. {hi:.3f}) |",
        "| statuses | "
        + _cell(", ".join(f"{k}: {v}" for k, v in summary["statuses"].items()))
        + " |",
        _quantile_row("RMSE of S1 [rad], 5 % / median / 95 %", summary["rmse"]),
        _quantile_row("peak \\|u\\| [N·m], 5 % / median / 95 %", summary["peak_torque"]),
        _quantile_row("TV(u) [N·m/s], 5 % / median / 95 %", summary.get("total_variation_u")),
        f"| worst sample | {w['sample']}: {_cell(w['status'])}, RMSE {_f(w.get('rmse'))} "
        f"rad, ran to t = {_f(w.get('t_end'))} s |",
        "",
        "## What was varied",
        "",
        "| key | distribution or grid |",
        "|---|---|",
    ]
    spread = {
        **summary.get("vary", {}),
        **{k: f"grid {v}" for k, v in summary.get("grid", {}).items()},
    }
    lines += [f"| {_cell(k)} | {_cell(v)} |" for k, v in spread.items()] or ["| (none) | |"]
    lines += [
        "",
        "Set on every sample: "
        + (", ".join(f"`{k}={v}`" for k, v in summary.get("set", {}).items()) or "—"),
        "",
        "## Figures",
        "",
        *_figure_lines(
            folder, figures, "`figures/`", "the study has no figures (`slfm montecarlo` draws them)"
        ),
    ]
    return lines


def write_study_page(study_dir: str | Path) -> Path:
    """``DIR/report.md`` and ``report.html`` of a Monte Carlo study directory.

    Reads ``DIR/summary.json`` and shows the PNGs of ``DIR/figures``.

    Returns:
        The path of ``report.html``.
    """
    study_dir = Path(study_dir)
    path = study_dir / SUMMARY_FILE
    if not path.is_file():
        raise SlfmError(f"no {SUMMARY_FILE} in study directory {str(study_dir)!r}")
    figures = sorted((study_dir / "figures").glob("*.png"))
    lines = study_lines(json.loads(path.read_text()), figures, study_dir)
    return write_page(study_dir / REPORT_FILE, lines)[1]


__all__ = ["POSTER_SUFFIX", "check_inside", "study_lines", "write_run_page", "write_study_page"]
