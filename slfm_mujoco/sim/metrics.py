"""Metrics of a run, computed from its :class:`~slfm_mujoco.sim.trace.Trace` alone."""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from typing import Annotated, Any, Literal, TypedDict

import numpy as np

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.scenario.simulation import SETTLE_TIME
from slfm_mujoco.sim.provenance import provenance
from slfm_mujoco.sim.trace import Trace

BAND = 0.02
"""Half-width of the tracking band of the start-up metric ``band_entry_time`` [rad]: Table 1's
goal on the error after settling (|S1| < 0.02 rad)."""

TRACKING_BOUND = 10.0
"""A completed run with |x_i(t)| > TRACKING_BOUND · k_ci(t) for some i and t is
``tracking_diverged``: the state left ten times its constraint, far beyond anything a
working controller does (a controller without a barrier is not stopped by the monitor, so
this is how its divergence shows)."""

Status = Literal["ok", "diverged", "barrier_breach", "tracking_diverged"]
"""``ok``: completed; ``diverged``: stopped on a non-finite value or a state or torque above
the loop's divergence limit; ``barrier_breach``: stopped on |v_i| ≥ k_bi; ``tracking_diverged``:
completed, but a state went beyond :data:`TRACKING_BOUND` times its constraint."""
STATUSES: tuple[str, ...] = typing.get_args(Status)


@dataclasses.dataclass(frozen=True)
class Metric:
    """What one key of ``metrics.json`` holds."""

    unit: str
    """Its unit, ``[rad]`` style; empty for a word, a flag or a count."""
    meaning: str
    """What it measures, in a few words."""
    limit: bool = False
    """Whether ``slfm tune --limit METRIC=VALUE`` may bound it (a number where smaller is
    better)."""


class Metrics(TypedDict):
    """``metrics.json`` of one run: every key with its type, unit and meaning, in file order.

    :data:`METRICS` reads the units and meanings from here; ``samples.csv``
    (:data:`SAMPLE_COLUMNS`), the tuner's limits (:data:`LIMIT_METRICS`), the report and the
    command line read the keys, so a renamed metric breaks at type check and import.
    """

    status: Annotated[Status, Metric("", "how the run ended (Status)")]
    message: Annotated[str, Metric("", "what stopped the run, with its time, or its length")]
    t_end: Annotated[float, Metric("s", "time of the last sample")]
    settle_time: Annotated[float, Metric("s", "start of the settled window")]
    rmse: Annotated[float | None, Metric("rad", "RMS of S1 = y − y_d", limit=True)]
    max_abs_error: Annotated[float | None, Metric("rad", "max |S1|", limit=True)]
    rmse_after_settle: Annotated[
        float | None, Metric("rad", "RMS of S1 after settling", limit=True)
    ]
    max_abs_error_after_settle: Annotated[
        float | None, Metric("rad", "max |S1| after settling", limit=True)
    ]
    band_entry_time: Annotated[
        float | None, Metric("s", "time from which |S1| ≤ BAND = 0.02 rad to the end", limit=True)
    ]
    overshoot: Annotated[
        float | None, Metric("rad", "max error of the sign opposite to S1(0)", limit=True)
    ]
    max_abs_tip_deflection: Annotated[float | None, Metric("rad", "max |x3|")]
    max_abs_tip_deflection_after_settle: Annotated[
        float | None, Metric("rad", "max |x3| after settling", limit=True)
    ]
    constraints_satisfied: Annotated[
        bool, Metric("", "every |x_i| < k_ci(t) and the run completed")
    ]
    constraint_ratio: Annotated[list[float] | None, Metric("", "max_t |x_i|/k_ci(t), i = 1..4")]
    peak_torque: Annotated[float | None, Metric("N·m", "max |u| commanded", limit=True)]
    peak_applied_torque: Annotated[
        float | None, Metric("N·m", "max |u| the actuator applied", limit=True)
    ]
    rms_applied_torque: Annotated[float | None, Metric("N·m", "RMS of the applied torque")]
    saturation_fraction: Annotated[
        float | None, Metric("", "fraction of updates beyond the actuator's limit", limit=True)
    ]
    peak_actuator_input: Annotated[
        float | None, Metric("N·m or V", "max |actuator input| after its clamp")
    ]
    total_variation_u: Annotated[
        float | None, Metric("N·m/s", "Σ|u_{k+1} − u_k| per second, the chatter", limit=True)
    ]
    steps: Annotated[int, Metric("", "control updates recorded")]
    dt: Annotated[float | None, Metric("s", "physics step")]
    control_period: Annotated[float | None, Metric("s", "control period T_c")]
    wall_time_s: Annotated[float | None, Metric("s", "wall time of the loop")]
    controller_report: Annotated[
        dict[str, Any] | None,
        Metric("", "what the controller measured of itself (mpc: solver time per update)"),
    ]
    provenance: Annotated[dict[str, Any], Metric("", "versions, commit, command, seeds")]


METRICS: dict[str, Metric] = {
    key: typing.get_args(hint)[1]
    for key, hint in typing.get_type_hints(Metrics, include_extras=True).items()
}
"""Every metric → its unit and meaning, in ``metrics.json`` order (from :class:`Metrics`)."""

LIMIT_METRICS = tuple(key for key, m in METRICS.items() if m.limit)
"""Metrics a trial of ``slfm tune`` may be bounded on (``--limit METRIC=VALUE``)."""

SAMPLE_COLUMNS = (
    "status",
    "t_end",
    "rmse",
    "max_abs_error",
    "rmse_after_settle",
    "max_abs_error_after_settle",
    "band_entry_time",
    "overshoot",
    "max_abs_tip_deflection_after_settle",
    "peak_torque",
    "peak_applied_torque",
    "rms_applied_torque",
    "saturation_fraction",
    "total_variation_u",
    "constraints_satisfied",
    "constraint_ratio_1",
    "constraint_ratio_2",
    "constraint_ratio_3",
    "constraint_ratio_4",
)
"""The metrics of each sample in a study's ``samples.csv``, in column order (a resumed study
appends to files of this layout); ``constraint_ratio_i`` is entry i of ``constraint_ratio``.
No wall time: the file is reproducible."""


def sample_value(metrics: Mapping[str, Any], column: str) -> Any:
    """The value of a :data:`SAMPLE_COLUMNS` column in a run's metrics (None if absent)."""
    if column.startswith("constraint_ratio_"):
        ratios = metrics.get("constraint_ratio") or [None] * 4
        return ratios[int(column.removeprefix("constraint_ratio_")) - 1]
    return metrics.get(column)


_unknown = [
    c for c in SAMPLE_COLUMNS if c.rpartition("_")[0] != "constraint_ratio" and c not in METRICS
]
if _unknown:  # a programming error: a renamed metric still named by samples.csv
    raise ImportError(f"SAMPLE_COLUMNS names metrics that Metrics lacks: {_unknown}")


def run_status(trace: Trace) -> tuple[Status, str]:
    """The run's status and its message: the one place that decides it.

    The loop records how it stopped in ``trace.meta`` (``ok``: it completed; ``diverged``,
    ``barrier_breach``: the monitor stopped it, with the reason); a completed run whose
    state went beyond :data:`TRACKING_BOUND` times its constraint is ``tracking_diverged``.
    """
    meta = trace.meta
    status, message = meta.get("status", "ok"), meta.get("message", "")
    if status not in STATUSES:
        raise SlfmError(f"trace has an unknown status {status!r}; known: {', '.join(STATUSES)}")
    why = _tracking_divergence(trace) if status == "ok" else None
    if why is not None:
        return "tracking_diverged", why
    return status, message


def _max_or_none(values: np.ndarray) -> float | None:
    return float(np.max(values)) if values.size else None


def _tracking_divergence(trace: Trace) -> str | None:
    """Why the run counts as ``tracking_diverged``, or None."""
    if not len(trace):
        return None
    excess = np.abs(trace.x) / (TRACKING_BOUND * trace.kc)
    if not np.any(excess > 1.0):
        return None
    i, k = np.unravel_index(int(np.argmax(excess > 1.0)), excess.shape)
    return (
        f"|x{i + 1}| = {abs(trace.x[i, k]):.4g} exceeded {TRACKING_BOUND:g}·k_c{i + 1} = "
        f"{TRACKING_BOUND * trace.kc[i, k]:.4g} at t = {trace.t[k]:.4f} s"
    )


def band_entry_time(t: np.ndarray, e: np.ndarray, band: float = BAND) -> float | None:
    """The first time [s] from which |e| ≤ ``band`` [rad] at every later sample.

    None if the last sample is outside the band (or there is none); ``t[0]`` if the error
    starts inside and stays.
    """
    outside = np.flatnonzero(np.abs(e) > band)
    if not len(e) or (len(outside) and outside[-1] == len(e) - 1):
        return None
    return float(t[0] if not len(outside) else t[outside[-1] + 1])


def overshoot(e: np.ndarray) -> float | None:
    """How far the output passes the reference [rad]: max(0, max_t −sign(e(0))·e(t)).

    The error of the sign opposite to the start's (the start-up offset is S1(0) = x1(0) −
    y_d(0)); with S1(0) = 0 the sign is taken as +1. None without samples.
    """
    if not len(e):
        return None
    sign = -1.0 if e[0] < 0 else 1.0
    return float(max(0.0, np.max(-sign * e)))


def compute_metrics(
    trace: Trace,
    settle: float = SETTLE_TIME,
    wall_time_s: float | None = None,
    controller_report: dict[str, Any] | None = None,
) -> Metrics:
    """The :class:`Metrics` of a run (``status`` and ``message`` from :func:`run_status`).

        ``wall_time_s`` (the loop's wall time) and ``controller_report``
        (:meth:`~slfm_mujoco.control.base.Controller.report`, e.g. MPC's solver times) are
        recorded here and not in the trace, so that two runs of one scenario give
        byte-identical ``trace.npz``.

        ``rmse`` and ``max_abs_error`` are of S1 = y − y_d over every sample; the
        ``*_after_settle`` ones (``rmse_after_settle`` too) over t ≥ ``settle`` [s] (None if
        the run stopped before), the window recorded as ``settle_time``. The start-up:
    ``band_entry_time`` [s], from when |S1| ≤ :data:`BAND` [rad] to the end
    (:func:`band_entry_time`), and ``overshoot`` [rad] (:func:`overshoot`).
    ``constraint_ratio``
        is max_t |x_i|/k_ci(t) for i = 1..4 of the true state; ``constraints_satisfied``
        means every ratio is below 1 and the run finished (None and False for a run stopped
        before its first sample).
        ``peak_torque`` is max |u| [N·m] of the commanded torque,
        ``max_abs_tip_deflection`` max |x3| [rad]. ``status`` is one of :data:`STATUSES`. Rig
        metrics: ``saturation_fraction``, the fraction of updates whose actuator input is beyond
        its limit (``meta["control_limit"]``; 0 for the ideal actuator); ``rms_applied_torque``
        and ``peak_applied_torque`` [N·m] of the applied torque (the commanded one without rig
        signals); ``total_variation_u``, Σ|u_{k+1} − u_k| of the commanded torque per second of
        run [N·m/s], the chatter; ``peak_actuator_input``, max |input| the actuator takes after
        its clamp (torque [N·m], or voltage [V] for a ``dc_motor``).
    """
    e = trace.error
    late = trace.t >= settle - 1e-12
    ratio = np.max(np.abs(trace.x) / trace.kc, axis=1) if len(trace) else None
    meta = trace.meta
    status, message = run_status(trace)
    applied = trace.rig.get("u_applied", trace.u)
    limit = meta.get("control_limit")
    control = trace.rig.get("control", trace.u)
    saturated = np.abs(control) > limit if limit is not None else np.zeros(len(trace), bool)
    duration = float(trace.t[-1] - trace.t[0]) if len(trace) > 1 else 0.0
    return {
        "status": status,
        "message": message,
        "t_end": float(trace.t[-1]) if len(trace) else 0.0,
        "settle_time": float(settle),
        "rmse": float(np.sqrt(np.mean(e**2))) if len(trace) else None,
        "max_abs_error": _max_or_none(np.abs(e)),
        "rmse_after_settle": float(np.sqrt(np.mean(e[late] ** 2))) if late.any() else None,
        "max_abs_error_after_settle": _max_or_none(np.abs(e[late])),
        "band_entry_time": band_entry_time(trace.t, e),
        "overshoot": overshoot(e),
        "max_abs_tip_deflection": _max_or_none(np.abs(trace.x[2])),
        "max_abs_tip_deflection_after_settle": _max_or_none(np.abs(trace.x[2][late])),
        "constraints_satisfied": bool(status == "ok" and ratio is not None and np.all(ratio < 1.0)),
        "constraint_ratio": None if ratio is None else [float(r) for r in ratio],
        "peak_torque": _max_or_none(np.abs(trace.u)),
        "peak_applied_torque": _max_or_none(np.abs(applied)),
        "rms_applied_torque": float(np.sqrt(np.mean(applied**2))) if len(trace) else None,
        "saturation_fraction": float(np.mean(saturated)) if len(trace) else None,
        "peak_actuator_input": _max_or_none(
            np.minimum(np.abs(control), limit) if limit is not None else np.abs(control)
        ),
        "total_variation_u": (
            float(np.sum(np.abs(np.diff(trace.u)))) / duration if duration > 0 else None
        ),
        "steps": int(meta.get("steps", len(trace))),
        "dt": meta.get("dt"),
        "control_period": meta.get("control_period"),
        "wall_time_s": wall_time_s,
        "controller_report": controller_report,
        "provenance": provenance(meta.get("scenario_tables")),
    }
