"""What every figure shares: colours by name, sizes, bands, axis finish, atomic saving.

The figure modules (:mod:`~slfm_mujoco.outputs.figures` for one run,
:mod:`~slfm_mujoco.outputs.comparisons` for several, :mod:`~slfm_mujoco.outputs.study` for
studies and tuning) build :class:`matplotlib.figure.Figure` objects without pyplot, so no
global figure state is created or leaked; :func:`save_figure` writes one atomically.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.sim.trace import Trace, atomic_path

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


def new_figure(size: tuple[float, float]) -> Figure:
    """A figure of ``size`` [in] with constrained layout, built without pyplot."""
    return Figure(figsize=size, layout="constrained")


def titled(what: str, trace: Trace) -> str:
    """A two-line title, what the figure shows over which run, so neither is cut off."""
    run = run_title(trace)
    return f"{what}\n{run}" if run else what


def run_title(trace: Trace) -> str:
    """The run a figure shows: controller · plant · scenario (and a stop status)."""
    m = trace.meta
    parts = [str(m[k]) for k in ("controller", "plant", "scenario") if m.get(k)]
    text = " · ".join(parts)
    status = m.get("status")
    if status and status != "ok":
        text += f"  [{status}]"
    return text


def internal(trace: Trace, name: str, rows: int | None = None) -> np.ndarray:
    """Controller signal ``name`` of the trace, (k, n); a one-line error when absent."""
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


def band(ax: Axes, t: np.ndarray, bound: np.ndarray, label: str) -> None:
    """Shade |value| < bound and draw its edges dashed."""
    ax.fill_between(t, -bound, bound, color=BAND_COLOR, alpha=BAND_ALPHA, linewidth=0, label=label)
    ax.plot(t, bound, color=BAND_COLOR, linestyle="--", linewidth=0.9)
    ax.plot(t, -bound, color=BAND_COLOR, linestyle="--", linewidth=0.9)


def finish(ax: Axes, ylabel: str, xlabel: bool = True, legend: bool = True) -> None:
    """Label, grid and legend an axis the same way in every figure."""
    ax.set_ylabel(ylabel)
    if xlabel:
        ax.set_xlabel("t [s]")
    ax.grid(True, alpha=0.3)
    if legend:
        ax.legend(loc="upper right", fontsize="small", framealpha=0.85)


def grid4(title: str) -> tuple[Figure, list[Axes]]:
    """A 2 × 2 grid sharing the time axis, for x1..x4 or the four steps of a design."""
    fig = new_figure(FIGSIZE_GRID)
    axes = list(fig.subplots(2, 2, sharex=True).flat)
    fig.suptitle(title)
    return fig, axes


def finished_ok(trace: Trace) -> bool:
    """Whether the run ended ``ok`` (not stopped by the monitor)."""
    return trace.meta.get("status", "ok") == "ok"


def limit_to(ax: Axes, values: Sequence[np.ndarray]) -> None:
    """Set the y range to cover ``values``, so a diverged run does not flatten the others."""
    finite = [v[np.isfinite(v)] for v in values]
    finite = [v for v in finite if v.size]
    if not finite:
        return
    lo, hi = min(float(v.min()) for v in finite), max(float(v.max()) for v in finite)
    pad = 0.15 * (hi - lo) if hi > lo else max(abs(hi), 1e-3)
    ax.set_ylim(lo - pad, hi + pad)


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix: png, pdf, svg) atomically."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    if fmt not in ("png", "pdf", "svg", "jpg", "jpeg"):
        raise SlfmError(f"figure path must end in .png, .pdf or .svg, got {str(path)!r}")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi)
    return path


def write_all(figs: Mapping[str, Figure], out: Path, dpi: int) -> list[Path]:
    """Save every figure as ``out/STEM.png``; the paths written."""
    paths = []
    for stem, fig in figs.items():
        paths.append(save_figure(fig, out / f"{stem}.png", dpi=dpi))
    return paths
