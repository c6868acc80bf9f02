"""Figures of saved runs: the paper's Figs. 4-14 and the model-vs-physics comparison.

Every function takes :class:`~slfm_mujoco.sim.trace.Trace` objects (never a simulator) and
returns a :class:`matplotlib.figure.Figure` built without pyplot, so no global figure state
is created or leaked; :func:`save_figure` writes it atomically.

=============  ===============================  ========================================
paper          function                         signals
=============  ===============================  ========================================
Fig. 4         :func:`tracking_figure`          y = x1, y_d, ±k_c1; S1 = y − y_d
Figs. 5-7      :func:`state_figure`             x_i with ±k_ci, i = 2, 3, 4
Fig. 8         :func:`weight_norm_figure`       ‖Ŵ_i‖ (internals ``W_norm``)
Fig. 9         :func:`adaptive_gain_figure`     Λ_i (internals ``Lambda``)
Fig. 10        :func:`compensation_figure`      r_i (internals ``r``)
Fig. 11        :func:`compensated_error_figure` v_i with ±k_bi (internals ``v``, ``kb``)
Fig. 12        :func:`control_figure`           u
Fig. 13        :func:`compare_tracking_figure`  y of each controller against y_d
Fig. 14        :func:`compare_error_figure`     S1 of each controller
(ours)         :func:`transient_figure`         y, S1, x3, u over the first 0.3 s
(ours)         :func:`stopped_figure`           x1..x4, u of a stopped run, and why
(ours)         :func:`plant_overlay_figure`     y, α, u of several plants and Δ to one
(ours)         :func:`difference_table`         max and RMS of those Δ
(ours)         :func:`search_figure`            ``slfm tune``: objective by trial, importances
=============  ===============================  ========================================

A run the monitor stopped (``diverged``, ``barrier_breach``) gets one figure,
:func:`stopped_figure`, instead of Figs. 4-12: a run stopped at t = 0 has one sample, and
nine empty plots say less than one that names the reason.
"""

from __future__ import annotations

import json
import textwrap
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.sim.trace import TRACE_FILE, Trace, atomic_path, write_json

STATE_UNITS = ("rad", "rad/s", "rad", "rad/s")
"""Units of x1..x4 (and of S_i, r_i, v_i, k_bi, which share them)."""

STATE_MEANING = ("tip angle y = θ + α", "tip rate θ̇ + α̇", "tip deflection α", "deflection rate α̇")

COLORS = {
    "proposed": "C0",
    "dsc": "C1",
    "smc": "C2",
    "lqr": "C4",
    "mujoco": "k",
    "fractional": "C3",
    "integer": "C0",
    "beam": "C2",
    "reference": "0.35",
}
"""Colours by controller or plant name, so a name looks the same in every figure."""

BAND_COLOR = "tab:red"
BAND_ALPHA = 0.12

FIGSIZE_ONE = (7.0, 3.6)
FIGSIZE_TWO = (7.0, 5.6)
FIGSIZE_GRID = (10.0, 6.4)


# -- helpers -------------------------------------------------------------------------------


def _figure(size: tuple[float, float]) -> Figure:
    return Figure(figsize=size, layout="constrained")


def _titled(what: str, trace: Trace) -> str:
    """A two-line title, what the figure shows over which run, so neither is cut off."""
    run = _title(trace)
    return f"{what}\n{run}" if run else what


def _title(trace: Trace) -> str:
    """The run a figure shows: controller · plant · scenario (and a stop status)."""
    m = trace.meta
    parts = [str(m[k]) for k in ("controller", "plant", "scenario") if m.get(k)]
    text = " · ".join(parts)
    status = m.get("status")
    if status and status != "ok":
        text += f"  [{status}]"
    return text


def _internal(trace: Trace, name: str, rows: int | None = None) -> np.ndarray:
    if name not in trace.internals:
        have = ", ".join(sorted(trace.internals)) or "none"
        raise SlfmError(f"trace has no controller signal {name!r} (has: {have})")
    value = np.atleast_2d(trace.internals[name])
    if value.shape[-1] != len(trace) or (rows is not None and value.shape[0] < rows):
        raise SlfmError(
            f"controller signal {name!r} has shape {value.shape}, expected "
            f"({rows or 'k'}, {len(trace)})"
        )
    return value


def _band(ax: Axes, t: np.ndarray, bound: np.ndarray, label: str) -> None:
    """Shade |value| < bound and draw its edges dashed."""
    ax.fill_between(t, -bound, bound, color=BAND_COLOR, alpha=BAND_ALPHA, linewidth=0, label=label)
    ax.plot(t, bound, color=BAND_COLOR, linestyle="--", linewidth=0.9)
    ax.plot(t, -bound, color=BAND_COLOR, linestyle="--", linewidth=0.9)


def _finish(ax: Axes, ylabel: str, xlabel: bool = True, legend: bool = True) -> None:
    ax.set_ylabel(ylabel)
    if xlabel:
        ax.set_xlabel("t [s]")
    ax.grid(True, alpha=0.3)
    if legend:
        ax.legend(loc="upper right", fontsize="small", framealpha=0.85)


def _grid4(title: str) -> tuple[Figure, list[Axes]]:
    fig = _figure(FIGSIZE_GRID)
    axes = list(fig.subplots(2, 2, sharex=True).flat)
    fig.suptitle(title)
    return fig, axes


# -- Figs. 4-12: one run ---------------------------------------------------------------------


def tracking_figure(trace: Trace) -> Figure:
    """Fig. 4: tip angle y = x1 and reference y_d inside ±k_c1, and S1 = y − y_d below."""
    fig = _figure(FIGSIZE_TWO)
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    _band(top, trace.t, trace.kc[0], "±k_c1")
    top.plot(trace.t, trace.y_d, color=COLORS["reference"], linestyle="--", label="y_d")
    top.plot(trace.t, trace.x[0], color="C0", label="y = x1")
    _finish(top, "tip angle [rad]", xlabel=False)
    top.set_title(_titled("Tracking and constraint k_c1 (Fig. 4)", trace))
    bottom.plot(trace.t, trace.error, color="C3", label="S1 = y − y_d")
    bottom.axhline(0.0, color="0.5", linewidth=0.6)
    _finish(bottom, "S1 [rad]")
    return fig


def state_figure(trace: Trace, index: int) -> Figure:
    """Figs. 5-7: state x_index (2, 3 or 4) inside ±k_c,index."""
    if index not in (1, 2, 3, 4):
        raise SlfmError(f"state index must be 1, 2, 3 or 4, got {index!r}")
    i = index - 1
    fig = _figure(FIGSIZE_ONE)
    ax = fig.subplots()
    _band(ax, trace.t, trace.kc[i], f"±k_c{index}")
    ax.plot(trace.t, trace.x[i], color="C0", label=f"x{index}")
    _finish(ax, f"x{index}: {STATE_MEANING[i]} [{STATE_UNITS[i]}]")
    paper = {2: " (Fig. 5)", 3: " (Fig. 6)", 4: " (Fig. 7)"}.get(index, "")
    ax.set_title(_titled(f"x{index} and constraint k_c{index}{paper}", trace))
    return fig


def weight_norm_figure(trace: Trace, indices: Sequence[int] = (2, 4)) -> Figure:
    """Fig. 8: norms ‖Ŵ_i‖ of the RBF weight estimates (internals ``W_norm``, (4, n))."""
    w = _internal(trace, "W_norm", rows=max(indices))
    fig = _figure((7.0, 2.4 + 1.6 * len(indices)))
    axes = np.atleast_1d(fig.subplots(len(indices), 1, sharex=True))
    for k, (ax, i) in enumerate(zip(axes, indices, strict=True)):
        ax.plot(trace.t, w[i - 1], color=f"C{i - 1}", label=f"‖Ŵ{i}‖")
        _finish(ax, f"‖Ŵ{i}‖ [-]", xlabel=k == len(indices) - 1)
    axes[0].set_title(_titled("RBF weight norms (Fig. 8)", trace))
    return fig


def _four_signals(trace: Trace, key: str, symbol: str, title: str, units: Sequence[str]) -> Figure:
    """A 2×2 grid of the internal signal ``key`` (4, n), panel i labelled symbol_i [units_i]."""
    values = _internal(trace, key, rows=4)
    fig, axes = _grid4(_titled(title, trace))
    for i, ax in enumerate(axes):
        ax.plot(trace.t, values[i], color=f"C{i}", label=f"{symbol}{i + 1}")
        _finish(ax, f"{symbol}{i + 1} [{units[i]}]", xlabel=i >= 2)
    return fig


def adaptive_gain_figure(trace: Trace) -> Figure:
    """Fig. 9: adaptive gains Λ_i, i = 1..4 (internals ``Lambda``, (4, n))."""
    return _four_signals(trace, "Lambda", "Λ", "Adaptive gains Λ_i (Fig. 9)", ("-",) * 4)


def compensation_figure(trace: Trace) -> Figure:
    """Fig. 10: compensating signals r_i of the command filters (internals ``r``, (4, n))."""
    return _four_signals(trace, "r", "r", "Compensating signals r_i (Fig. 10)", STATE_UNITS)


def compensated_error_figure(trace: Trace) -> Figure:
    """Fig. 11: compensated errors v_i = S_i − r_i inside their barriers ±k_bi."""
    v = _internal(trace, "v", rows=4)
    kb = _internal(trace, "kb", rows=4)
    fig, axes = _grid4(_titled("Compensated errors v_i and barriers k_bi (Fig. 11)", trace))
    for i, ax in enumerate(axes):
        _band(ax, trace.t, kb[i], f"±k_b{i + 1}")
        ax.plot(trace.t, v[i], color=f"C{i}", label=f"v{i + 1}")
        _finish(ax, f"v{i + 1} [{STATE_UNITS[i]}]", xlabel=i >= 2)
    return fig


def control_figure(trace: Trace) -> Figure:
    """Fig. 12: motor torque u (held between control updates)."""
    fig = _figure(FIGSIZE_ONE)
    ax = fig.subplots()
    ax.step(trace.t, trace.u, where="post", color="C0", linewidth=1.0, label="u")
    _finish(ax, "u [N·m]")
    ax.set_title(_titled("Control input (Fig. 12)", trace))
    return fig


ZOOM_SPAN = 0.3
"""Length of the transient zoom [s]: the initial torque spike and deflection peak of the
tuned runs lie in the first 0.2 s, invisible at the 20 s scale of Figs. 4-12."""


def transient_figure(trace: Trace, span: float = ZOOM_SPAN) -> Figure:
    """The first ``span`` seconds: y and y_d, S1, the deflection x3 inside ±k_c3, and u."""
    keep = trace.t <= trace.t[0] + span + 1e-12 if len(trace) else slice(None)
    t = trace.t[keep]
    fig = _figure((7.0, 7.2))
    axes = fig.subplots(4, 1, sharex=True)
    axes[0].plot(t, trace.y_d[keep], color=COLORS["reference"], linestyle="--", label="y_d")
    axes[0].plot(t, trace.x[0][keep], color="C0", label="y = x1")
    _finish(axes[0], "tip angle [rad]", xlabel=False)
    axes[1].plot(t, trace.error[keep], color="C3", label="S1 = y − y_d")
    axes[1].axhline(0.0, color="0.5", linewidth=0.6)
    _finish(axes[1], "S1 [rad]", xlabel=False)
    _band(axes[2], t, trace.kc[2][keep], "±k_c3")
    axes[2].plot(t, trace.x[2][keep], color="C0", label="x3 = α")
    _finish(axes[2], "deflection x3 [rad]", xlabel=False)
    axes[3].step(t, trace.u[keep], where="post", color="C0", linewidth=1.0, label="u")
    _finish(axes[3], "u [N·m]")
    axes[0].set_title(_titled(f"The first {span:g} s (zoom of Figs. 4, 6, 12)", trace))
    return fig


def stopped_figure(trace: Trace) -> Figure:
    """A run the monitor stopped: x1..x4 inside ±k_ci and u up to the stop, and the reason."""
    fig = _figure((10.0, 7.0))
    axes = fig.subplots(3, 2, sharex=True)
    style = {"marker": "o", "markersize": 3} if len(trace) < 20 else {}
    for i, ax in enumerate(axes.flat[:4]):
        _band(ax, trace.t, trace.kc[i], f"±k_c{i + 1}")
        ax.plot(trace.t, trace.x[i], color="C0", label=f"x{i + 1}", **style)
        _finish(ax, f"x{i + 1} [{STATE_UNITS[i]}]", xlabel=False)
    ax_u, ax_note = axes[2]
    ax_u.plot(trace.t, trace.u, color="C0", label="u", **style)
    _finish(ax_u, "u [N·m]")
    reason = f"{trace.meta.get('status', 'stopped')}: {trace.meta.get('message', '')}"
    ax_note.axis("off")
    ax_note.text(
        0.0,
        0.9,
        "\n".join(textwrap.wrap(reason, 48)),
        transform=ax_note.transAxes,
        va="top",
        ha="left",
    )
    ax_note.set_xlabel("t [s]")
    fig.suptitle(_titled("The run was stopped by the monitor", trace))
    return fig


# -- Figs. 13-14: several controllers ---------------------------------------------------------


def _check_traces(traces: Mapping[str, Trace]) -> None:
    if not traces:
        raise SlfmError("need at least one trace to compare")


def _run_label(name: str, trace: Trace) -> str:
    status = trace.meta.get("status")
    if status and status != "ok" and len(trace):
        return f"{name} [{status} at {float(trace.t[-1]):.3g} s]"
    return name


def _healthy(trace: Trace) -> bool:
    return trace.meta.get("status", "ok") == "ok"


def _common_setting(traces: Mapping[str, Trace]) -> str:
    """The words "scenario S on plant P" for what the traces share (empty if neither)."""

    def shared(key: str) -> str | None:
        values = {str(tr.meta.get(key)) for tr in traces.values() if tr.meta.get(key)}
        return values.pop() if len(values) == 1 else None

    scenario, plant = shared("scenario"), shared("plant")
    parts = ([f"scenario {scenario}"] if scenario else []) + ([f"{plant} plant"] if plant else [])
    return ", ".join(parts)


def _set_title(what: str, traces: Mapping[str, Trace]) -> str:
    setting = _common_setting(traces)
    return f"{what}\n{setting}" if setting else what


def _limit_to(ax: Axes, values: Sequence[np.ndarray]) -> None:
    """Set the y range to cover ``values``, so a diverged run does not flatten the others."""
    finite = [v[np.isfinite(v)] for v in values]
    finite = [v for v in finite if v.size]
    if not finite:
        return
    lo, hi = min(float(v.min()) for v in finite), max(float(v.max()) for v in finite)
    pad = 0.15 * (hi - lo) if hi > lo else max(abs(hi), 1e-3)
    ax.set_ylim(lo - pad, hi + pad)


def compare_tracking_figure(traces: Mapping[str, Trace]) -> Figure:
    """Fig. 13: tip angle y of each controller (name → trace) against y_d.

    A run that stopped early (diverged, barrier breach) is marked in the legend, and the y
    range is set by the runs that completed, when there are any.
    """
    _check_traces(traces)
    fig = _figure(FIGSIZE_ONE)
    ax = fig.subplots()
    longest = max(traces.values(), key=len)
    ax.plot(
        longest.t,
        longest.y_d,
        color=COLORS["reference"],
        linestyle="--",
        linewidth=1.6,
        label="y_d",
    )
    for k, (name, tr) in enumerate(traces.items()):
        ax.plot(
            tr.t,
            tr.x[0],
            color=COLORS.get(name, f"C{k}"),
            linewidth=1.0,
            label=_run_label(name, tr),
        )
    healthy = [tr.x[0] for tr in traces.values() if _healthy(tr)]
    if healthy and len(healthy) < len(traces):
        _limit_to(ax, [*healthy, longest.y_d])
    _finish(ax, "tip angle y [rad]")
    ax.set_title(_set_title("Tip angle tracking, controllers compared (Fig. 13)", traces))
    return fig


def compare_error_figure(traces: Mapping[str, Trace]) -> Figure:
    """Fig. 14: tracking error S1 = y − y_d of each controller, with its RMS in the legend."""
    _check_traces(traces)
    fig = _figure(FIGSIZE_ONE)
    ax = fig.subplots()
    for k, (name, tr) in enumerate(traces.items()):
        rms = float(np.sqrt(np.mean(tr.error**2))) if len(tr) else float("nan")
        ax.plot(
            tr.t,
            tr.error,
            color=COLORS.get(name, f"C{k}"),
            linewidth=1.0,
            label=f"{_run_label(name, tr)} (RMS {rms:.4g} rad)",
        )
    healthy = [tr.error for tr in traces.values() if _healthy(tr)]
    if healthy and len(healthy) < len(traces):
        _limit_to(ax, healthy)
    ax.axhline(0.0, color="0.5", linewidth=0.6)
    _finish(ax, "S1 = y − y_d [rad]")
    ax.set_title(_set_title("Tracking error, controllers compared (Fig. 14)", traces))
    return fig


# -- model vs physics ---------------------------------------------------------------------

PLANT_SIGNALS: dict[str, tuple[str, str, bool]] = {
    "y": ("tip angle y", "rad", False),
    "alpha": ("deflection α", "rad", False),
    "u": ("torque u", "N·m", True),
}
"""Signals compared across plants: name → (label, unit, held between samples)."""


def _signal(trace: Trace, name: str) -> np.ndarray:
    return {"y": trace.x[0], "alpha": trace.x[2], "u": trace.u}[name]


def resample(
    t_src: np.ndarray, values: np.ndarray, t_dst: np.ndarray, hold: bool = False
) -> np.ndarray:
    """Values of a sampled signal at times ``t_dst`` (inside the source's time span).

    Linear interpolation, or zero-order hold (the last sample at or before each time) for a
    held signal such as the torque u.
    """
    if hold:
        idx = np.searchsorted(t_src, t_dst, side="right") - 1
        return values[np.clip(idx, 0, len(t_src) - 1)]
    return np.interp(t_dst, t_src, values)


def common_time(reference: Trace, others: Sequence[Trace]) -> np.ndarray:
    """The reference's sample times inside the span every trace covers [s]."""
    t0 = max(float(tr.t[0]) for tr in (reference, *others))
    t1 = min(float(tr.t[-1]) for tr in (reference, *others))
    t = reference.t[(reference.t >= t0 - 1e-12) & (reference.t <= t1 + 1e-12)]
    if t.size < 2:
        raise SlfmError(f"traces share no time span to compare (common span [{t0:g}, {t1:g}] s)")
    return t


def _pick_reference(traces: Mapping[str, Trace], reference: str | None) -> str:
    if not traces:
        raise SlfmError("need at least one trace to compare")
    if reference is None:
        reference = "mujoco" if "mujoco" in traces else next(iter(traces))
    if reference not in traces:
        raise SlfmError(f"reference {reference!r} is not among the traces ({', '.join(traces)})")
    return reference


def differences(
    traces: Mapping[str, Trace], reference: str | None = None
) -> tuple[str, np.ndarray, dict[str, dict[str, np.ndarray]]]:
    """Differences of each trace's y, α, u to the reference's, on a common time grid.

    Returns:
        (reference name, t (m,) [s], {name: {signal: Δ (m,)}}) for every non-reference name;
        Δ = signal(name) − signal(reference).
    """
    ref_name = _pick_reference(traces, reference)
    ref = traces[ref_name]
    others = {k: v for k, v in traces.items() if k != ref_name}
    t = common_time(ref, list(others.values()))
    out: dict[str, dict[str, np.ndarray]] = {}
    for name, tr in others.items():
        out[name] = {}
        for sig, (_, _, hold) in PLANT_SIGNALS.items():
            mine = resample(tr.t, _signal(tr, sig), t, hold)
            theirs = resample(ref.t, _signal(ref, sig), t, hold)
            out[name][sig] = mine - theirs
    return ref_name, t, out


def difference_table(
    traces: Mapping[str, Trace], reference: str | None = None
) -> dict[str, dict[str, dict[str, float]]]:
    """Max and RMS of the differences to the reference (MuJoCo by default).

    Returns:
        ``{name: {"y" | "alpha" | "u": {"max": max|Δ|, "rms": RMS Δ}}}`` in [rad] or [N·m],
        one entry per non-reference trace.
    """
    _, _, diffs = differences(traces, reference)
    return {
        name: {
            sig: {"max": float(np.max(np.abs(d))), "rms": float(np.sqrt(np.mean(d**2)))}
            for sig, d in sigs.items()
        }
        for name, sigs in diffs.items()
    }


def format_difference_table(
    table: Mapping[str, Mapping[str, Mapping[str, float]]], reference: str = "mujoco"
) -> str:
    """The :func:`difference_table` as a Markdown table."""
    head = ["plant"]
    for sig, (_, unit, _) in PLANT_SIGNALS.items():
        head += [f"max \\|Δ{sig}\\| [{unit}]", f"RMS Δ{sig} [{unit}]"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for name, sigs in table.items():
        cells = [f"{name} − {reference}"]
        for sig in PLANT_SIGNALS:
            cells += [f"{sigs[sig]['max']:.3e}", f"{sigs[sig]['rms']:.3e}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plant_overlay_figure(
    traces: Mapping[str, Trace], reference: str | None = None, title: str | None = None
) -> Figure:
    """The same input on several plants: y, α, u overlaid (left) and Δ to the reference (right).

    Args:
        traces: Plant name → trace (e.g. ``mujoco``, ``integer``, ``fractional``).
        reference: Name of the trace the differences are taken against (``mujoco`` if
            present, else the first).
        title: Figure title; a default names the reference.
    """
    ref_name, t = _pick_reference(traces, reference), None
    diffs: dict[str, dict[str, np.ndarray]] = {}
    note = ""
    if len(traces) > 1:
        try:
            ref_name, t, diffs = differences(traces, reference)
        except SlfmError as exc:  # e.g. a run that stopped at t = 0: still show the signals
            note = str(exc)
    fig = _figure((11.0, 7.6))
    axes = fig.subplots(len(PLANT_SIGNALS), 2, sharex=True)
    for row, (sig, (label, unit, hold)) in enumerate(PLANT_SIGNALS.items()):
        left, right = axes[row]
        last = row == len(PLANT_SIGNALS) - 1
        for k, (name, tr) in enumerate(traces.items()):
            color = COLORS.get(name, f"C{k}")
            width, style = (2.2, "-") if name == ref_name else (1.0, "--")
            if hold:
                left.step(
                    tr.t,
                    _signal(tr, sig),
                    where="post",
                    color=color,
                    linewidth=width,
                    linestyle=style,
                    label=name,
                )
            else:
                left.plot(
                    tr.t,
                    _signal(tr, sig),
                    color=color,
                    linewidth=width,
                    linestyle=style,
                    label=name,
                )
        _finish(left, f"{label} [{unit}]", xlabel=last)
        for k, (name, d) in enumerate(diffs.items()):
            color = COLORS.get(name, f"C{k + 1}")
            peak = float(np.max(np.abs(d[sig])))
            right.plot(
                t, d[sig], color=color, linewidth=1.0, label=f"{name} − {ref_name} (max {peak:.2e})"
            )
        right.axhline(0.0, color="0.5", linewidth=0.6)
        _finish(right, f"Δ {label} [{unit}]", xlabel=last, legend=bool(diffs))
        if note:
            right.text(
                0.5,
                0.5,
                note,
                transform=right.transAxes,
                ha="center",
                va="center",
                wrap=True,
                color="0.3",
            )
    axes[0][0].set_title("signals")
    axes[0][1].set_title(f"difference to {ref_name}")
    fig.suptitle(title or f"Model vs physics: the same input on each plant (reference {ref_name})")
    return fig


DIFFERENCES_STEM = "plants_differences"
"""``plants_differences.{json,md}``: the :func:`difference_table` beside ``plants.png``."""


def write_plant_comparison(
    traces: Mapping[str, Trace], out: str | Path, title: str | None = None, dpi: int = 120
) -> tuple[list[Path], dict]:
    """``out/plants.png`` and, when the runs share a time span, the difference table.

    Returns:
        (paths written, the :func:`difference_table` or ``{"error": why there is none}``).
    """
    out = Path(out)
    ref = _pick_reference(traces, None)
    written = [
        save_figure(plant_overlay_figure(traces, ref, title=title), out / "plants.png", dpi=dpi)
    ]
    try:
        table = difference_table(traces, ref)
    except SlfmError as exc:  # e.g. a run that stopped at once: no common span
        return written, {"error": str(exc)}
    written.append(
        write_json(out / f"{DIFFERENCES_STEM}.json", {"reference": ref, "differences": table})
    )
    md = out / f"{DIFFERENCES_STEM}.md"
    with atomic_path(md) as tmp:
        Path(tmp).write_text(format_difference_table(table, ref) + "\n")
    written.append(md)
    return written, table


# -- several runs of anything: a legend from what differs ----------------------------------

VOLATILE_META = (
    "message",
    "status",
    "steps",
    "wall_time_s",
    "plant_time",
    "warnings",
    "provenance",
    "params",
)
"""Metadata keys that describe how a run went, not what it was (left out of the labels);
``params`` repeats ``scenario_tables.plant``."""


def _flatten(meta: Mapping, prefix: str = "") -> dict[str, str]:
    out: dict[str, str] = {}
    for key, value in meta.items():
        if not prefix and key in VOLATILE_META:
            continue
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flatten(value, f"{name}."))
        else:
            out[name] = str(value)
    return out


def run_labels(traces: Mapping[str, Trace]) -> dict[str, str]:
    """Name → legend label built from the metadata that differs between the runs.

    ``scenario_tables.proposed.c`` is shown as ``proposed.c``; runs that differ in nothing
    recorded keep their names.
    """
    flat = {name: _flatten(tr.meta) for name, tr in traces.items()}
    keys = sorted(set().union(*flat.values()))
    differing = [k for k in keys if len({f.get(k) for f in flat.values()}) > 1]
    labels = {}
    for name, f in flat.items():
        parts = [f"{k.removeprefix('scenario_tables.')}={f.get(k, '—')}" for k in differing]
        labels[name] = ", ".join(parts) if parts else name
    if len(set(labels.values())) < len(labels):  # e.g. the same run twice
        labels = {name: f"{name}: {label}" for name, label in labels.items()}
    return labels


def plot_overlay(run_dirs: Sequence[str | Path], out_dir: str | Path, dpi: int = 120) -> list[Path]:
    """Overlay any set of saved runs: Figs. 13-14 and y, α, u with Δ to the first run.

    The legend of each run is what differs in its metadata from the others
    (:func:`run_labels`), so two runs of one controller with different gains are told apart.
    """
    if len(run_dirs) < 2:
        raise SlfmError("an overlay needs at least two run directories")
    loaded = {}
    for k, run_dir in enumerate(run_dirs):
        loaded[f"{k + 1}:{Path(run_dir).name}"] = Trace.load(run_dir)
    labels = run_labels(loaded)
    traces = {labels[name]: tr for name, tr in loaded.items()}
    first = next(iter(traces))
    out = Path(out_dir)
    figs = {
        "overlay_tracking": compare_tracking_figure(traces),
        "overlay_error": compare_error_figure(traces),
        "overlay_signals": plant_overlay_figure(
            traces, first, title=f"{len(traces)} runs overlaid; Δ to the first"
        ),
    }
    return _write_all(figs, out, dpi)


def search_figure(report: Mapping) -> Figure:
    """Objective against trial, and the parameter importances, of ``slfm tune``.

    From a ``search.json`` report: feasible trials as dots with the running best,
    infeasible ones as crosses at the top.
    """
    history = report["history"]
    fig = _figure(FIGSIZE_TWO)
    ax_obj, ax_imp = fig.subplots(2, 1, height_ratios=(3, 2))
    n = np.array([h["number"] for h in history])
    ok = np.array([bool(h["feasible"]) for h in history])
    value = np.array([np.nan if h["objective"] is None else h["objective"] for h in history])
    if ok.any():
        ax_obj.semilogy(n[ok], value[ok], "o", ms=4, color="C0", label="feasible trial")
        best = np.array([np.nan if b is None else b for b in report["running_best"]])
        ax_obj.semilogy(n, best, "-", color="k", lw=1.2, label="best so far")
        top = np.nanmax(value[ok]) * 1.5
    else:
        top = 1.0
    if (~ok).any():
        ax_obj.plot(
            n[~ok],
            np.full((~ok).sum(), top),
            "x",
            color=BAND_COLOR,
            label="infeasible (breach, saturation or unfinished)",
        )
    ax_obj.set_title(
        f"slfm tune {report['controller']} on {report['plant']}, "
        f"{report['scenario']}: {report['trials']} trials, seed {report['seed']}"
    )
    _finish(ax_obj, "RMSE of S1 [rad]", xlabel=False)
    ax_obj.set_xlabel("trial")
    imp = report.get("importances")
    if imp:
        names = list(imp)
        ax_imp.barh(names, [imp[k] for k in names], color="C0")
        ax_imp.invert_yaxis()
        ax_imp.set_xlabel("importance (PED-ANOVA)")
    else:
        ax_imp.text(
            0.5,
            0.5,
            "importances: too few trials",
            ha="center",
            va="center",
            transform=ax_imp.transAxes,
        )
        ax_imp.set_axis_off()
    return fig


def save_search_figure(report_path: str | Path, path: str | Path) -> Path:
    """Read ``search.json`` and write :func:`search_figure` to ``path``."""
    try:
        report = json.loads(Path(report_path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SlfmError(f"cannot read search report {str(report_path)!r}: {exc}") from None
    return save_figure(search_figure(report), path)


# -- files ---------------------------------------------------------------------------------


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix: png, pdf, svg) atomically."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    if fmt not in ("png", "pdf", "svg", "jpg", "jpeg"):
        raise SlfmError(f"figure path must end in .png, .pdf or .svg, got {str(path)!r}")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi)
    return path


# -- the rig: what the controller saw and what the actuator did -------------------------------


def has_rig(trace: Trace) -> bool:
    """True when the rig changed something: measured ≠ true state or applied ≠ commanded."""
    rig = trace.rig
    if "x_measured" not in rig or "u_applied" not in rig:
        return False
    return bool(np.any(rig["x_measured"] != trace.x) or np.any(rig["u_applied"] != trace.u))


def rig_state_figure(trace: Trace) -> Figure:
    """x1..x4 as measured (what the controller saw) over the true state, inside ±k_ci."""
    fig, axes = _grid4(f"Measured vs true state — {_title(trace)}")
    measured = trace.rig["x_measured"]
    for i, ax in enumerate(axes):
        _band(ax, trace.t, trace.kc[i], f"±k_c{i + 1}")
        ax.plot(trace.t, measured[i], color="C1", linewidth=0.7, label="measured")
        ax.plot(trace.t, trace.x[i], color="k", linewidth=1.0, label="true")
        _finish(ax, f"x{i + 1} [{STATE_UNITS[i]}]", xlabel=i >= 2, legend=i == 0)
    return fig


def rig_torque_figure(trace: Trace) -> Figure:
    """Commanded torque u and the torque the actuator applied (after limits, delay)."""
    fig = _figure(FIGSIZE_ONE)
    ax = fig.subplots()
    ax.step(trace.t, trace.u, where="post", color="C0", linewidth=0.7, label="commanded u")
    ax.step(
        trace.t, trace.rig["u_applied"], where="post", color="C3", linewidth=1.0, label="applied"
    )
    limit = trace.meta.get("control_limit")
    rig = trace.meta.get("rig", {})
    if limit is not None and rig.get("actuator") == "torque":
        for sign in (1, -1):
            ax.axhline(sign * limit, color="0.4", linestyle=":", linewidth=0.8)
    # Twice the applied range: a commanded spike far beyond the limit does not flatten it.
    _limit_to(ax, [2.0 * trace.rig["u_applied"]])
    _finish(ax, "torque [N·m]")
    ax.set_title(f"Commanded vs applied torque — {_title(trace)}")
    return fig


RUN_FIGURES: dict[str, tuple[Callable[[Trace], Figure], tuple[str, ...]]] = {
    "fig04_tracking": (tracking_figure, ()),
    "fig05_x2": (lambda tr: state_figure(tr, 2), ()),
    "fig06_x3": (lambda tr: state_figure(tr, 3), ()),
    "fig07_x4": (lambda tr: state_figure(tr, 4), ()),
    "fig08_weights": (lambda tr: weight_norm_figure(tr, (1, 2, 3, 4)), ("W_norm",)),
    "fig09_lambda": (adaptive_gain_figure, ("Lambda",)),
    "fig10_r": (compensation_figure, ("r",)),
    "fig11_v": (compensated_error_figure, ("v", "kb")),
    "fig12_u": (control_figure, ()),
    "transient": (transient_figure, ()),
}
"""Figures of a completed run: file stem → (function, controller signals it needs)."""


STOPPED_STEM = "stopped"


def run_figures(trace: Trace) -> dict[str, Figure]:
    """The figures of one run.

    A completed run: every figure of :data:`RUN_FIGURES` that the trace has the signals
    for, and with :func:`has_rig` the rig's two (``rig_states``, ``rig_torque``); a run the
    monitor stopped: the :func:`stopped_figure` alone.
    """
    if not _healthy(trace):
        return {STOPPED_STEM: stopped_figure(trace)}
    figs = {
        stem: fn(trace)
        for stem, (fn, needs) in RUN_FIGURES.items()
        if all(k in trace.internals for k in needs)
    }
    if has_rig(trace):
        figs.update(rig_states=rig_state_figure(trace), rig_torque=rig_torque_figure(trace))
    return figs


RUN_ORDER = ("proposed", "dsc", "smc", "lqr", "mujoco", "integer", "fractional", "beam")
"""Order in which runs of a directory are drawn (others follow, by name)."""


def _child_traces(run_dir: Path) -> dict[str, Trace]:
    def key(path: Path) -> tuple[int, str]:
        return (RUN_ORDER.index(path.name) if path.name in RUN_ORDER else len(RUN_ORDER), path.name)

    children = sorted((c for c in run_dir.iterdir() if (c / TRACE_FILE).is_file()), key=key)
    return {child.name: Trace.load(child) for child in children}


def plot_run(run_dir: str | Path, out_dir: str | Path | None = None, dpi: int = 120) -> list[Path]:
    """Write every figure of a run directory as PNG; return the paths written.

    - A run (``RUN_DIR/trace.npz``): Figs. 4-12, those its controller has signals for.
    - A directory of runs (``RUN_DIR/NAME/trace.npz``, e.g. from ``slfm compare``): each
      run's figures under ``OUT/NAME/``, and, across the runs, Figs. 13-14 if they differ
      in controller (and one of them completed), and the model-vs-physics overlay
      (``plants.png``) with its difference table (``plants_differences.json``, ``.md``) if
      they differ in plant.

    Args:
        run_dir: The run directory.
        out_dir: Where to write (default ``RUN_DIR/figures``).
        dpi: Resolution of the PNG files.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise SlfmError(f"run directory {str(run_dir)!r} does not exist")
    out = Path(out_dir) if out_dir is not None else run_dir / "figures"
    written: list[Path] = []
    if (run_dir / TRACE_FILE).is_file():
        written += _write_all(run_figures(Trace.load(run_dir)), out, dpi)
        return written
    children = _child_traces(run_dir)
    if not children:
        raise SlfmError(
            f"no {TRACE_FILE} in run directory {str(run_dir)!r} or in its subdirectories"
        )
    for name, trace in children.items():
        written += _write_all(run_figures(trace), out / name, dpi)
    if len(children) > 1:
        controllers = {tr.meta.get("controller") for tr in children.values()}
        plants = {tr.meta.get("plant") for tr in children.values()}
        if len(controllers) > 1 and any(_healthy(tr) for tr in children.values()):
            written += _write_all(
                {
                    "fig13_compare_tracking": compare_tracking_figure(children),
                    "fig14_compare_error": compare_error_figure(children),
                },
                out,
                dpi,
            )
        if len(plants) > 1:
            # Name each run by its plant when that is unambiguous, so "mujoco" is the reference.
            by_plant = {str(tr.meta.get("plant") or name): tr for name, tr in children.items()}
            if len(by_plant) < len(children):
                by_plant = children
            written += write_plant_comparison(by_plant, out, dpi=dpi)[0]
    return written


def _write_all(figs: Mapping[str, Figure], out: Path, dpi: int) -> list[Path]:
    paths = []
    for stem, fig in figs.items():
        paths.append(save_figure(fig, out / f"{stem}.png", dpi=dpi))
    return paths


__all__ = [
    "RUN_FIGURES",
    "RUN_ORDER",
    "adaptive_gain_figure",
    "beam_frequency_figure",
    "common_time",
    "compare_error_figure",
    "compare_tracking_figure",
    "compensated_error_figure",
    "compensation_figure",
    "control_figure",
    "difference_table",
    "differences",
    "format_difference_table",
    "has_rig",
    "plant_overlay_figure",
    "plot_overlay",
    "plot_run",
    "resample",
    "rig_state_figure",
    "rig_torque_figure",
    "run_figures",
    "run_labels",
    "save_figure",
    "state_figure",
    "stopped_figure",
    "tracking_figure",
    "transient_figure",
    "weight_norm_figure",
    "write_plant_comparison",
]


def beam_frequency_figure(table) -> Figure:
    """Natural frequencies of the clamped N-segment beam against N.

    Args:
        table: A :class:`slfm_mujoco.plant.beam.FrequencyTable`.

    Returns:
        Two panels: (a) ω_n [rad/s] against N with the Euler–Bernoulli values dashed;
        (b) |ω_n/ω_n,EB − 1| against N, log-log, with a slope −2 guide.
    """
    from matplotlib.ticker import NullFormatter

    n = np.array(table.segments, dtype=float)
    fig = Figure(figsize=(10, 4.2), layout="constrained")
    ax_w, ax_e = fig.subplots(1, 2)
    for k, exact in enumerate(table.exact):
        (line,) = ax_w.plot(n, table.frequencies[:, k], "o-", label=f"mode {k + 1}, chain")
        ax_w.axhline(
            exact,
            ls="--",
            color=line.get_color(),
            lw=0.8,
            label=f"mode {k + 1}, Euler–Bernoulli {exact:.2f} rad/s",
        )
        ax_e.loglog(
            n, np.abs(table.errors[:, k]), "o-", color=line.get_color(), label=f"mode {k + 1}"
        )
    finite = np.isfinite(table.errors[:, 0])
    anchor_n, anchor_e = n[finite][-1], abs(table.errors[finite, 0][-1])
    ax_e.loglog(n, anchor_e * (n / anchor_n) ** -2.0, "k:", label="slope −2")
    for ax in (ax_w, ax_e):
        ax.set_xscale("log")
        ax.set_xticks(n, [str(int(v)) for v in n])
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.grid(True, which="both", lw=0.3)
        ax.set_xlabel("segments N [–]")
    ax_w.set_yscale("log")
    ax_w.set_ylabel("natural frequency ω_n [rad/s]")
    ax_w.set_title("(a) clamped-hub frequencies")
    ax_w.legend(fontsize=7, loc="center right")
    ax_e.set_ylabel("relative error |ω_n/ω_n,EB − 1| [–]")
    ax_e.set_title("(b) convergence to Euler–Bernoulli")
    ax_e.legend(fontsize=8)
    fig.suptitle(
        f"N-segment beam, L = {table.beam.length:g} m, EI = {table.beam.ei:.4g} N·m², "
        f"ρA = {table.beam.rho_a:.4g} kg/m"
    )
    return fig
