"""Figures of a Monte Carlo study, from the columns of ``samples.csv`` (:func:`study_table`).

==============================  ===========================================================
function                        shows
==============================  ===========================================================
:func:`histogram_figure`        RMSE (whole, settled), max |S1| settled, band entry, peak u
:func:`metric_vs_key_figure`    RMSE against each varied key, held/broken constraints marked
:func:`success_map_figure`      P(all constraints held) over a two-key grid
==============================  ===========================================================

The figures read a table of columns (arrays), not the rows, so that a study of 100 000
samples draws them from a few arrays streamed from disk. A tuning study (``slfm tune``) has
its figure here too: :func:`search_figure`, objective by trial and importances.
"""

from __future__ import annotations

import array
import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.outputs.plotting import BAND_COLOR, FIGSIZE_TWO, finish, new_figure, save_figure

HISTOGRAM_METRICS = (
    ("rmse", "RMSE of S1, whole run [rad]"),
    ("rmse_after_settle", "RMSE of S1 after settling [rad]"),
    ("max_abs_error_after_settle", "max |S1| after settling [rad]"),
    ("band_entry_time", "in ±0.02 rad from [s]"),
    ("peak_torque", "peak |u| [N·m]"),
)
"""The histograms of a study: the whole run, the steady state (after ``simulation.settle``)
and the start-up, and the peak torque."""


def study_table(rows: Iterable[dict[str, Any]], keys: Sequence[str]) -> dict[str, np.ndarray]:
    """The columns the figures read, from ``rows`` read once: finished, held, metrics, keys.

    Numbers as float arrays (NaN for an empty field); ``finished`` (status ok) and ``held``
    as bool. Gathered in typed arrays, 8 bytes a number, not in lists of Python floats.
    """
    names = list(dict.fromkeys([k for k, _ in HISTOGRAM_METRICS] + ["rmse", *keys]))
    finished, held = array.array("b"), array.array("b")
    values = {k: array.array("d") for k in names}
    for r in rows:
        finished.append(r["status"] == "ok")
        held.append(bool(r["constraints_satisfied"]))
        for k, column in values.items():
            column.append(np.nan if r.get(k) is None else float(r[k]))
    return {
        "finished": np.frombuffer(finished, dtype=np.int8).astype(bool),
        "held": np.frombuffer(held, dtype=np.int8).astype(bool),
        **{k: np.frombuffer(v, dtype=float) for k, v in values.items()},
    }


def histogram_figure(table: Mapping[str, np.ndarray], title: str = "") -> Figure:
    """One histogram per metric of :data:`HISTOGRAM_METRICS` over the finished samples."""
    fig = Figure(figsize=(3.3 * len(HISTOGRAM_METRICS), 3.4), layout="constrained")
    axes = fig.subplots(1, len(HISTOGRAM_METRICS))
    finished = table["finished"]
    for ax, (key, label) in zip(axes, HISTOGRAM_METRICS, strict=True):
        values = table[key][finished]
        values = values[np.isfinite(values)]
        ax.hist(values, bins=max(5, min(40, int(np.sqrt(values.size)) + 1)), color="C0")
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
    fig.suptitle(title or f"{int(finished.sum())} of {finished.size} samples ran to the end")
    return fig


SCATTER_POINTS = 10_000
"""Most samples a scatter plot draws: beyond, every k-th sample (k = ceil(n / 10 000)), so
that the figure's memory and time stay bounded at any study size (the title says so)."""


def metric_vs_key_figure(
    table: Mapping[str, np.ndarray], keys: Sequence[str], metric: str = "rmse"
) -> Figure:
    """``metric`` against each key's sampled value; crosses where a constraint broke."""
    fig = Figure(figsize=(3.6 * max(len(keys), 1), 3.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, max(len(keys), 1)))
    n = table["held"].size
    every = -(-n // SCATTER_POINTS)
    if every > 1:
        fig.suptitle(f"every {every}th of {n} samples")
    held = table["held"][::every]
    y = table[metric][::every]
    for ax, key in zip(axes, keys, strict=False):
        x = table[key][::every]
        ax.plot(x[held], y[held], "o", ms=3, color="C0", label="constraints held")
        ax.plot(x[~held], y[~held], "x", ms=4, color="C3", label="a constraint broke")
        ax.set_xlabel(key)
        ax.set_ylabel(metric)
    axes[0].legend(fontsize="small")
    return fig


def success_map_figure(table: Mapping[str, np.ndarray], keys: tuple[str, str]) -> Figure:
    """P(all constraints held) at every point of a two-key grid (rows ``keys[0]``)."""
    xs, i = np.unique(table[keys[0]], return_inverse=True)
    ys, j = np.unique(table[keys[1]], return_inverse=True)
    held = np.zeros((len(xs), len(ys)))
    count = np.zeros((len(xs), len(ys)))
    np.add.at(count, (i, j), 1)
    np.add.at(held, (i, j), table["held"])
    fig = Figure(figsize=(5.6, 4.4), layout="constrained")
    ax = fig.subplots()
    image = ax.imshow(
        (held / np.maximum(count, 1)).T,
        origin="lower",
        aspect="auto",
        vmin=0.0,
        vmax=1.0,
        cmap="RdYlGn",
        extent=_extent(xs.tolist()) + _extent(ys.tolist()),
    )
    fig.colorbar(image, ax=ax, label="P(all constraints held)")
    ax.set_xlabel(keys[0])
    ax.set_ylabel(keys[1])
    return fig


def _extent(values: list[float]) -> tuple[float, float]:
    """Cell edges around sorted grid values (one cell of width 1 for a single value)."""
    if len(values) == 1:
        return values[0] - 0.5, values[0] + 0.5
    half = (values[1] - values[0]) / 2
    return values[0] - half, values[-1] + half


def search_figure(report: Mapping) -> Figure:
    """Objective against trial, and the parameter importances, of ``slfm tune``.

    From a ``search.json`` report: feasible trials as dots with the running best,
    infeasible ones as crosses at the top.
    """
    history = report["history"]
    fig = new_figure(FIGSIZE_TWO)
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
    finish(ax_obj, "RMSE of S1 [rad]", xlabel=False)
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
