"""Metrics of a run, computed from its :class:`~slfm_mujoco.sim.trace.Trace` alone."""

from __future__ import annotations

import numpy as np

from slfm_mujoco.sim.provenance import provenance
from slfm_mujoco.sim.trace import Trace

SETTLE_TIME = 2.0
"""Default start of the settled window of the ``*_after_settle`` metrics [s]
(``simulation.settle``, ``--settle``)."""

TRACKING_BOUND = 10.0
"""A completed run with |x_i(t)| > TRACKING_BOUND · k_ci(t) for some i and t is
``tracking_diverged``: the state left ten times its constraint, far beyond anything a
working controller does (a controller without a barrier is not stopped by the monitor, so
this is how its divergence shows)."""

STATUSES = ("ok", "diverged", "barrier_breach", "tracking_diverged")
"""``ok``: completed; ``diverged``: stopped on a non-finite value or a state or torque above
the loop's divergence limit; ``barrier_breach``: stopped on |v_i| ≥ k_bi; ``tracking_diverged``:
completed, but a state went beyond :data:`TRACKING_BOUND` times its constraint."""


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


def compute_metrics(
    trace: Trace, settle: float = SETTLE_TIME, wall_time_s: float | None = None
) -> dict:
    """The metrics.json keys (``status``, ``message`` and steps come from meta).

    ``wall_time_s`` (the loop's wall time) is recorded here and not in the trace, so that two
    runs of one scenario give byte-identical ``trace.npz``.

    ``rmse`` and ``max_abs_error`` are of S1 = y − y_d over every sample; the
    ``*_after_settle`` ones over t ≥ ``settle`` [s] (None if the run stopped before), the
    window recorded as ``settle_time``. ``constraint_ratio`` is max_t |x_i|/k_ci(t) for
    i = 1..4 of the true state; ``constraints_satisfied`` means every ratio is below 1 and
    the run finished (None and False for a run stopped before its first sample).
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
    status, message = meta.get("status", "ok"), meta.get("message", "")
    why = _tracking_divergence(trace) if status == "ok" else None
    if why is not None:
        status, message = "tracking_diverged", why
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
        "max_abs_error_after_settle": _max_or_none(np.abs(e[late])),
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
        "provenance": provenance(meta.get("scenario_tables")),
    }
