"""The result container of a closed-loop or open-loop run, and its files.

Everything downstream (metrics, figures, videos, reports) reads a :class:`Trace`; nothing
reaches back into the simulator. A run directory holds:

- ``trace.npz``: the arrays below, the controller's internal signals under ``ctrl/NAME``,
  the rig's signals under ``rig/NAME`` and the JSON metadata under ``meta``;
- ``metrics.json``: the metrics of :mod:`slfm_mujoco.sim.metrics`.

Files are written to a temporary name and renamed when complete.
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from slfm_mujoco.errors import SlfmError

TRACE_FILE = "trace.npz"
METRICS_FILE = "metrics.json"


@dataclasses.dataclass
class Trace:
    """Signals sampled at every control update, n samples.

    Attributes:
        t: Time [s], (n,).
        x: Plant state in paper coordinates (x1, x2, x3, x4) [rad, rad/s], (4, n).
        y_d: Reference tip angle [rad], (n,).
        u: Torque commanded by the controller at t[k], held to t[k+1] [N·m], (n,).
        kc: Constraint bounds k_ci(t) on |x_i| [rad, rad/s], (4, n).
        qpos: MuJoCo joint positions to replay the motion (nq, n); for reduced plants
            (θ, α).
        internals: Controller signals, each (k, n): for the proposed design ``S``, ``v``,
            ``r``, ``kb``, ``Lambda`` (each (4, n)), ``W_norm`` (4, n) and ``x_d`` (4, n,
            row 0 is y_d); other controllers store what they have.
        rig: Rig signals, closed-loop runs: ``x_measured`` (4, n) the state the controller
            saw (true state in ``x``), ``u_applied`` (n,) the torque the actuator applied
            at t[k] [N·m] (MuJoCo's, after limits and back-EMF), ``control`` (n,) the
            actuator's input at t[k] (torque [N·m], or voltage [V] for a ``dc_motor``).
        meta: JSON-serializable run description (scenario, plant, controller, status, ...).
    """

    t: np.ndarray
    x: np.ndarray
    y_d: np.ndarray
    u: np.ndarray
    kc: np.ndarray
    qpos: np.ndarray
    internals: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    rig: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def error(self) -> np.ndarray:
        """Tracking error S1 = y − y_d [rad], (n,)."""
        return self.x[0] - self.y_d

    def __len__(self) -> int:
        return int(self.t.size)

    def save(self, run_dir: str | Path) -> Path:
        """Write ``run_dir/trace.npz`` atomically; return its path."""
        arrays = {name: getattr(self, name) for name in ("t", "x", "y_d", "u", "kc", "qpos")}
        arrays.update({f"ctrl/{k}": v for k, v in self.internals.items()})
        arrays.update({f"rig/{k}": v for k, v in self.rig.items()})
        for name, value in arrays.items():
            if not np.all(np.isfinite(value)):
                raise SlfmError(f"trace signal {name!r} has non-finite values; refusing to save")
        arrays["meta"] = np.array(json.dumps(self.meta))
        path = Path(run_dir) / TRACE_FILE
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **arrays)
        return path

    @classmethod
    def load(cls, run_dir: str | Path) -> Trace:
        """Read ``run_dir/trace.npz`` (one-line error if missing or unreadable)."""
        path = Path(run_dir) / TRACE_FILE
        if not path.is_file():
            raise SlfmError(f"no {TRACE_FILE} in run directory {str(run_dir)!r}")
        try:
            with np.load(path, allow_pickle=False) as data:
                fields = {k: data[k] for k in ("t", "x", "y_d", "u", "kc", "qpos")}
                internals = {k[5:]: data[k] for k in data.files if k.startswith("ctrl/")}
                rig = {k[4:]: data[k] for k in data.files if k.startswith("rig/")}
                meta = json.loads(str(data["meta"]))
        except (OSError, KeyError, ValueError) as exc:
            raise SlfmError(f"cannot read {path}: {exc}") from None
        return cls(**fields, internals=internals, rig=rig, meta=meta)


def write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as JSON atomically (no NaN allowed)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(obj, indent=2, allow_nan=False) + "\n")
    return path


class atomic_path:  # noqa: N801 - used as a context manager, like open()
    """Context manager yielding a temporary file name next to ``path``; renamed on success.

    On an exception the temporary file is removed and ``path`` is left untouched.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def __enter__(self) -> str:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd, self.tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".part",
                                            dir=self.path.parent)
        except OSError as exc:
            raise SlfmError(f"cannot write {str(self.path)!r}: {exc.strerror}") from None
        os.close(fd)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(self.tmp, 0o666 & ~umask)  # mkstemp makes 0600; outputs are ordinary files
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            os.replace(self.tmp, self.path)
        elif os.path.exists(self.tmp):
            os.remove(self.tmp)
