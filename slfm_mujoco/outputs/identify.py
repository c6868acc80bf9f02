"""The figures of ``slfm identify``: a fit over its recording, a prediction of a held-out one."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from slfm_mujoco.identify.fit import FitResult
    from slfm_mujoco.identify.recording import Recording
    from slfm_mujoco.identify.replay import Prediction


def fit_figure(
    result: FitResult,
    recording: Recording,
    window: tuple[float, float] | None,
    validate: tuple[float, float] | None,
):
    """Measured against simulated θ and α [rad] over the recording, windows shaded."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 5.5))
    axes = fig.subplots(2, 1, sharex=True)
    measured = (recording.theta, recording.alpha)
    for i, (ax, label) in enumerate(zip(axes, ("θ hub [rad]", "α deflection [rad]"), strict=True)):
        ax.plot(recording.t, measured[i], color="0.55", linewidth=0.8, label="measured")
        ax.plot(
            recording.t,
            result.simulated_start[i],
            color="tab:blue",
            linewidth=0.8,
            linestyle="--",
            label="start",
        )
        ax.plot(recording.t, result.simulated[i], color="tab:red", linewidth=1.0, label="fitted")
        span = window or (0.0, recording.duration)
        ax.axvspan(*span, color="tab:green", alpha=0.08, label="fit window (less validation)")
        if validate is not None:
            ax.axvspan(*validate, color="tab:orange", alpha=0.12, label="validation window")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[1].set_xlabel("t [s]")
    fitted = ", ".join(f"{k.partition('.')[2]} = {v:.4g}" for k, v in result.values.items())
    axes[0].set_title(f"slfm identify: {fitted}", fontsize=9)
    fig.tight_layout()
    return fig


def prediction_figure(prediction: Prediction):
    """Measured against predicted θ and α [rad] of one held-out recording."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 5.5))
    axes = fig.subplots(2, 1, sharex=True)
    labels = ("θ hub [rad]", "α deflection [rad]")
    for i, (ax, label) in enumerate(zip(axes, labels, strict=True)):
        ax.plot(prediction.t, prediction.measured[i], color="0.55", linewidth=0.8, label="measured")
        ax.plot(
            prediction.t, prediction.predicted[i], color="tab:red", linewidth=0.9, label="predicted"
        )
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.set_title(f"NRMSE {prediction.nrmse[i]:.3f}", fontsize=8, loc="right")
    axes[0].legend(loc="best", fontsize=8)
    axes[1].set_xlabel("t [s]")
    axes[0].set_title(
        f"slfm identify --predict {os.path.basename(prediction.source)}: mode "
        f"{prediction.mode_hz:.3f} Hz (measured {prediction.measured_mode_hz:.3f} Hz)",
        fontsize=9,
        loc="left",
    )
    fig.tight_layout()
    return fig
