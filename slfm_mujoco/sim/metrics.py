"""Metrics of a run, computed from its :class:`~slfm_mujoco.sim.trace.Trace` alone."""

from __future__ import annotations

import numpy as np

from slfm_mujoco.sim.trace import Trace

SETTLE_TIME = 2.0
"""Start of the window of the ``*_after_2s`` metrics [s]."""


def _max_or_none(values: np.ndarray) -> float | None:
    return float(np.max(values)) if values.size else None


def compute_metrics(trace: Trace) -> dict:
    """The metrics.json keys of issue 4 (``status``, ``message`` and timings come from meta).

    ``rmse`` and ``max_abs_error`` are of S1 = y − y_d over every sample; the
    ``*_after_2s`` ones over t ≥ 2 s (None if the run stopped before). ``constraint_ratio``
    is max_t |x_i|/k_ci(t) for i = 1..4 of the true state; ``constraints_satisfied`` means
    every ratio is below 1 and the run finished. Rig metrics: ``saturation_fraction``, the
    fraction of updates whose actuator input is beyond its limit (``meta["control_limit"]``;
    0 for the ideal actuator); ``rms_applied_torque`` and ``peak_applied_torque`` [N·m]
    of the applied torque (the commanded one without rig signals); ``total_variation_u``,
    Σ|u_{k+1} − u_k| of the commanded torque per second of run [N·m/s], the chatter;
    ``peak_actuator_input``, max |input| the actuator takes after its clamp (torque [N·m],
    or voltage [V] for a ``dc_motor``).
    """
    e = trace.error
    late = trace.t >= SETTLE_TIME - 1e-12
    ratio = np.max(np.abs(trace.x) / trace.kc, axis=1) if len(trace) else np.full(4, np.inf)
    meta = trace.meta
    status = meta.get("status", "ok")
    applied = trace.rig.get("u_applied", trace.u)
    limit = meta.get("control_limit")
    control = trace.rig.get("control", trace.u)
    saturated = np.abs(control) > limit if limit is not None else np.zeros(len(trace), bool)
    duration = float(trace.t[-1] - trace.t[0]) if len(trace) > 1 else 0.0
    return {
        "status": status,
        "message": meta.get("message", ""),
        "t_end": float(trace.t[-1]) if len(trace) else 0.0,
        "rmse": float(np.sqrt(np.mean(e**2))) if len(trace) else None,
        "max_abs_error": _max_or_none(np.abs(e)),
        "max_abs_error_after_2s": _max_or_none(np.abs(e[late])),
        "max_abs_tip_deflection": _max_or_none(np.abs(trace.x[2])),
        "max_abs_tip_deflection_after_2s": _max_or_none(np.abs(trace.x[2][late])),
        "constraints_satisfied": bool(status == "ok" and np.all(ratio < 1.0)),
        "constraint_ratio": [float(r) for r in ratio],
        "peak_torque": _max_or_none(np.abs(trace.u)),
        "peak_applied_torque": _max_or_none(np.abs(applied)),
        "rms_applied_torque": float(np.sqrt(np.mean(applied**2))) if len(trace) else None,
        "saturation_fraction": float(np.mean(saturated)) if len(trace) else None,
        "peak_actuator_input": _max_or_none(np.minimum(np.abs(control), limit)
                                            if limit is not None else np.abs(control)),
        "total_variation_u": (float(np.sum(np.abs(np.diff(trace.u)))) / duration
                              if duration > 0 else None),
        "steps": int(meta.get("steps", len(trace))),
        "dt": meta.get("dt"),
        "control_period": meta.get("control_period"),
        "wall_time_s": meta.get("wall_time_s"),
    }
