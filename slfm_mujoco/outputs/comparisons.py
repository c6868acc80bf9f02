"""Figures of several runs: the paper's Figs. 13-14, model against physics, overlays.

=============  =================================  ======================================
paper          function                           signals
=============  =================================  ======================================
Fig. 13        :func:`compare_tracking_figure`    y of each controller against y_d
Fig. 14        :func:`compare_error_figure`       S1 of each controller
(ours)         :func:`plant_overlay_figure`       y, α, u of several plants and Δ to one
(ours)         :func:`difference_table`           max and RMS of those Δ
(ours)         :func:`plot_overlay`               any saved runs overlaid, labelled by
                                                  what differs (:mod:`.labels`)
(ours)         :func:`beam_frequency_figure`      the N-segment beam against Euler–Bernoulli
=============  =================================  ======================================
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.outputs.labels import run_labels, status_label
from slfm_mujoco.outputs.plotting import (
    COLORS,
    FIGSIZE_ONE,
    finish,
    finished_ok,
    held,
    limit_to,
    line,
    run_figure,
    save_figure,
    write_all,
)
from slfm_mujoco.sim.trace import Trace, atomic_path, write_json

# -- Figs. 13-14: several controllers ---------------------------------------------------------


def _check_traces(traces: Mapping[str, Trace]) -> None:
    if not traces:
        raise SlfmError("need at least one trace to compare")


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


def compare_tracking_figure(traces: Mapping[str, Trace]) -> Figure:
    """Fig. 13: tip angle y of each controller (name → trace) against y_d.

    A run that stopped early (diverged, barrier breach) is marked in the legend, and the y
    range is set by the runs that completed, when there are any.
    """
    _check_traces(traces)
    title = _set_title("Tip angle tracking, controllers compared (Fig. 13)", traces)
    fig, axes = run_figure(FIGSIZE_ONE, title_lines=title.count("\n") + 1)
    ax = axes[0, 0]
    longest = max(traces.values(), key=len)
    line(
        ax,
        longest.t,
        longest.y_d,
        color=COLORS["reference"],
        linestyle="--",
        linewidth=1.6,
        label="y_d",
    )
    for k, (name, tr) in enumerate(traces.items()):
        line(
            ax,
            tr.t,
            tr.x[0],
            color=COLORS.get(name, f"C{k}"),
            linewidth=1.0,
            label=status_label(name, tr),
        )
    healthy = [tr.x[0] for tr in traces.values() if finished_ok(tr)]
    if healthy and len(healthy) < len(traces):
        limit_to(ax, [*healthy, longest.y_d])
    finish(ax, "tip angle y [rad]")
    ax.set_title(title)
    return fig


def compare_error_figure(traces: Mapping[str, Trace]) -> Figure:
    """Fig. 14: tracking error S1 = y − y_d of each controller, with its RMS in the legend."""
    _check_traces(traces)
    title = _set_title("Tracking error, controllers compared (Fig. 14)", traces)
    fig, axes = run_figure(FIGSIZE_ONE, title_lines=title.count("\n") + 1)
    ax = axes[0, 0]
    for k, (name, tr) in enumerate(traces.items()):
        rms = float(np.sqrt(np.mean(tr.error**2))) if len(tr) else float("nan")
        line(
            ax,
            tr.t,
            tr.error,
            color=COLORS.get(name, f"C{k}"),
            linewidth=1.0,
            label=f"{status_label(name, tr)} (RMS {rms:.4g} rad)",
        )
    healthy = [tr.error for tr in traces.values() if finished_ok(tr)]
    if healthy and len(healthy) < len(traces):
        limit_to(ax, healthy)
    ax.axhline(0.0, color="0.5", linewidth=0.6)
    finish(ax, "S1 = y − y_d [rad]")
    ax.set_title(title)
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
    fig, axes = run_figure((11.0, 7.6), len(PLANT_SIGNALS), 2, title_lines=2, sharex=True)
    for row, (sig, (label, unit, hold)) in enumerate(PLANT_SIGNALS.items()):
        left, right = axes[row]
        last = row == len(PLANT_SIGNALS) - 1
        for k, (name, tr) in enumerate(traces.items()):
            color = COLORS.get(name, f"C{k}")
            width, style = (2.2, "-") if name == ref_name else (1.0, "--")
            if hold:
                held(
                    left,
                    tr.t,
                    _signal(tr, sig),
                    color=color,
                    linewidth=width,
                    linestyle=style,
                    label=name,
                )
            else:
                line(
                    left,
                    tr.t,
                    _signal(tr, sig),
                    color=color,
                    linewidth=width,
                    linestyle=style,
                    label=name,
                )
        finish(left, f"{label} [{unit}]", xlabel=last)
        for k, (name, d) in enumerate(diffs.items()):
            color = COLORS.get(name, f"C{k + 1}")
            peak = float(np.max(np.abs(d[sig])))
            line(
                right,
                np.asarray(t),
                d[sig],
                color=color,
                linewidth=1.0,
                label=f"{name} − {ref_name} (max {peak:.2e})",
            )
        right.axhline(0.0, color="0.5", linewidth=0.6)
        finish(right, f"Δ {label} [{unit}]", xlabel=last, legend=bool(diffs))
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
    return write_all(figs, out, dpi)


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
