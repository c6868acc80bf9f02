"""A rig's recording: the input it was sent and what its encoder and gauge read.

Two sources give the same :class:`Recording`:

- a CSV file whose header names its columns: ``t`` [s], ``u`` (the actuator's input at t,
  held until the next row: a torque [N·m], or a voltage [V] on a ``dc_motor`` rig),
  ``theta`` [rad] (the hub encoder), ``alpha`` [rad] (the deflection gauge), and if it has
  them ``r`` [rad] (the reference of a closed-loop experiment), ``theta_dot`` and
  ``alpha_dot`` [rad/s] (the rig's rate readings, for the start state); other columns are
  ignored, the order is free. Lines before the header that begin with ``#`` may name what
  produced the recording, as ``--set`` does: ``# controller = state_feedback``,
  ``# state_feedback.k = [6.0, 2.25, 0.0, 0.0]``, ``# rig.sample_rate = 1000``;
- a run directory of ``slfm simulate``: the measured signals the controller saw
  (``rig/x_measured``: the readings themselves unless the rig's velocity sensor is the
  ``observer``, whose estimate replaces them, a run refused here) and the input the
  software sent. The trace keeps the input the
  actuator got (``rig/control``), which with a delay of d samples, m samples per update,
  is the one sent ⌈d/m⌉ updates before; the sent input is read from it and the last
  ⌈d/m⌉ rows, whose sent input the run did not apply, are dropped.

Every bad file is one line naming the line of the file (the header is line 1): a missing
or repeated column, a field that is not a number or not finite, a ragged row, time that
does not increase, too few rows, and values whose units cannot be right (a deflection
beyond π/2, a hub faster than :data:`MAX_HUB_RATE`, a sample period above
:data:`MAX_SAMPLE_PERIOD`).
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.plant.coordinates import paper_to_joint
from slfm_mujoco.sim.trace import TRACE_FILE, Trace, atomic_path

COLUMNS = ("t", "u", "theta", "alpha")
"""The columns a recording needs: time [s], input, hub angle [rad], deflection [rad]."""
OPTIONAL = ("r", "theta_dot", "alpha_dot")
"""Columns a recording may have: the reference [rad], the rate readings [rad/s]."""
CONTROLLER_KEY = "controller"
"""The ``#`` line that names the controller of a closed-loop recording."""
MIN_ROWS = 20
"""Fewest samples a recording may hold."""
MAX_DEFLECTION = math.pi / 2
"""|α| above this [rad] is not a link's deflection (degrees?)."""
MAX_HUB_RATE = 1e3
"""|Δθ/Δt| above this [rad/s] between two samples is not a hub (degrees, counts?): the
SRV02's motor tops out at 628 rad/s, its hub at 1/70 of that."""
MAX_SAMPLE_PERIOD = 0.1
"""A median sample period above this [s] cannot resolve a flexible link (milliseconds?)."""


@dataclasses.dataclass(frozen=True)
class Recording:
    """The samples of a recording, time from its first sample.

    Attributes:
        t: Sample times [s] from 0, strictly increasing, (n,).
        u: Actuator input sent at t[k], held to t[k+1] [N·m or V], (n,).
        theta: Hub encoder reading [rad], (n,).
        alpha: Deflection gauge reading [rad], (n,).
        source: Where it was read from.
        rows: Where each sample is in the source, for errors: "line 7" of a CSV file.
        r: The reference of a closed-loop experiment [rad], (n,), or None (open loop).
        rates: (θ̇, α̇) readings [rad/s], (2, n), or None.
        settings: The ``# key = value`` lines, as ``--set`` items ("key=value").
    """

    t: np.ndarray
    u: np.ndarray
    theta: np.ndarray
    alpha: np.ndarray
    source: str
    rows: tuple[str, ...] = ()
    r: np.ndarray | None = None
    rates: np.ndarray | None = None
    settings: tuple[str, ...] = ()

    @property
    def closed_loop(self) -> bool:
        """True when the recording carries its reference (column ``r``)."""
        return self.r is not None

    @property
    def controller(self) -> str | None:
        """The controller its ``# controller = NAME`` line names, or None."""
        for item in self.settings:
            key, _, value = item.partition("=")
            if key.strip() == CONTROLLER_KEY:
                return value.strip().strip("'\"")
        return None

    @property
    def assignments(self) -> tuple[str, ...]:
        """Its ``# key = value`` lines but the controller's name, as ``--set`` items."""
        return tuple(i for i in self.settings if i.partition("=")[0].strip() != CONTROLLER_KEY)

    @property
    def first_reading(self) -> np.ndarray:
        """(θ, α, θ̇, α̇) of the first sample [rad, rad/s]; rates 0 without rate columns."""
        rates = (0.0, 0.0) if self.rates is None else tuple(self.rates[:, 0])
        return np.array([self.theta[0], self.alpha[0], *rates], dtype=float)

    def row(self, k: int) -> str:
        """Where sample k is in the source ("line 7 of 'rec.csv'")."""
        where = self.rows[k] if self.rows else f"sample {k + 1}"
        return f"{where} of {self.source!r}"

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def duration(self) -> float:
        """t[-1] [s]."""
        return float(self.t[-1])

    def window(self, span: tuple[float, float] | None) -> np.ndarray:
        """Boolean mask (n,) of the samples with a <= t <= b (all samples for None)."""
        if span is None:
            return np.ones(self.t.size, dtype=bool)
        a, b = span
        return (self.t >= a - 1e-12) & (self.t <= b + 1e-12)


def parse_window(text: str | None, name: str, duration: float) -> tuple[float, float] | None:
    """``"a:b"`` [s] as (a, b) inside [0, duration]; None for None. ``b`` may be omitted."""
    if text is None:
        return None
    head, sep, tail = str(text).partition(":")
    try:
        a = float(head) if head.strip() else 0.0
        b = float(tail) if tail.strip() else duration
    except ValueError:
        a = b = math.nan
    if not sep or not (math.isfinite(a) and math.isfinite(b)):
        raise SlfmError(f"{name} must be START:END in seconds (e.g. 0:5), got {text!r}")
    if not 0.0 <= a < b <= duration + 1e-9:
        raise SlfmError(
            f"{name} {text!r} must satisfy 0 <= START < END <= {duration:g} s "
            f"(the recording's length)"
        )
    return a, b


def read_recording(path: str | Path) -> Recording:
    """Read a CSV recording or a run directory (module docstring); one-line errors."""
    path = Path(path)
    if path.is_dir():
        if not (path / TRACE_FILE).is_file():
            raise SlfmError(
                f"recording {str(path)!r} is a directory without {TRACE_FILE}: "
                "not a run directory of slfm simulate"
            )
        return _from_run(path)
    if not path.is_file():
        raise SlfmError(f"recording {str(path)!r} does not exist")
    return _from_csv(path)


def _from_run(path: Path) -> Recording:
    trace = Trace.load(path)
    if "x_measured" not in trace.rig or "control" not in trace.rig:
        raise SlfmError(
            f"run directory {str(path)!r} holds no measured signals (rig/"
            "x_measured, rig/control): record it with slfm simulate"
        )
    rig = trace.meta.get("rig") or {}
    if rig.get("velocity") == "observer":
        raise SlfmError(
            f"run directory {str(path)!r} was run with rig.velocity = 'observer': "
            "what it kept is the observer's estimate, not the encoder and gauge "
            "readings; record with --set rig.velocity=hpf"
        )
    rate, t = float(rig.get("sample_rate", 0.0) or 0.0), trace.t
    per_update = max(1, round(float(t[1] - t[0]) * rate)) if rate and len(t) > 1 else 1
    delay = math.ceil(int(rig.get("delay", 0)) / per_update)  # whole updates
    n = len(trace) - delay
    if n < MIN_ROWS:
        raise SlfmError(
            f"run directory {str(path)!r} holds {max(n, 0)} samples; a recording "
            f"needs at least {MIN_ROWS}"
        )
    eta = paper_to_joint(trace.rig["x_measured"])  # (4, n): θ, α, θ̇, α̇
    return _checked(
        trace.t[:n],
        trace.rig["control"][delay:],
        eta[0, :n],
        eta[1, :n],
        str(path),
        lines=np.arange(n) + 1,
        what="sample",
    )


def _from_csv(path: Path) -> Recording:
    name = str(path)
    try:
        with path.open(newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except UnicodeDecodeError:
        raise SlfmError(f"recording {name!r} is not a text (UTF-8) CSV file") from None
    except (OSError, csv.Error) as exc:
        raise SlfmError(f"cannot read recording {name!r}: {exc}") from None
    lines = [(i + 1, r) for i, r in enumerate(rows) if any(c.strip() for c in r)]
    settings = []
    while lines and lines[0][1][0].lstrip().startswith("#"):
        line, fields = lines.pop(0)
        text = ",".join(fields).lstrip()[1:].strip()
        if text:
            if "=" not in text or not text.partition("=")[0].strip():
                raise SlfmError(
                    f"line {line} of {name!r}: a '#' line before the header must be "
                    f"'# key = value' (e.g. '# controller = state_feedback'), got {text!r}"
                )
            settings.append(text)
    if not lines:
        raise SlfmError(
            f"recording {name!r} is empty; its first line must be a header naming "
            f"the columns {', '.join(COLUMNS)}"
        )
    first, header = lines[0]
    header = [c.strip() for c in header]
    if all(_is_number(c) for c in header):
        raise SlfmError(
            f"line {first} of {name!r} is numbers, not a header: the first line "
            f"must name the columns ({', '.join(COLUMNS)})"
        )
    for column in COLUMNS:
        if header.count(column) > 1:
            raise SlfmError(
                f"line {first} of {name!r}: column {column!r} appears {header.count(column)} times"
            )
        if column not in header:
            raise SlfmError(
                f"recording {name!r} has no column {column!r} (line {first}: "
                f"{', '.join(header)}); it needs t [s], u, theta [rad], alpha [rad]"
            )
    for column in OPTIONAL:
        if header.count(column) > 1:
            raise SlfmError(
                f"line {first} of {name!r}: column {column!r} appears {header.count(column)} times"
            )
    if ("theta_dot" in header) != ("alpha_dot" in header):
        raise SlfmError(
            f"recording {name!r} has one of the columns theta_dot, alpha_dot; give both or neither"
        )
    columns = COLUMNS + tuple(c for c in OPTIONAL if c in header)
    index = [header.index(c) for c in columns]
    data = np.empty((len(lines) - 1, len(columns)))
    numbers = np.empty(len(lines) - 1, dtype=int)
    for row, (line, fields) in enumerate(lines[1:]):
        if len(fields) != len(header):
            raise SlfmError(
                f"line {line} of {name!r} has {len(fields)} fields, the header {len(header)}"
            )
        for j, (column, i) in enumerate(zip(columns, index, strict=True)):
            text = fields[i].strip()
            try:
                value = float(text)
            except ValueError:
                raise SlfmError(
                    f"line {line} of {name!r}, column {column}: {text!r} is not a number"
                ) from None
            if not math.isfinite(value):
                raise SlfmError(f"line {line} of {name!r}, column {column}: {text} is not finite")
            data[row, j] = value
        numbers[row] = line
    named = dict(zip(columns, data.T, strict=True))
    rates = np.stack([named["theta_dot"], named["alpha_dot"]]) if "theta_dot" in named else None
    recording = _checked(
        named["t"], named["u"], named["theta"], named["alpha"], name, lines=numbers, what="line"
    )
    return dataclasses.replace(recording, r=named.get("r"), rates=rates, settings=tuple(settings))


def _checked(t, u, theta, alpha, name: str, lines: np.ndarray, what: str) -> Recording:
    """The recording after the checks of time and units; ``lines`` name each sample."""
    t, u, theta, alpha = (np.asarray(v, dtype=float) for v in (t, u, theta, alpha))
    where = f"of {name!r}"
    if t.size < MIN_ROWS:
        raise SlfmError(f"recording {name!r} has {t.size} samples; at least {MIN_ROWS} are needed")
    for label, values in (("u", u), ("theta", theta), ("alpha", alpha)):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise SlfmError(f"{what} {lines[bad[0]]} {where}: {label} is not finite")
    step = np.diff(t)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        k = bad[0] + 1
        raise SlfmError(
            f"{what} {lines[k]} {where}: t = {t[k]:.9g} s is not after the previous "
            f"sample's {t[k - 1]:.9g} s (time must increase)"
        )
    period = float(np.median(step))
    if period > MAX_SAMPLE_PERIOD:
        raise SlfmError(
            f"recording {name!r}: the median sample period is {period:g} s, above "
            f"{MAX_SAMPLE_PERIOD:g} s; t must be in seconds (milliseconds?)"
        )
    bad = np.flatnonzero(np.abs(alpha) > MAX_DEFLECTION)
    if bad.size:
        k = bad[0]
        raise SlfmError(
            f"{what} {lines[k]} {where}: |alpha| = {abs(alpha[k]):.4g} is more than "
            f"pi/2 rad; alpha must be in radians (degrees?)"
        )
    rate = np.abs(np.diff(theta)) / step
    bad = np.flatnonzero(rate > MAX_HUB_RATE)
    if bad.size:
        k = bad[0] + 1
        raise SlfmError(
            f"{what} {lines[k]} {where}: theta moves {rate[k - 1]:.4g} rad/s from the "
            f"previous sample, above {MAX_HUB_RATE:g}; theta must be in radians "
            "(degrees or encoder counts?)"
        )
    return Recording(
        t=t - t[0],
        u=u,
        theta=theta,
        alpha=alpha,
        source=name,
        rows=tuple(f"{what} {k}" for k in lines),
    )


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def write_recording(path: str | Path, recording: Recording) -> None:
    """Write ``recording`` as the CSV that :func:`read_recording` reads (for tests, tools).

    Its reference, rates and ``#`` settings are written too where it has them.
    """
    names, columns = list(COLUMNS), [recording.t, recording.u, recording.theta, recording.alpha]
    if recording.r is not None:
        names.append("r")
        columns.append(recording.r)
    if recording.rates is not None:
        names += ["theta_dot", "alpha_dot"]
        columns += [recording.rates[0], recording.rates[1]]
    rows = np.column_stack(columns)
    text = (
        "".join(f"# {item}\n" for item in recording.settings)
        + ",".join(names)
        + "\n"
        + "".join(",".join(f"{v:.17g}" for v in row) + "\n" for row in rows)
    )
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text)
