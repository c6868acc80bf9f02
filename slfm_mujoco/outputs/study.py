"""Figures of a Monte Carlo study, from its rows (the lines of ``samples.csv``).

==============================  ===========================================================
function                        shows
==============================  ===========================================================
:func:`histogram_figure`        RMSE, peak torque and max |S1| after settling over the samples
:func:`metric_vs_key_figure`    RMSE against each varied key, held/broken constraints marked
:func:`success_map_figure`      P(all constraints held) over a two-key grid
==============================  ===========================================================
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

HISTOGRAM_METRICS = (("rmse", "RMSE of S1 [rad]"), ("peak_torque", "peak |u| [N·m]"),
                     ("max_abs_error_after_settle", "max |S1| after settling [rad]"))


def _column(rows: Sequence[dict[str, Any]], key: str) -> np.ndarray:
    return np.array([np.nan if r.get(key) is None else float(r[key]) for r in rows])


def histogram_figure(rows: Sequence[dict[str, Any]], title: str = "") -> Figure:
    """One histogram per metric of :data:`HISTOGRAM_METRICS` over the finished samples."""
    fig = Figure(figsize=(10.0, 3.4), layout="constrained")
    axes = fig.subplots(1, len(HISTOGRAM_METRICS))
    finished = [r for r in rows if r["status"] == "ok"]
    for ax, (key, label) in zip(axes, HISTOGRAM_METRICS, strict=True):
        values = _column(finished, key)
        values = values[np.isfinite(values)]
        ax.hist(values, bins=max(5, min(40, int(np.sqrt(values.size)) + 1)), color="C0")
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
    fig.suptitle(title or f"{len(finished)} of {len(rows)} samples ran to the end")
    return fig


def metric_vs_key_figure(rows: Sequence[dict[str, Any]], keys: Sequence[str],
                         metric: str = "rmse") -> Figure:
    """``metric`` against each key's sampled value; crosses where a constraint broke."""
    fig = Figure(figsize=(3.6 * max(len(keys), 1), 3.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, max(len(keys), 1)))
    held = np.array([bool(r["constraints_satisfied"]) for r in rows])
    y = _column(rows, metric)
    for ax, key in zip(axes, keys, strict=False):
        x = _column(rows, key)
        ax.plot(x[held], y[held], "o", ms=3, color="C0", label="constraints held")
        ax.plot(x[~held], y[~held], "x", ms=4, color="C3", label="a constraint broke")
        ax.set_xlabel(key)
        ax.set_ylabel(metric)
    axes[0].legend(fontsize="small")
    return fig


def success_map_figure(rows: Sequence[dict[str, Any]], keys: tuple[str, str]) -> Figure:
    """P(all constraints held) at every point of a two-key grid (rows ``keys[0]``)."""
    xs = sorted({float(r[keys[0]]) for r in rows})
    ys = sorted({float(r[keys[1]]) for r in rows})
    held = np.zeros((len(xs), len(ys)))
    count = np.zeros((len(xs), len(ys)))
    for r in rows:
        i, j = xs.index(float(r[keys[0]])), ys.index(float(r[keys[1]]))
        count[i, j] += 1
        held[i, j] += bool(r["constraints_satisfied"])
    fig = Figure(figsize=(5.6, 4.4), layout="constrained")
    ax = fig.subplots()
    image = ax.imshow((held / np.maximum(count, 1)).T, origin="lower", aspect="auto",
                      vmin=0.0, vmax=1.0, cmap="RdYlGn",
                      extent=_extent(xs) + _extent(ys))
    fig.colorbar(image, ax=ax, label="P(all constraints held)")
    ax.set_xlabel(keys[0])
    ax.set_ylabel(keys[1])
    return fig


def _extent(values: list[float]) -> list[float]:
    """Cell edges around sorted grid values (one cell of width 1 for a single value)."""
    if len(values) == 1:
        return [values[0] - 0.5, values[0] + 0.5]
    half = (values[1] - values[0]) / 2
    return [values[0] - half, values[-1] + half]
