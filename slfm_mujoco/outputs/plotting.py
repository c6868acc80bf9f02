"""What every figure shares: colours by name, sizes, bands, axis finish, atomic saving.

The figure modules (:mod:`~slfm_mujoco.outputs.figures` for one run,
:mod:`~slfm_mujoco.outputs.comparisons` for several, :mod:`~slfm_mujoco.outputs.study` for
studies and tuning) build :class:`matplotlib.figure.Figure` objects without pyplot, so no
global figure state is created or leaked; :func:`save_figure` writes one atomically.

Figures drawn for every run (:func:`run_figure`) have a fixed layout, margins in inches,
and no layout engine: constrained layout draws each figure twice (once to measure its
text) and cost about half of a figure's time. Their lines go through :func:`line`, which
keeps the first, lowest, highest and last sample of each time bin, two bins per pixel
column at :data:`MAX_DPI`: a 20 s run's 40,000 points become a few thousand, and the
picture is the same (tests/outputs/test_figure_layout.py compares the pixels). One-off
figures (studies, tuning) keep constrained layout (:func:`new_figure`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import ScalarFormatter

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
    "mpc": "C6",
    "rl": "C5",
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


MAX_DPI = 200
"""Resolution up to which a decimated line is drawn as the full one would be [1/in]."""
LEFT, RIGHT, BOTTOM = 0.95, 0.2, 0.55
"""Fixed margins of a run figure [in]: y tick labels and label; edge; x tick labels and label."""
TITLE_LINE, TITLE_EDGE = 0.22, 0.12
"""Height of one title line and the space above the titles [in]."""
ROW_GAP, COLUMN_GAP = 0.3, 1.0
"""Space between rows sharing the time axis, and between columns (y labels) [in]."""


def new_figure(size: tuple[float, float]) -> Figure:
    """A figure of ``size`` [in] with constrained layout, built without pyplot (one-off figures)."""
    return Figure(figsize=size, layout="constrained")


def run_figure(
    size: tuple[float, float],
    rows: int = 1,
    cols: int = 1,
    title_lines: int = 2,
    **subplots: Any,
) -> tuple[Figure, np.ndarray]:
    """A figure of ``size`` [in] and its ``rows`` × ``cols`` axes (2-D array), at a fixed layout.

    ``title_lines`` lines of title fit above the top row; ``subplots`` go to
    :meth:`Figure.subplots` (``sharex``, ``height_ratios``).
    """
    width, height = size
    top = title_lines * TITLE_LINE + TITLE_EDGE
    axes_h = (height - top - BOTTOM - (rows - 1) * ROW_GAP) / rows
    axes_w = (width - LEFT - RIGHT - (cols - 1) * COLUMN_GAP) / cols
    grid = {
        "left": LEFT / width,
        "right": 1.0 - RIGHT / width,
        "bottom": BOTTOM / height,
        "top": 1.0 - top / height,
        "hspace": ROW_GAP / axes_h,
        "wspace": COLUMN_GAP / axes_w,
    }
    fig = Figure(figsize=size)
    axes = fig.subplots(rows, cols, squeeze=False, gridspec_kw=grid, **subplots)
    return fig, axes


def decimated(t: np.ndarray, y: np.ndarray, bins: int) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` cut to the first, lowest, highest and last sample of ``bins`` equal time bins.

    In time order (the lowest and highest at the bin's middle time), so a line drawn at one
    pixel column per bin or more covers the same pixels as the full line; a NaN stays a gap.
    Returned unchanged when it has at most 4 samples per bin or its times are not finite.
    """
    n = len(t)
    if n <= 4 * bins or not (np.isfinite(t[0]) and np.isfinite(t[-1])) or t[-1] <= t[0]:
        return t, y
    edges = np.linspace(t[0], t[-1], bins + 1)[1:-1]
    starts = np.unique(np.concatenate(([0], np.searchsorted(t, edges))))
    starts = starts[starts < n]
    ends = np.append(starts[1:], n) - 1
    middle = 0.5 * (t[starts] + t[ends])
    times = np.stack((t[starts], middle, middle, t[ends]), axis=1).ravel()
    lo, hi = np.minimum.reduceat(y, starts), np.maximum.reduceat(y, starts)
    values = np.stack((y[starts], lo, hi, y[ends]), axis=1).ravel()
    return times, values


def _bins(ax: Axes) -> int:
    """Two time bins per pixel column of ``ax`` at :data:`MAX_DPI`."""
    figure = ax.get_figure(root=True)
    inches = figure.get_figwidth() if figure is not None else max(FIGSIZE_GRID)
    return max(int(np.ceil(2 * ax.get_position().width * inches * MAX_DPI)), 1)


def line(ax: Axes, t: np.ndarray, y: np.ndarray, **style: Any) -> None:
    """``ax.plot(t, y)`` of a long signal, decimated (:func:`decimated`)."""
    ax.plot(*decimated(np.asarray(t), np.asarray(y), _bins(ax)), **style)


def held(ax: Axes, t: np.ndarray, y: np.ndarray, **style: Any) -> None:
    """``ax.step(t, y, where="post")`` of a signal held between updates, decimated."""
    ax.step(*decimated(np.asarray(t), np.asarray(y), _bins(ax)), where="post", **style)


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
    """Shade |value| < bound and draw its edges dashed (decimated, :func:`decimated`)."""
    t, bound = decimated(np.asarray(t), np.asarray(bound), _bins(ax))
    ax.fill_between(t, -bound, bound, color=BAND_COLOR, alpha=BAND_ALPHA, linewidth=0, label=label)
    ax.plot(t, bound, color=BAND_COLOR, linestyle="--", linewidth=0.9)
    ax.plot(t, -bound, color=BAND_COLOR, linestyle="--", linewidth=0.9)


def finish(ax: Axes, ylabel: str, xlabel: bool = True, legend: bool = True) -> None:
    """Label, grid and legend an axis the same way in every figure.

    Y tick labels of values under 1e-3 or of 1e4 and over are scaled by a power of ten
    written above the axis, so no tick label outgrows a fixed layout's margin.
    """
    ax.set_ylabel(ylabel)
    if isinstance(ax.yaxis.get_major_formatter(), ScalarFormatter):
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4))
    if xlabel:
        ax.set_xlabel("t [s]")
    ax.grid(True, alpha=0.3)
    if legend:
        ax.legend(loc="upper right", fontsize="small", framealpha=0.85)


def grid4(title: str) -> tuple[Figure, list[Axes]]:
    """A 2 × 2 grid sharing the time axis, for x1..x4 or the four steps of a design."""
    fig, axes = run_figure(FIGSIZE_GRID, 2, 2, title_lines=title.count("\n") + 1, sharex=True)
    fig.suptitle(title)
    return fig, list(axes.flat)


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


PNG_COLOURS = 256
"""Colours of a PNG's palette (:func:`save_figure`)."""


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix: png, pdf, svg) atomically.

    A PNG is written with a palette of :data:`PNG_COLOURS` colours (Pillow's fast octree,
    no dithering) instead of matplotlib's RGBA: a line plot's colours are its few line
    colours and their antialiased blends with the background, which the palette holds to
    a few levels in 255 (no figure of ours looks different; the test measures it), and the
    file is about 2.5 times smaller (issue 34: ``slfm reproduce``'s 288 figures took 19 MB).
    The raw RGBA is taken from matplotlib without a PNG encode of its own.
    """
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    if fmt not in ("png", "pdf", "svg", "jpg", "jpeg"):
        raise SlfmError(f"figure path must end in .png, .pdf or .svg, got {str(path)!r}")
    with atomic_path(path) as tmp:
        if fmt == "png":
            palette_image(fig, dpi).save(tmp, format="png")
        else:
            fig.savefig(tmp, format=fmt, dpi=dpi)
    return path


def palette_image(fig: Figure, dpi: int) -> Any:
    """``fig`` rendered at ``dpi`` as a Pillow image of :data:`PNG_COLOURS` colours (mode P)."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    fig.savefig(buf, format="rgba", dpi=dpi)
    width, height = (int(v) for v in fig.get_size_inches() * dpi)  # Agg's canvas size
    raw = buf.getvalue()
    if len(raw) != 4 * width * height:
        raise SlfmError(f"figure of {len(raw)} bytes is not {width} x {height} RGBA")
    rgb = Image.frombuffer("RGBA", (width, height), raw, "raw", "RGBA", 0, 1).convert("RGB")
    return rgb.quantize(PNG_COLOURS, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)


def write_all(figs: Mapping[str, Figure], out: Path, dpi: int) -> list[Path]:
    """Save every figure as ``out/STEM.png``; the paths written."""
    paths = []
    for stem, fig in figs.items():
        paths.append(save_figure(fig, out / f"{stem}.png", dpi=dpi))
    return paths
