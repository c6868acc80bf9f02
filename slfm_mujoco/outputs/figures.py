"""Figures of one saved run: the paper's Figs. 4-12, the transient zoom and the rig.

Every function takes :class:`~slfm_mujoco.sim.trace.Trace` objects (never a simulator) and
returns a :class:`matplotlib.figure.Figure` built without pyplot, so no global figure state
is created or leaked (:mod:`~slfm_mujoco.outputs.plotting`). :func:`plot_run` writes them,
and for a folder of several runs the comparisons of :mod:`~slfm_mujoco.outputs.comparisons`.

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
(ours)         :func:`transient_figure`         y, S1, x3, u over the first 0.3 s
(ours)         :func:`stopped_figure`           x1..x4, u of a stopped run, and why
=============  ===============================  ========================================

A run the monitor stopped (``diverged``, ``barrier_breach``) gets one figure,
:func:`stopped_figure`, instead of Figs. 4-12: a run stopped at t = 0 has one sample, and
nine empty plots say less than one that names the reason.
"""

from __future__ import annotations

import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.outputs.comparisons import (
    compare_error_figure,
    compare_tracking_figure,
    write_plant_comparison,
)
from slfm_mujoco.outputs.plotting import (
    COLORS,
    FIGSIZE_ONE,
    FIGSIZE_TWO,
    STATE_MEANING,
    STATE_UNITS,
    band,
    finish,
    finished_ok,
    grid4,
    held,
    internal,
    limit_to,
    line,
    run_figure,
    run_title,
    titled,
    write_all,
)
from slfm_mujoco.sim.trace import TRACE_FILE, Trace

# -- Figs. 4-12: one run ---------------------------------------------------------------------


def tracking_figure(trace: Trace) -> Figure:
    """Fig. 4: tip angle y = x1 and reference y_d inside ±k_c1, and S1 = y − y_d below."""
    fig, axes = run_figure(FIGSIZE_TWO, 2, 1, sharex=True, height_ratios=(2, 1))
    top, bottom = axes[:, 0]
    band(top, trace.t, trace.kc[0], "±k_c1")
    line(top, trace.t, trace.y_d, color=COLORS["reference"], linestyle="--", label="y_d")
    line(top, trace.t, trace.x[0], color="C0", label="y = x1")
    finish(top, "tip angle [rad]", xlabel=False)
    top.set_title(titled("Tracking and constraint k_c1 (Fig. 4)", trace))
    line(bottom, trace.t, trace.error, color="C3", label="S1 = y − y_d")
    bottom.axhline(0.0, color="0.5", linewidth=0.6)
    finish(bottom, "S1 [rad]")
    return fig


def state_figure(trace: Trace, index: int) -> Figure:
    """Figs. 5-7: state x_index (2, 3 or 4) inside ±k_c,index."""
    if index not in (1, 2, 3, 4):
        raise SlfmError(f"state index must be 1, 2, 3 or 4, got {index!r}")
    i = index - 1
    fig, axes = run_figure(FIGSIZE_ONE)
    ax = axes[0, 0]
    band(ax, trace.t, trace.kc[i], f"±k_c{index}")
    line(ax, trace.t, trace.x[i], color="C0", label=f"x{index}")
    finish(ax, f"x{index}: {STATE_MEANING[i]} [{STATE_UNITS[i]}]")
    paper = {2: " (Fig. 5)", 3: " (Fig. 6)", 4: " (Fig. 7)"}.get(index, "")
    ax.set_title(titled(f"x{index} and constraint k_c{index}{paper}", trace))
    return fig


def weight_norm_figure(trace: Trace, indices: Sequence[int] = (2, 4)) -> Figure:
    """Fig. 8: norms ‖Ŵ_i‖ of the RBF weight estimates (internals ``W_norm``, (4, n))."""
    w = internal(trace, "W_norm", rows=max(indices))
    fig, grid = run_figure((7.0, 2.4 + 1.6 * len(indices)), len(indices), 1, sharex=True)
    axes = grid[:, 0]
    for k, (ax, i) in enumerate(zip(axes, indices, strict=True)):
        line(ax, trace.t, w[i - 1], color=f"C{i - 1}", label=f"‖Ŵ{i}‖")
        finish(ax, f"‖Ŵ{i}‖ [-]", xlabel=k == len(indices) - 1)
    axes[0].set_title(titled("RBF weight norms (Fig. 8)", trace))
    return fig


def _four_signals(trace: Trace, key: str, symbol: str, title: str, units: Sequence[str]) -> Figure:
    """A 2×2 grid of the internal signal ``key`` (4, n), panel i labelled symbol_i [units_i]."""
    values = internal(trace, key, rows=4)
    fig, axes = grid4(titled(title, trace))
    for i, ax in enumerate(axes):
        line(ax, trace.t, values[i], color=f"C{i}", label=f"{symbol}{i + 1}")
        finish(ax, f"{symbol}{i + 1} [{units[i]}]", xlabel=i >= 2)
    return fig


def adaptive_gain_figure(trace: Trace) -> Figure:
    """Fig. 9: adaptive gains Λ_i, i = 1..4 (internals ``Lambda``, (4, n))."""
    return _four_signals(trace, "Lambda", "Λ", "Adaptive gains Λ_i (Fig. 9)", ("-",) * 4)


def compensation_figure(trace: Trace) -> Figure:
    """Fig. 10: compensating signals r_i of the command filters (internals ``r``, (4, n))."""
    return _four_signals(trace, "r", "r", "Compensating signals r_i (Fig. 10)", STATE_UNITS)


def compensated_error_figure(trace: Trace) -> Figure:
    """Fig. 11: compensated errors v_i = S_i − r_i inside their barriers ±k_bi."""
    v = internal(trace, "v", rows=4)
    kb = internal(trace, "kb", rows=4)
    fig, axes = grid4(titled("Compensated errors v_i and barriers k_bi (Fig. 11)", trace))
    for i, ax in enumerate(axes):
        band(ax, trace.t, kb[i], f"±k_b{i + 1}")
        line(ax, trace.t, v[i], color=f"C{i}", label=f"v{i + 1}")
        finish(ax, f"v{i + 1} [{STATE_UNITS[i]}]", xlabel=i >= 2)
    return fig


def control_figure(trace: Trace) -> Figure:
    """Fig. 12: motor torque u (held between control updates)."""
    fig, axes = run_figure(FIGSIZE_ONE)
    ax = axes[0, 0]
    held(ax, trace.t, trace.u, color="C0", linewidth=1.0, label="u")
    finish(ax, "u [N·m]")
    ax.set_title(titled("Control input (Fig. 12)", trace))
    return fig


ZOOM_SPAN = 0.3
"""Length of the transient zoom [s]: the initial torque spike and deflection peak of the
tuned runs lie in the first 0.2 s, invisible at the 20 s scale of Figs. 4-12."""


def transient_figure(trace: Trace, span: float = ZOOM_SPAN) -> Figure:
    """The first ``span`` seconds: y and y_d, S1, the deflection x3 inside ±k_c3, and u."""
    keep = trace.t <= trace.t[0] + span + 1e-12 if len(trace) else slice(None)
    t = trace.t[keep]
    fig, grid = run_figure((7.0, 7.2), 4, 1, sharex=True)
    axes = grid[:, 0]
    line(axes[0], t, trace.y_d[keep], color=COLORS["reference"], linestyle="--", label="y_d")
    line(axes[0], t, trace.x[0][keep], color="C0", label="y = x1")
    finish(axes[0], "tip angle [rad]", xlabel=False)
    line(axes[1], t, trace.error[keep], color="C3", label="S1 = y − y_d")
    axes[1].axhline(0.0, color="0.5", linewidth=0.6)
    finish(axes[1], "S1 [rad]", xlabel=False)
    band(axes[2], t, trace.kc[2][keep], "±k_c3")
    line(axes[2], t, trace.x[2][keep], color="C0", label="x3 = α")
    finish(axes[2], "deflection x3 [rad]", xlabel=False)
    held(axes[3], t, trace.u[keep], color="C0", linewidth=1.0, label="u")
    finish(axes[3], "u [N·m]")
    axes[0].set_title(titled(f"The first {span:g} s (zoom of Figs. 4, 6, 12)", trace))
    return fig


def stopped_figure(trace: Trace) -> Figure:
    """A run the monitor stopped: x1..x4 inside ±k_ci and u up to the stop, and the reason."""
    title = titled("The run was stopped by the monitor", trace)
    fig, axes = run_figure((10.0, 7.0), 3, 2, title_lines=title.count("\n") + 1, sharex=True)
    style = {"marker": "o", "markersize": 3} if len(trace) < 20 else {}
    for i, ax in enumerate(axes.flat[:4]):
        band(ax, trace.t, trace.kc[i], f"±k_c{i + 1}")
        line(ax, trace.t, trace.x[i], color="C0", label=f"x{i + 1}", **style)
        finish(ax, f"x{i + 1} [{STATE_UNITS[i]}]", xlabel=False)
    ax_u, ax_note = axes[2]
    line(ax_u, trace.t, trace.u, color="C0", label="u", **style)
    finish(ax_u, "u [N·m]")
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
    fig.suptitle(title)
    return fig


# -- the rig: what the controller saw and what the actuator did -------------------------------


def has_rig(trace: Trace) -> bool:
    """True when the rig changed something: measured ≠ true state or applied ≠ commanded."""
    rig = trace.rig
    if "x_measured" not in rig or "u_applied" not in rig:
        return False
    return bool(np.any(rig["x_measured"] != trace.x) or np.any(rig["u_applied"] != trace.u))


def rig_state_figure(trace: Trace) -> Figure:
    """x1..x4 as measured (what the controller saw) over the true state, inside ±k_ci."""
    fig, axes = grid4(f"Measured vs true state — {run_title(trace)}")
    measured = trace.rig["x_measured"]
    for i, ax in enumerate(axes):
        band(ax, trace.t, trace.kc[i], f"±k_c{i + 1}")
        line(ax, trace.t, measured[i], color="C1", linewidth=0.7, label="measured")
        line(ax, trace.t, trace.x[i], color="k", linewidth=1.0, label="true")
        finish(ax, f"x{i + 1} [{STATE_UNITS[i]}]", xlabel=i >= 2, legend=i == 0)
    return fig


def rig_torque_figure(trace: Trace) -> Figure:
    """Commanded torque u and the torque the actuator applied (after limits, delay)."""
    fig, axes = run_figure(FIGSIZE_ONE, title_lines=1)
    ax = axes[0, 0]
    held(ax, trace.t, trace.u, color="C0", linewidth=0.7, label="commanded u")
    held(ax, trace.t, trace.rig["u_applied"], color="C3", linewidth=1.0, label="applied")
    limit = trace.meta.get("control_limit")
    rig = trace.meta.get("rig", {})
    if limit is not None and rig.get("actuator") == "torque":
        for sign in (1, -1):
            ax.axhline(sign * limit, color="0.4", linestyle=":", linewidth=0.8)
    # Twice the applied range: a commanded spike far beyond the limit does not flatten it.
    limit_to(ax, [2.0 * trace.rig["u_applied"]])
    finish(ax, "torque [N·m]")
    ax.set_title(f"Commanded vs applied torque — {run_title(trace)}")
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
    if not finished_ok(trace):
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
        written += write_all(run_figures(Trace.load(run_dir)), out, dpi)
        return written
    children = _child_traces(run_dir)
    if not children:
        raise SlfmError(
            f"no {TRACE_FILE} in run directory {str(run_dir)!r} or in its subdirectories"
        )
    for name, trace in children.items():
        written += write_all(run_figures(trace), out / name, dpi)
    if len(children) > 1:
        controllers = {tr.meta.get("controller") for tr in children.values()}
        plants = {tr.meta.get("plant") for tr in children.values()}
        if len(controllers) > 1 and any(finished_ok(tr) for tr in children.values()):
            written += write_all(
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
