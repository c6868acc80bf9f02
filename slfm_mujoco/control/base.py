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
clock, the form) are grouped by :meth:`Controller.batch_key`. :class:`StackedController`
declares what the loop calls on a stacked controller (a stacked :class:`Controller` or a
:class:`Sequential`).
"""

from __future__ import annotations

import abc
import copy
import dataclasses
import math
from collections.abc import Sequence
from typing import Any, ClassVar, Protocol, cast

import numpy as np

from slfm_mujoco.control.reference import Constraints, Reference
from slfm_mujoco.control.search import SearchDim
from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.rig import RigParams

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
    rig: RigParams = RigParams()
    """The rig between controller and physics (actuator, sample rate, delay, link damping),
    for a controller that models it (``mpc``); the ideal rig by default."""

    @property
    def n_control(self) -> int:
        """Number of control updates in the run."""
        return int(math.floor(self.t_end / self.control_period + 1e-9))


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
    into its input (``sim/engine.py: _input``)."""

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
    def update(self, t: float, x: np.ndarray) -> np.ndarray | float:
        """Torque u(t) [N·m] for the measured x(t); advance internal states one period.

        A float for x (4,); (B,) for a stacked controller's x (B, 4).
        """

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

    def report(self) -> dict[str, Any] | None:
        """What the controller measured of itself over the run, or None (the default).

        The run's ``controller_report`` metric (``mpc``: its solver's times). Not a
        signal: a wall time differs from run to run, and the trace stays reproducible.
        """
        return None

    def batch_key(self) -> tuple:
        """What samples in one batch must share (default: the clock and the run length)."""
        return (self.task.control_period, self.task.n_control, self.task.method)

    @classmethod
    def stack(cls, controllers: Sequence[Controller]) -> StackedController:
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
        return cast(StackedController, out)  # stacked: update takes (B, 4), returns (B,)

    @property
    def batch(self) -> int | None:
        """B of a stacked controller, None for a single one."""
        return None if self.tasks is None else len(self.tasks)


class StackedController(Protocol):
    """B controllers side by side: what the loop calls each control period.

    States are (B, 4), torques (B,), every signal (B, k) and the barrier's (k_b, v) (B, k).
    """

    @property
    def task(self) -> Task:
        """The first sample's task (clock, run length)."""

    @property
    def tasks(self) -> tuple[Task, ...] | None:
        """Every sample's task."""

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """The signals of the last update, each (B, k)."""

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Initialize sample b's states at time t0 [s] for its measured state x0[b]."""

    def update(self, t: float, x: np.ndarray) -> np.ndarray:
        """Torques u(t) (B,) [N·m] for the measured states x(t) (B, 4)."""

    def applied(self, u_applied: np.ndarray, u_asked: np.ndarray) -> None:
        """Hear what each actuator does with its command, (B,) each [N·m]."""

    def barrier(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(k_b, v) of the last update, (B, k) each, or None without a barrier."""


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
        self.actuator_input = first.actuator_input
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
        # np.array of the list: np.stack's (B, k) copy, at a fraction of its cost per update
        self.signals = {
            k: np.array([np.atleast_1d(c.signals[k]) for c in self.controllers]) for k in names
        }
        return u

    def applied(self, u_applied: np.ndarray, u_asked: np.ndarray) -> None:
        """Tell controller b its own applied and asked torques."""
        for c, ua, uq in zip(self.controllers, u_applied, u_asked, strict=True):
            c.applied(float(ua), float(uq))

    def barrier(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Stacked (k_b, v), or None without a barrier."""
        pairs = [c.barrier() for c in self.controllers]
        if any(p is None for p in pairs):
            return None
        kb, v = zip(*(p for p in pairs if p is not None), strict=True)
        return np.stack(kb), np.stack(v)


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


def positive_vector(name: str, values: Any, n: int, zero: bool = False) -> tuple[float, ...]:
    """Validate n finite values > 0 (``zero``: ≥ 0; a scalar is broadcast); one-line error."""
    bound = ">= 0" if zero else "> 0"
    arr = np.atleast_1d(np.asarray(values, dtype=float)) if _numeric(values) else None
    if arr is None or arr.ndim != 1 or arr.size not in (1, n):
        raise ParameterError(f"{name} must be {n} numbers {bound}, got {values!r}")
    arr = np.broadcast_to(arr, (n,))
    if not np.all(np.isfinite(arr)) or np.any(arr < 0 if zero else arr <= 0):
        raise ParameterError(f"{name} must be {n} numbers {bound}, got {arr.tolist()}")
    return tuple(float(a) for a in arr)


def _numeric(values: Any) -> bool:
    try:
        np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        return False
    return True
