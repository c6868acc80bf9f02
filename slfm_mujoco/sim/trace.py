"""The result container of a closed-loop or open-loop run, and its files.

Everything downstream (metrics, figures, videos, reports) reads a :class:`Trace`; nothing
reaches back into the simulator. A run directory holds:

- ``trace.npz``: the arrays below, the controller's internal signals under ``ctrl/NAME``,
  the rig's signals under ``rig/NAME`` and the JSON metadata under ``meta``;
- ``metrics.json``: the metrics of :mod:`slfm_mujoco.sim.metrics`, computed from the trace
  in memory before it is written, so the file's format never moves them.

``trace.npz`` has two formats, both read by :meth:`Trace.load`:

- **compact** (the default): every signal at every sample, the plant's, the reference's,
  the torque's and the rig's bit for bit; a signal equal to an earlier one (the ideal rig's
  ``rig/x_measured`` is ``x``) is stored once; a signal that is only drawn (the
  velocities, y_d, k_c(t), qpos, the controller's signals) on a grid of
  :data:`DRAWN_TOLERANCE` of each row's range (:func:`quantized`: a whole number of
  steps from the row's minimum, so that no sample moves by more than half a step, less
  than a pixel of any figure), or where that grid cannot hold it in float32 within the
  same bound, or else bit for bit. Each array is stored as the second differences of its
  bit patterns, byte-planes apart (:func:`pack`), which deflate shrinks about twice as
  much as the raw numbers; the member ``encoding`` says how each signal is stored
  (:func:`encode_signals`).
- **full** (``--full-trace``, ``Trace.save(full=True)``): every array as a plain float64
  ``.npy``, readable with ``numpy.load`` alone; the format of every run directory written
  before the compact one.

Files are written to a temporary name and renamed when complete.
"""

from __future__ import annotations

import dataclasses
import io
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

    def save(self, run_dir: str | Path, full: bool = False) -> Path:
        """Write ``run_dir/trace.npz`` atomically (after :meth:`check`); return its path.

        ``full``: the full format (module docstring), else the compact one.
        """
        self.check()
        arrays = {name: getattr(self, name) for name in ("t", "x", "y_d", "u", "kc", "qpos")}
        arrays.update({f"ctrl/{k}": v for k, v in self.internals.items()})
        arrays.update({f"rig/{k}": v for k, v in self.rig.items()})
        meta = np.array(json.dumps(self.meta, allow_nan=False))
        path = Path(run_dir) / TRACE_FILE
        with atomic_path(path) as tmp:
            if full:
                write_npz(tmp, {**arrays, "meta": meta})
            else:
                write_npz(tmp, {**encode_signals(arrays), "meta": meta}, COMPACT_LEVEL)
        return path

    @classmethod
    def load(cls, run_dir: str | Path) -> Trace:
        """Read and :meth:`check` ``run_dir/trace.npz`` (one-line error if it is not whole)."""
        path = Path(run_dir) / TRACE_FILE
        if not path.is_file():
            raise SlfmError(f"no {TRACE_FILE} in run directory {str(run_dir)!r}")
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = decode_signals(data, str(path))
                missing = [k for k in (*SIGNALS, "meta") if k not in arrays and k not in data.files]
                if missing:
                    raise SlfmError(f"{path} is not a trace: no {', '.join(missing)}")
                fields = {k: arrays[k] for k in SIGNALS}
                internals = {k[5:]: v for k, v in arrays.items() if k.startswith("ctrl/")}
                rig = {k[4:]: v for k, v in arrays.items() if k.startswith("rig/")}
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


def write_npz(path: str | Path, arrays: dict[str, np.ndarray], level: int | None = None) -> None:
    """``np.savez_compressed`` with fixed member time stamps (:data:`ZIP_TIME`).

    ``level``: deflate's level (1 fastest, 9 smallest; None: zlib's default, 6).
    """
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            if level is None:
                with zf.open(info, "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)
            else:
                buffer = io.BytesIO()
                np.lib.format.write_array(buffer, np.asanyarray(value), allow_pickle=False)
                zf.writestr(info, buffer.getbuffer(), compresslevel=level)


ENCODING = "encoding"
"""Member of a compact ``trace.npz``: signal name → how it is stored (:func:`encode_signals`)."""
CODEC = "delta-shuffle"
"""The one codec of the compact format (:func:`pack`)."""
DIFFERENCES = 2
"""Times :func:`pack` differences a signal: the second differences of a smooth signal's
bit patterns take a fifth less room than the first."""
COMPACT_LEVEL = 1
"""Deflate level of the compact format: after :func:`pack` the higher levels save 5 % more
for twice the time."""
EXACT: dict[str, tuple[int, ...]] = {
    "t": (0,),
    "x": (0, 2),
    "u": (0,),
    "rig/x_measured": (0, 2),
    "rig/control": (0,),
    "rig/u_applied": (0,),
}
"""Rows the compact format keeps bit for bit (and every row of another ``rig/NAME``): numbers
are computed from them once saved (the plant comparison's differences of y = x1, α = x3 and
u, ``slfm plot``'s overlays of Δ y, α, u, the θ, α and input of ``slfm identify``'s
recordings). The others (the velocities, y_d, k_c(t), qpos, the controller's signals) are
only drawn."""
DRAWN_TOLERANCE = 1e-6
"""The most a drawn signal's sample may move in the compact format, as a fraction of its
row's range (max − min over the run): under a thousandth of a pixel in a figure a thousand
pixels tall. Its grid (:func:`quantized`) has steps of this size, so the samples move by
half of it at most."""


def pack(a: np.ndarray, zigzag: bool = False) -> np.ndarray:
    """The bytes of ``a`` (numeric, at least one sample) ready for deflate, (itemsize, size).

    The bit patterns as unsigned integers, differenced twice along the last axis (modulo
    2^bits, so :func:`unpack` restores them exactly), then split into byte planes: a smooth
    signal's high bytes repeat, and deflate finds them. ``zigzag`` (a grid's whole steps)
    maps the differences, signed, to 0, −1, 1, −2, … → 0, 1, 2, 3, …, so that a small
    difference of either sign has zero high bytes.
    """
    a = np.ascontiguousarray(a)
    delta = a.view(f"u{a.itemsize}")
    for _ in range(DIFFERENCES):
        delta = np.diff(delta, axis=-1, prepend=np.zeros_like(delta[..., :1]))
    if zigzag:
        signed = delta.view(f"i{a.itemsize}")
        delta = ((signed << 1) ^ (signed >> (8 * a.itemsize - 1))).view(delta.dtype)
    return np.ascontiguousarray(delta.reshape(-1).view(np.uint8).reshape(-1, a.itemsize).T)


def unpack(
    planes: np.ndarray, dtype: np.dtype, shape: tuple[int, ...], zigzag: bool = False
) -> np.ndarray:
    """The inverse of :func:`pack`: the array of ``dtype`` and ``shape``."""
    bits = np.ascontiguousarray(planes.T).view(f"u{dtype.itemsize}").reshape(shape)
    if zigzag:
        bits = (bits >> 1) ^ (np.zeros_like(bits) - (bits & 1))
    for _ in range(DIFFERENCES):
        bits = np.cumsum(bits, axis=-1, dtype=bits.dtype)
    return bits.view(dtype)


def _float32_invisible(row: np.ndarray) -> bool:
    """Whether float32 moves no sample of ``row`` by more than DRAWN_TOLERANCE of its range."""
    with np.errstate(over="ignore", invalid="ignore"):
        error = np.abs(row.astype(np.float32).astype(np.float64) - row)
    return bool(np.all(error <= DRAWN_TOLERANCE * np.ptp(row)))


def quantized(row: np.ndarray) -> tuple[np.ndarray, float, float] | None:
    """``row`` (float64) as whole steps from its minimum: (steps int32, minimum, step).

    The step is :data:`DRAWN_TOLERANCE` of the row's range; the row read back is
    ``minimum + steps * step``, checked here to move no sample by more than the tolerance
    of the range (half a step, and the rounding of that sum). None for a row that is
    constant, not finite everywhere, or not held within the bound (a range far below the
    values' own rounding).
    """
    with np.errstate(over="ignore", invalid="ignore"):
        span = float(np.ptp(row))
        if not (np.isfinite(span) and span > 0.0):
            return None
        low, step = float(row.min()), DRAWN_TOLERANCE * span
        steps = np.rint((row - low) / step)
        back = low + steps * step
        if not np.all(np.abs(back - row) <= DRAWN_TOLERANCE * span):
            return None
    return steps.astype(np.int32), low, step


def _exact_rows(name: str, rows: int) -> range | tuple[int, ...]:
    """The rows of signal ``name`` that the compact format keeps bit for bit (EXACT)."""
    if name not in EXACT and name.startswith("rig/"):
        return range(rows)
    return EXACT.get(name, ())


def encode_signals(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The members of a compact trace: each signal packed, aliased or plain, and ``encoding``.

    ``encoding`` maps a packed signal to ``{"codec", "shape", "rows", "as"}``: its rows
    (one for a 1-D signal), each :func:`pack`-ed in the dtype ``rows[i]`` and put end to end,
    are read back as ``as``; a row bit for bit equal to a row kept exact before it (the
    MuJoCo plant's α in ``qpos`` is x3) is ``rows[i] = {"alias": [NAME, ROW]}`` and takes no
    room; a signal bit for bit equal to an earlier one maps to ``{"alias": NAME}``; a signal
    without an entry (no samples) is a plain ``.npy``.
    """
    out: dict[str, np.ndarray] = {}
    table: dict[str, dict[str, Any]] = {}
    kept: dict[tuple[str, int], list[tuple[str, int, np.ndarray]]] = {}  # rows stored exact
    first: dict[str, str] = {}  # signal → the first signal bit for bit equal to it
    for name, value in arrays.items():
        bits = np.ascontiguousarray(value).view(f"u{value.itemsize}")
        first[name] = next(
            (
                other
                for other in first
                if first[other] == other
                and arrays[other].dtype == value.dtype
                and arrays[other].shape == value.shape
                and np.array_equal(np.ascontiguousarray(arrays[other]).view(bits.dtype), bits)
            ),
            name,
        )
    for name, value in arrays.items():
        value = np.ascontiguousarray(value)
        if value.ndim not in (1, 2) or value.size == 0:
            out[name] = value
            continue
        if first[name] != name:
            table[name] = {"alias": first[name]}
            continue
        rows = value.reshape(-1, value.shape[-1])
        # Rows kept exact for this signal or for any signal stored as its alias.
        exact = {i for k, v in first.items() if v == name for i in _exact_rows(k, rows.shape[0])}
        packed: list[np.ndarray] = []
        dtypes: list[Any] = []
        for i, row in enumerate(rows):
            bits = row.view(f"u{row.itemsize}")
            key = (row.dtype.str, hash(bits.tobytes()))
            same = next(
                ((k, j) for k, j, seen in kept.get(key, ()) if np.array_equal(seen, bits)), None
            )
            if same is not None:
                dtypes.append({"alias": list(same)})
                continue
            grid = quantized(row) if value.dtype == np.float64 and i not in exact else None
            if grid is not None:
                packed.append(pack(grid[0], zigzag=True).reshape(-1))
                dtypes.append({"grid": [grid[1], grid[2]]})
                continue
            if value.dtype == np.float64 and i not in exact and _float32_invisible(row):
                row = row.astype(np.float32)
            else:
                kept.setdefault(key, []).append((name, i, bits))
            packed.append(pack(row).reshape(-1))
            dtypes.append(row.dtype.str)
        table[name] = {
            "codec": CODEC,
            "shape": list(value.shape),
            "rows": dtypes,
            "as": value.dtype.str,
        }
        out[name] = np.concatenate(packed) if packed else np.zeros(0, np.uint8)
    out[ENCODING] = np.array(json.dumps(table))
    return out


def decode_signals(data: Any, where: str) -> dict[str, np.ndarray]:
    """The signals of an open ``trace.npz`` (either format), ``meta`` and ``encoding`` aside.

    Raises:
        SlfmError: ``encoding`` is not a table of :func:`encode_signals`, or a member does
            not match its entry (one line, naming the signal).
    """
    names = [k for k in data.files if k not in ("meta", ENCODING)]
    if ENCODING not in data.files:
        return {k: data[k] for k in names}
    raw = data[ENCODING]
    table = json.loads(str(raw)) if raw.shape == () and raw.dtype.kind == "U" else None
    if not isinstance(table, dict):
        raise SlfmError(f"{where}: {ENCODING} must be one JSON object")
    out: dict[str, np.ndarray] = {}
    for name in [*table, *(k for k in names if k not in table)]:  # the order they were written
        entry = table.get(name)
        if entry is None:
            out[name] = data[name]
        elif not isinstance(entry, dict):
            raise SlfmError(f"{where}: {ENCODING}[{name!r}] must be an object, got {entry!r}")
        elif "alias" in entry:
            if entry["alias"] not in out:
                raise SlfmError(f"{where}: signal {name!r} is an alias of no earlier signal")
            out[name] = out[entry["alias"]]
        else:
            out[name] = _decode(data, name, entry, where, out)
    return out


def _decode(data: Any, name: str, entry: dict, where: str, done: dict) -> np.ndarray:
    """One packed signal (:func:`encode_signals`), checked against its ``encoding`` entry.

    ``done``: the signals decoded before it, which its row aliases name.
    """
    try:
        shape = tuple(int(n) for n in entry["shape"])
        rows = entry["rows"]
        final = np.dtype(entry["as"])
        dtypes = [_row_dtype(r) for r in rows]
        ok = (
            entry.get("codec") == CODEC
            and len(shape) in (1, 2)
            and min(shape) > 0
            and len(rows) == (shape[0] if len(shape) == 2 else 1)
            and all(
                d.kind in "fiu" and d.itemsize in (1, 2, 4, 8)
                for d in (*(d for d in dtypes if d is not None), final)
            )
        )
    except (KeyError, TypeError, ValueError):
        ok = False
    if not ok:
        raise SlfmError(f"{where}: {ENCODING}[{name!r}] is not a packed signal: {entry!r}")
    if name not in data.files:
        raise SlfmError(f"{where}: no member for signal {name!r}")
    packed = data[name]
    n = shape[-1]
    size = n * sum(d.itemsize for d in dtypes if d is not None)
    if packed.dtype != np.uint8 or packed.shape != (size,):
        raise SlfmError(
            f"{where}: signal {name!r} must be packed as {size} bytes, got "
            f"{packed.dtype} {packed.shape}"
        )
    out = np.empty((len(rows), n), dtype=final)
    at = 0
    for i, (row, dtype) in enumerate(zip(rows, dtypes, strict=True)):
        if dtype is None:  # an earlier row of an earlier signal or of this one
            out[i] = _aliased_row(row, {**done, name: out[:i]}, name, n, final, where)
            continue
        planes = packed[at : at + n * dtype.itemsize].reshape(dtype.itemsize, n)
        values = unpack(planes, dtype, (n,), zigzag=isinstance(row, dict))
        if isinstance(row, dict):  # a grid: minimum + steps × step, as quantized checked
            low, step = row["grid"]
            out[i] = low + values.astype(np.float64) * step
        else:
            out[i] = values
        at += n * dtype.itemsize
    return out.reshape(shape)


def _row_dtype(row: Any) -> np.dtype | None:
    """How a row of ``encoding``'s ``rows`` is packed.

    Its dtype; int32 for a grid (``{"grid": [minimum, step]}``, :func:`quantized`,
    packed zigzag); None for an alias.
    """
    if isinstance(row, dict) and "grid" in row:
        low, step = (float(v) for v in row["grid"])
        if not (math.isfinite(low) and math.isfinite(step) and step > 0):
            raise ValueError(f"bad grid {row['grid']!r}")
        return np.dtype("<i4")
    return None if isinstance(row, dict) else np.dtype(row)


def _aliased_row(
    row: dict, done: dict, name: str, n: int, dtype: np.dtype, where: str
) -> np.ndarray:
    """The earlier signal's row that ``row = {"alias": [NAME, ROW]}`` names."""
    target: Any = row.get("alias")
    ok = isinstance(target, list) and len(target) == 2 and isinstance(target[1], int)
    source = done.get(target[0]) if ok and isinstance(target[0], str) else None
    if source is not None and source.dtype == dtype:
        rows = source.reshape(-1, source.shape[-1])
        if 0 <= target[1] < rows.shape[0] and rows.shape[1] == n:
            return rows[target[1]]
    raise SlfmError(f"{where}: signal {name!r} has a row alias of no earlier row: {row!r}")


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
