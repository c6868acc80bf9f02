"""The controller interface.

A controller is built from a :class:`Task` (what it knows of the plant, what it must track,
its clock) and its gain table, reset to the initial time and measured state, and then
called once per control period: :meth:`Controller.update` returns the torque u(t_n) [N·m]
from the measured state x(t_n) and advances the controller's own states to t_{n+1}. The
signals of the last update (tracking errors, adaptive weights, ...) are in
:attr:`Controller.signals` for logging; each is an array of fixed shape.

Batches: :meth:`Controller.stack` merges B controllers of one class into one whose
per-sample parameters (the attributes named in ``batched``) carry a leading batch axis
(B, ...); it then takes states (B, 4), returns torques (B,) and signals (B, k), all by
array operations. The closed loop only ever runs stacked controllers (a single run is a
batch of one); an unstacked controller takes (4,) and is what stability analysis and the
unit tests differentiate and probe. Samples that must share something (the order q, the
clock, the form) are grouped by :meth:`Controller.batch_key`.
"""

from __future__ import annotations

import abc
import copy
import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import numpy as np

from slfm_mujoco.control.reference import Constraints, Reference
from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.plant.params import PlantParams

PLANT_ORDER_WORD = "plant"
"""``q = "plant"`` in a gain table: the Caputo order of the plant the controller runs on."""


@dataclasses.dataclass(frozen=True)
class Task:
    """What a controller is given: its plant model, the target, and its clock."""

    plant: PlantParams
    """The plant parameters the controller's model uses."""
    reference: Reference
    constraints: Constraints
    control_period: float
    """Update period [s]."""
    t_end: float
    """Run length [s] (sizes the fractional memory)."""
    method: str = "fast"
    """Fractional stepping of the controller's own states: ``fast`` or ``full``."""
    plant_order: float = 1.0
    """Caputo order of the plant the controller runs on (1 for MuJoCo); a gain table may
    ask for it with ``"plant"`` as the value of an order (``q = "plant"``)."""

    @property
    def n_control(self) -> int:
        """Number of control updates in the run."""
        return int(math.floor(self.t_end / self.control_period + 1e-9))


@dataclasses.dataclass(frozen=True)
class SearchDim:
    """One tuned gain, searched in [low, high].

    ``name`` is a field of the gains (``xi``) or one entry of a vector field, 1-based as in
    the paper (``c[2]``).
    """

    name: str
    low: float
    high: float
    log: bool = False
    """Sample log-uniformly (needs low > 0)."""

    def __post_init__(self) -> None:
        for bound in (self.low, self.high):
            if not math.isfinite(bound):
                raise ParameterError(f"search bound of {self.name} must be finite, got {bound!r}")
        if self.low >= self.high:
            raise ParameterError(
                f"search bound of {self.name}: low must be < high, got "
                f"low = {self.low:g}, high = {self.high:g}"
            )
        if self.log and self.low <= 0:
            raise ParameterError(f"log search of {self.name} needs low > 0, got {self.low:g}")

    @property
    def field(self) -> tuple[str, int | None]:
        """(gain field, 0-based index or None) named by :attr:`name`."""
        head, sep, tail = self.name.partition("[")
        if not sep:
            return head, None
        if not tail.endswith("]") or not tail[:-1].isdigit() or int(tail[:-1]) < 1:
            raise ParameterError(f"bad gain name {self.name!r}: use NAME or NAME[i], i >= 1")
        return head, int(tail[:-1]) - 1


class Controller(abc.ABC):
    """Base class: ``reset``, ``update -> u``, ``applied``, ``signals``, ``barrier()``.

    ``search_space`` is what ``slfm tune`` searches by default (:class:`SearchDim`).
    """

    name: ClassVar[str]
    gains_type: ClassVar[type]
    batched: ClassVar[tuple[str, ...]] = ()
    """Attributes holding per-sample parameters, stacked along a new first axis by
    :meth:`stack` (a scalar becomes (B, 1), so that it broadcasts against (B, k))."""
    tasks: tuple[Task, ...] | None = None
    """The samples' tasks of a stacked controller; None for a single one."""
    search_space: ClassVar[tuple[SearchDim, ...]] = ()
    feedback: ClassVar[bool] = True
    """False for an open-loop signal (an excitation): not a tracking controller, so not one
    of the controllers ``slfm compare`` and ``slfm reproduce`` run by default."""
    tracks: ClassVar[str] = "tip"
    """The output it tracks: ``tip`` (x1, the paper's) or ``redefined`` (y = θ + λ x3 of
    the beam designs, BEAM.md §11-12). ``slfm compare`` and ``slfm reproduce`` run the
    ``tip`` ones by default: the scenarios of Tables 1 and 2 hold gains for those only."""
    actuator_input: ClassVar[bool] = False
    """True: :meth:`update` returns the actuator's input itself (a voltage on a
    ``dc_motor``), which the loop sends unchanged; False: a torque, which the rig turns
    into its input (:meth:`~slfm_mujoco.plant.rig.RigParams.control`)."""

    def __init__(self, task: Task, table: dict[str, Any] | None = None, **options: Any) -> None:
        self.task = task
        # An order given as "plant" is the Caputo order of the plant the controller runs on.
        table = {
            k: task.plant_order if v == PLANT_ORDER_WORD else v for k, v in (table or {}).items()
        }
        self.gains = parse_gains(self.gains_type, self.name, table, options)
        self.signals: dict[str, np.ndarray] = {}

    @abc.abstractmethod
    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Initialize the controller's states at time t0 [s] for the measured state x0."""

    @abc.abstractmethod
    def update(self, t: float, x: np.ndarray) -> float:
        """Torque u(t) [N·m] for the measured x(t); advance internal states one period."""

    def applied(self, u_applied: float, u_asked: float) -> None:  # noqa: B027 - optional
        """Hear what the actuator does with a command, after each update (default: ignored).

        Args:
            u_applied: Torque the actuator applies now [N·m] (after limits, back-EMF).
            u_asked: The torque the command now applied asked for [N·m]: the last update's
                u, or with a computation delay the one before. u_applied − u_asked is the
                actuator's error alone (saturation, back-EMF misestimate), not the delay.
        """

    def barrier(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(k_b, v) of the last update for barrier monitoring, or None without a barrier."""
        return None

    def batch_key(self) -> tuple:
        """What samples in one batch must share (default: the clock and the run length)."""
        return (self.task.control_period, self.task.n_control, self.task.method)

    @classmethod
    def stack(cls, controllers: Sequence[Controller]) -> Controller:
        """One controller running the B given ones side by side (see the module docstring).

        Raises:
            SlfmError: The controllers are not all of this class with one batch key.
        """
        first = controllers[0]
        if not cls.batched:  # a controller written for one sample (a plug-in): side by side
            return Sequential(controllers)
        key = first.batch_key()
        for c in controllers:
            if type(c) is not cls or c.batch_key() != key:
                raise SlfmError(
                    f"cannot batch {type(c).__name__} {c.batch_key()} with {cls.__name__} {key}"
                )
        out = copy.copy(first)
        for name in cls.batched:
            values = [np.asarray(getattr(c, name), dtype=float) for c in controllers]
            stacked = np.stack(values)
            setattr(out, name, stacked[:, None] if values[0].ndim == 0 else stacked)
        out.tasks = tuple(c.task for c in controllers)
        out.signals = {}
        return out

    def _advance(
        self, u: np.ndarray, deriv: np.ndarray, solve: Callable | None = None
    ) -> np.ndarray | float:
        """Advance ``self.stepper`` by ``deriv`` (..., n); return u, (B,) or a float.

        ``solve``: the linearly implicit correction of ``MixedStepper.advance``, if any.
        A sample whose derivative is not finite gets u = NaN (the loop's monitor stops it)
        and a zero derivative, so that the others of its batch go on.
        """
        bad = ~np.isfinite(deriv).all(axis=-1)
        if bad.any():
            deriv = np.where(bad[..., None], 0.0, deriv)
            u = np.where(bad, np.nan, u)
        if solve is None:
            self.stepper.advance(deriv.ravel())
        else:
            self.stepper.advance(deriv.ravel(), solve)
        return u if self.tasks is not None else float(u)

    def _tabulate(self, t0: float, fn: Callable[[Task, np.ndarray], list]) -> None:
        """Tabulate ``fn(task, t)`` (k rows) on the control grid from t0 for every sample.

        The table is (k, n) for a single controller, (B, k, n) when stacked; see
        :meth:`_lookup`. Used for the reference signals, computed once per run.
        """
        task = self.task
        self._t0 = t0
        self._grid = t0 + task.control_period * np.arange(task.n_control + 2)
        self._fn = fn
        rows = [np.stack(fn(tk, self._grid)) for tk in (self.tasks or (task,))]
        self._table = np.stack(rows) if self.tasks is not None else rows[0]

    def _lookup(self, t: float) -> np.ndarray:
        """The tabulated rows at t, (..., k): from the table on the grid, else computed."""
        k = int(round((t - self._t0) / self.task.control_period))
        if 0 <= k < self._grid.size and abs(self._grid[k] - t) <= 1e-9:
            return self._table[..., k]
        t = np.asarray(t, dtype=float)
        rows = [np.stack(self._fn(tk, t)) for tk in (self.tasks or (self.task,))]
        return np.stack(rows) if self.tasks is not None else rows[0]

    @property
    def batch(self) -> int | None:
        """B of a stacked controller, None for a single one."""
        return None if self.tasks is None else len(self.tasks)


def kernel_rows(
    rows: Callable,
    ctrl: Controller,
    t: float,
    x: np.ndarray,
    signals: Sequence[tuple[str, int, int]],
    y: np.ndarray | None = None,
    du: Any = 0.0,
    ref: np.ndarray | None = None,
):
    """Run a controller's compiled ``update_rows`` kernel from Python on one or B samples.

    ``rows(t, x, y, p, ref, du, deriv, sig, u)`` takes (B, ...) arrays; x is (4,) or
    (B, 4), y the controller's states (n,) or (B, n) (none by default), ``ctrl.params``
    its parameters, ``ref`` the reference row at t (default: ``ctrl._lookup(t)``).
    ``signals`` names the columns of sig: (name, first, end). Returns (u (B,), signals)
    for rows of y's or x's batch, plus deriv (B, n) when y is given.
    """
    xs = np.atleast_2d(np.asarray(x, dtype=float))
    ys = np.zeros((xs.shape[0], 0)) if y is None else np.atleast_2d(y)
    n = max(xs.shape[0], ys.shape[0])
    ref = ctrl._lookup(t) if ref is None else ref
    args = [
        np.ascontiguousarray(np.broadcast_to(a, (n, *np.shape(a)[-1:])), dtype=float)
        for a in (xs, ys, np.atleast_2d(ctrl.params), np.atleast_2d(ref))
    ]
    dus = np.ascontiguousarray(np.broadcast_to(du, (n,)), dtype=float)
    deriv, u = np.empty(args[1].shape), np.empty(n)
    sig = np.empty((n, signals[-1][2]))
    rows(float(t), *args, dus, deriv, sig, u)
    named = {name: sig[:, a:b] for name, a, b in signals}
    if ctrl.tasks is None and np.ndim(x) == 1 and (y is None or np.ndim(y) == 1):
        named = {k: v[0] for k, v in named.items()}
    return (u, named) if y is None else (u, deriv, named)


class Sequential:
    """B single-sample controllers behind the stacked interface, updated one by one.

    What :meth:`Controller.stack` gives for a class that declares no ``batched``
    attributes (e.g. a plug-in written for x (4,)): correct for any B, not fast.
    """

    def __init__(self, controllers: Sequence[Controller]) -> None:
        self.controllers = list(controllers)
        first = self.controllers[0]
        self.name, self.task = first.name, first.task
        self.gains = getattr(first, "gains", None)
        self.tasks = tuple(c.task for c in self.controllers)
        self.signals: dict[str, np.ndarray] = {}

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Reset controller b at x0[b]."""
        for c, x in zip(self.controllers, x0, strict=True):
            c.reset(t0, x)
        self.signals = {}

    def update(self, t: float, x: np.ndarray) -> np.ndarray:
        """Torques (B,) from the states (B, 4); signals stacked (B, k)."""
        u = np.array(
            [c.update(t, xb) for c, xb in zip(self.controllers, x, strict=True)], dtype=float
        )
        names = self.controllers[0].signals
        self.signals = {
            k: np.stack([np.atleast_1d(c.signals[k]) for c in self.controllers]) for k in names
        }
        return u

    def applied(self, u_applied: np.ndarray, u_asked: np.ndarray) -> None:
        """Tell controller b its own applied and asked torques."""
        for c, ua, uq in zip(self.controllers, u_applied, u_asked, strict=True):
            c.applied(float(ua), float(uq))

    def barrier(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Stacked (k_b, v), or None without a barrier."""
        pairs = [c.barrier() for c in self.controllers]
        if pairs[0] is None:
            return None
        return np.stack([p[0] for p in pairs]), np.stack([p[1] for p in pairs])


def parse_gains(cls: type, section: str, table: dict[str, Any], options: dict[str, Any]) -> Any:
    """Build the gains dataclass ``cls`` from a scenario table plus keyword options."""
    merged = {**table, **{k: v for k, v in options.items() if v is not None}}
    known = {f.name for f in dataclasses.fields(cls)}
    for key in merged:
        if key not in known:
            raise ParameterError(f"unknown key {section}.{key}; known: {', '.join(sorted(known))}")
    try:
        return cls(**merged)
    except TypeError as exc:
        raise ParameterError(f"bad [{section}] table: {exc}") from None


def positive_vector(name: str, values: Any, n: int) -> tuple[float, ...]:
    """Validate n finite values > 0 (a scalar is broadcast); one-line error otherwise."""
    arr = np.atleast_1d(np.asarray(values, dtype=float)) if _numeric(values) else None
    if arr is None or arr.ndim != 1 or arr.size not in (1, n):
        raise ParameterError(f"{name} must be {n} numbers > 0, got {values!r}")
    arr = np.broadcast_to(arr, (n,))
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ParameterError(f"{name} must be {n} numbers > 0, got {arr.tolist()}")
    return tuple(float(a) for a in arr)


def _numeric(values: Any) -> bool:
    try:
        np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        return False
    return True
