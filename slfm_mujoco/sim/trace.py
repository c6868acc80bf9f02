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
import math
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from slfm_mujoco.errors import SlfmError, signals_held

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

    def check(self, where: str = "trace") -> Trace:
        """Raise a one-line SlfmError unless the trace is whole; return it.

        Whole: ``t`` 1-D, finite and strictly increasing (n samples, n may be 0 for a run
        stopped at once); ``x`` and ``kc`` (4, n), ``y_d`` and ``u`` (n,), ``qpos`` (k, n),
        every internal and rig signal (n,) or (k, n); every array real and finite; ``kc`` > 0;
        ``meta`` a JSON object whose known keys have their types (:data:`META_TYPES`).
        """
        if not isinstance(self.meta, dict):
            raise SlfmError(f"{where}: meta must be a JSON object, got {type(self.meta).__name__}")
        for key, types in META_TYPES.items():
            value = self.meta.get(key)
            if value is not None and (
                not isinstance(value, types) or isinstance(value, bool) and bool not in types
            ):
                raise SlfmError(
                    f"{where}: meta[{key!r}] must be "
                    f"{' or '.join(t.__name__ for t in types)}, got {value!r}"
                )
        for key in ("params", "model_params"):
            for name, value in (self.meta.get(key) or {}).items():
                if (
                    isinstance(value, bool)
                    or not isinstance(value, int | float)
                    or not math.isfinite(value)
                ):
                    raise SlfmError(
                        f"{where}: meta[{key!r}][{name!r}] must be a finite number, got {value!r}"
                    )
        arrays = {name: getattr(self, name) for name in ("t", "x", "y_d", "u", "kc", "qpos")}
        arrays.update({f"ctrl/{k}": v for k, v in self.internals.items()})
        arrays.update({f"rig/{k}": v for k, v in self.rig.items()})
        for name, value in arrays.items():
            if not isinstance(value, np.ndarray) or value.dtype.kind not in "fiu":
                kind = getattr(value, "dtype", type(value))
                raise SlfmError(f"{where}: signal {name!r} must be real numbers, got {kind}")
            if not np.all(np.isfinite(value)):
                raise SlfmError(f"{where}: signal {name!r} has non-finite values")
        t = self.t
        if t.ndim != 1:
            raise SlfmError(f"{where}: t must be one-dimensional, got shape {t.shape}")
        n = t.size
        if n > 1 and not np.all(np.diff(t) > 0):
            raise SlfmError(f"{where}: t must be strictly increasing")
        expected = {"x": (4, n), "kc": (4, n), "y_d": (n,), "u": (n,)}
        for name, shape in expected.items():
            if arrays[name].shape != shape:
                raise SlfmError(
                    f"{where}: {name} must have shape {shape} for {n} samples, "
                    f"got {arrays[name].shape}"
                )
        for name, value in arrays.items():
            if name in ("qpos",) or name.startswith(("ctrl/", "rig/")):
                ok = (
                    value.ndim == 2
                    and value.shape[1] == n
                    and value.shape[0] >= 1
                    or (name != "qpos" and value.shape == (n,))
                )
                if not ok:
                    raise SlfmError(f"{where}: {name} must have shape (k, {n}), got {value.shape}")
        if np.any(self.kc <= 0):
            raise SlfmError(f"{where}: the constraint bounds kc must be positive")
        return self

    def save(self, run_dir: str | Path) -> Path:
        """Write ``run_dir/trace.npz`` atomically (after :meth:`check`); return its path."""
        self.check()
        arrays = {name: getattr(self, name) for name in ("t", "x", "y_d", "u", "kc", "qpos")}
        arrays.update({f"ctrl/{k}": v for k, v in self.internals.items()})
        arrays.update({f"rig/{k}": v for k, v in self.rig.items()})
        arrays["meta"] = np.array(json.dumps(self.meta, allow_nan=False))
        path = Path(run_dir) / TRACE_FILE
        with atomic_path(path) as tmp:
            write_npz(tmp, arrays)
        return path

    @classmethod
    def load(cls, run_dir: str | Path) -> Trace:
        """Read and :meth:`check` ``run_dir/trace.npz`` (one-line error if it is not whole)."""
        path = Path(run_dir) / TRACE_FILE
        if not path.is_file():
            raise SlfmError(f"no {TRACE_FILE} in run directory {str(run_dir)!r}")
        try:
            with np.load(path, allow_pickle=False) as data:
                missing = [k for k in (*SIGNALS, "meta") if k not in data.files]
                if missing:
                    raise SlfmError(f"{path} is not a trace: no {', '.join(missing)}")
                fields = {k: data[k] for k in SIGNALS}
                internals = {k[5:]: data[k] for k in data.files if k.startswith("ctrl/")}
                rig = {k[4:]: data[k] for k in data.files if k.startswith("rig/")}
                meta_raw = data["meta"]
                if meta_raw.shape != () or meta_raw.dtype.kind != "U":
                    raise SlfmError(f"{path}: meta must be one JSON string")
                meta = json.loads(str(meta_raw))
        except SlfmError:
            raise
        except (
            OSError,
            KeyError,
            ValueError,
            EOFError,
            zipfile.BadZipFile,
            zipfile.LargeZipFile,
        ) as exc:
            reason = " ".join(str(exc).split()) or type(exc).__name__
            raise SlfmError(f"cannot read {path} (truncated or not a trace): {reason}") from None
        return cls(**fields, internals=internals, rig=rig, meta=meta).check(str(path))


SIGNALS = ("t", "x", "y_d", "u", "kc", "qpos")
"""The arrays every trace holds."""

META_TYPES: dict[str, tuple[type, ...]] = {
    "scenario": (str,),
    "plant": (str,),
    "controller": (str,),
    "status": (str,),
    "message": (str,),
    "form": (str,),
    "params": (dict,),
    "model_params": (dict,),
    "segments": (int,),
    "dt": (int, float),
    "control_period": (int, float),
    "q": (int, float),
    "steps": (int,),
}
"""Types of the metadata keys that readers use (None is allowed for each)."""


ZIP_TIME = (1980, 1, 1, 0, 0, 0)
"""Time stamp of every member of ``trace.npz``: the same run gives the same bytes."""


def write_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """``np.savez_compressed`` with fixed member time stamps (:data:`ZIP_TIME`)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            with zf.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)


def write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as JSON atomically (no NaN allowed)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(obj, indent=2, allow_nan=False) + "\n")
    return path


class atomic_path:  # noqa: N801 - used as a context manager, like open()
    """Context manager yielding a temporary file name next to ``path``; renamed on success.

    On an exception the temporary file is removed and ``path`` is left untouched; an
    ``OSError`` (full disk, ``path`` a directory, no permission) becomes a one-line
    :class:`SlfmError`. SIGINT and SIGTERM are held back while the file is written
    (:func:`signals_held`), so an interrupt never lands inside a zip writer.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._held = signals_held()

    def __enter__(self) -> str:
        self._held.__enter__()
        self.tmp: str | None = None
        try:
            if self.path.is_dir():
                raise SlfmError(f"cannot write {str(self.path)!r}: it is a directory")
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd, self.tmp = tempfile.mkstemp(
                prefix=f".{self.path.name}.", suffix=".part", dir=self.path.parent
            )
            os.close(fd)
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self.tmp, 0o666 & ~umask)  # mkstemp makes 0600; outputs are ordinary
            return self.tmp
        except BaseException as exc:
            if self.tmp is not None and os.path.exists(self.tmp):
                os.remove(self.tmp)
            self._held.__exit__(None, None, None)
            if isinstance(exc, OSError):
                raise SlfmError(f"cannot write {str(self.path)!r}: {exc.strerror or exc}") from None
            raise

    def __exit__(self, exc_type, exc, tb) -> None:
        tmp = self.tmp
        assert tmp is not None  # made by __enter__, which raised otherwise
        try:
            if exc_type is None:
                try:
                    os.replace(tmp, self.path)
                except OSError as err:
                    raise SlfmError(
                        f"cannot write {str(self.path)!r}: {err.strerror or err}"
                    ) from None
            elif issubclass(exc_type, OSError):
                raise SlfmError(f"cannot write {str(self.path)!r}: {exc.strerror or exc}") from None
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)
            self._held.__exit__(None, None, None)
