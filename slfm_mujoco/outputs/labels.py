"""How runs are named in a legend: the one place for the labels of figures and videos.

- :func:`run_labels` (figure overlays, ``slfm plot A B``): ``key=value`` of every recorded
  setting that differs between the runs.
- :func:`default_labels` (videos, ``slfm render A B``): the values of the few keys of
  :data:`LABEL_KEYS` that differ, short enough for a legend drawn on a frame.
- :func:`status_label`: a name with how and when the monitor stopped the run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from slfm_mujoco.sim.trace import Trace

LABEL_KEYS = ("controller", "plant", "segments", "scenario", "form", "q")
"""Metadata that names a run in a comparison's legend: those of these keys that differ."""


def default_labels(traces: Sequence[Trace]) -> list[str]:
    """Legend labels: the values of the :data:`LABEL_KEYS` that differ between the runs."""
    keys = [k for k in LABEL_KEYS if len({repr(tr.meta.get(k)) for tr in traces}) > 1]
    labels = [
        " ".join(str(tr.meta[k]) for k in keys if tr.meta.get(k) is not None) for tr in traces
    ]
    if not keys or len(set(labels)) < len(labels):
        return [f"run {k + 1}" for k in range(len(traces))]
    return labels


def status_label(name: str, trace: Trace) -> str:
    """``name``, and how and when the run stopped if the monitor stopped it."""
    status = trace.meta.get("status")
    if status and status != "ok" and len(trace):
        return f"{name} [{status} at {float(trace.t[-1]):.3g} s]"
    return name


VOLATILE_META = (
    "message",
    "status",
    "steps",
    "wall_time_s",
    "plant_time",
    "warnings",
    "provenance",
    "params",
)
"""Metadata keys that describe how a run went, not what it was (left out of the labels);
``params`` repeats ``scenario_tables.plant``."""


def flatten_meta(meta: Mapping, prefix: str = "") -> dict[str, str]:
    """Nested metadata as ``a.b.c`` → text, less :data:`VOLATILE_META`."""
    out: dict[str, str] = {}
    for key, value in meta.items():
        if not prefix and key in VOLATILE_META:
            continue
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten_meta(value, f"{name}."))
        else:
            out[name] = str(value)
    return out


def run_labels(traces: Mapping[str, Trace]) -> dict[str, str]:
    """Name → legend label built from the metadata that differs between the runs.

    ``scenario_tables.proposed.c`` is shown as ``proposed.c``; runs that differ in nothing
    recorded keep their names.
    """
    flat = {name: flatten_meta(tr.meta) for name, tr in traces.items()}
    keys = sorted(set().union(*flat.values()))
    differing = [k for k in keys if len({f.get(k) for f in flat.values()}) > 1]
    labels = {}
    for name, f in flat.items():
        parts = [f"{k.removeprefix('scenario_tables.')}={f.get(k, '—')}" for k in differing]
        labels[name] = ", ".join(parts) if parts else name
    if len(set(labels.values())) < len(labels):  # e.g. the same run twice
        labels = {name: f"{name}: {label}" for name, label in labels.items()}
    return labels
