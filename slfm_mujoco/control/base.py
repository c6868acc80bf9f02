"""The controller interface.

A controller is built from a :class:`Task` (what it knows of the plant, what it must track,
its clock) and its gain table, reset to the initial time and measured state, and then
called once per control period: :meth:`Controller.update` returns the torque u(t_n) [N·m]
from the measured state x(t_n) and advances the controller's own states to t_{n+1}. The
signals of the last update (tracking errors, adaptive weights, ...) are in
:attr:`Controller.signals` for logging; each is an array of fixed shape.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from typing import Any, ClassVar

import numpy as np

from slfm_mujoco.control.reference import Constraints, Reference
from slfm_mujoco.errors import ParameterError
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
            raise ParameterError(f"search bound of {self.name}: low must be < high, got "
                                 f"low = {self.low:g}, high = {self.high:g}")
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
    search_space: ClassVar[tuple[SearchDim, ...]] = ()

    def __init__(self, task: Task, table: dict[str, Any] | None = None,
                 **options: Any) -> None:
        self.task = task
        # An order given as "plant" is the Caputo order of the plant the controller runs on.
        table = {k: task.plant_order if v == PLANT_ORDER_WORD else v
                 for k, v in (table or {}).items()}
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
