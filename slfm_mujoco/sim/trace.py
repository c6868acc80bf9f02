"""The result container of a closed-loop or open-loop run, and its files.

Everything downstream (metrics, figures, videos, reports) reads a :class:`Trace`; nothing
reaches back into the simulator. A run directory holds:

- ``trace.npz``: the arrays below, the controller's internal signals under ``ctrl/NAME``
  and the JSON metadata under ``meta``;
- ``metrics.json``: the metrics of :mod:`slfm_mujoco.sim.metrics`.

Files are written to a temporary name and renamed when complete.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import signal
import tempfile
import zipfile
from collections.abc import Iterator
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
        u: Motor torque applied from t[k] to t[k+1] [N·m], (n,).
        kc: Constraint bounds k_ci(t) on |x_i| [rad, rad/s], (4, n).
        qpos: MuJoCo joint positions to replay the motion (nq, n); for reduced plants
            (θ, α).
        internals: Controller signals, each (k, n): for the proposed design ``S``, ``v``,
            ``r``, ``kb``, ``Lambda`` (each (4, n)), ``W_norm`` (4, n) and ``x_d`` (4, n,
            row 0 is y_d); other controllers store what they have.
        meta: JSON-serializable run description (scenario, plant, controller, status, ...).
    """

    t: np.ndarray
    x: np.ndarray
    y_d: np.ndarray
    u: np.ndarray
    kc: np.ndarray
    qpos: np.ndarray
    internals: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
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
        for name, value in arrays.items():
            if not np.all(np.isfinite(value)):
                raise SlfmError(f"trace signal {name!r} has non-finite values; refusing to save")
        arrays["meta"] = np.array(json.dumps(self.meta))
        path = Path(run_dir) / TRACE_FILE
        with atomic_path(path) as tmp:
            write_npz(tmp, arrays)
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
                meta = json.loads(str(data["meta"]))
        except (OSError, KeyError, ValueError) as exc:
            raise SlfmError(f"cannot read {path}: {exc}") from None
        return cls(**fields, internals=internals, meta=meta)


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
        if self.path.is_dir():
            raise SlfmError(f"cannot write {str(self.path)!r}: it is a directory")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd, self.tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".part",
                                            dir=self.path.parent)
        except OSError as exc:
            raise SlfmError(f"cannot write {str(self.path)!r}: {exc.strerror or exc}") from None
        os.close(fd)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(self.tmp, 0o666 & ~umask)  # mkstemp makes 0600; outputs are ordinary files
        self._held.__enter__()
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is None:
                try:
                    os.replace(self.tmp, self.path)
                except OSError as err:
                    raise SlfmError(f"cannot write {str(self.path)!r}: "
                                    f"{err.strerror or err}") from None
            elif issubclass(exc_type, OSError):
                raise SlfmError(f"cannot write {str(self.path)!r}: "
                                f"{exc.strerror or exc}") from None
        finally:
            if os.path.exists(self.tmp):
                os.remove(self.tmp)
            self._held.__exit__(None, None, None)


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back for the block; they are delivered when it ends."""
    signals = {signal.SIGINT, signal.SIGTERM}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, signals)
    except (AttributeError, OSError, ValueError):  # not on this platform
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
