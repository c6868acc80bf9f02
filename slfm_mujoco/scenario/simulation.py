"""The ``[simulation]`` table: a run's two clocks, its numerics and its resource budgets.

:class:`Simulation` holds the physics step and the control period (an integer ratio,
checked), the run length, the MuJoCo integrator and the fractional stepping; a run whose
arrays or physics steps exceed ``memory_budget_gib`` / ``step_budget`` is refused with the
size it needs and the ``--set`` that raises the budget (:func:`check_budget`).
"""

from __future__ import annotations

import dataclasses
import math

from slfm_mujoco.errors import ParameterError
from slfm_mujoco.plant.params import INTEGRATOR_NAMES
from slfm_mujoco.schema import Field, fmt

SETTLE_TIME = 2.0
"""Default start of the settled window of the ``*_after_settle`` metrics [s]
(``simulation.settle``, ``--settle``)."""

BYTES_PER_SAMPLE = 8 * 64
"""Memory of one control sample of a run [B]: the trace arrays (t, x, u, y_d, k_c, qpos and
about 40 controller signals, float64) with room for the copies metrics and saving make."""


@dataclasses.dataclass(frozen=True)
class Simulation:
    """Clocks, numerics and resource budget of a run."""

    t_end: float = 20.0
    """Run length [s]."""
    dt: float = 1e-4
    """Physics step [s]."""
    control_period: float = 1e-3
    """Controller update period [s]; an integer multiple of ``dt`` (zero-order hold)."""
    integrator: str = "rk4"
    """MuJoCo integrator."""
    method: str = "fast"
    """Fractional stepping: ``fast`` (compressed memory) or ``full``."""
    memory_budget_gib: float = 4.0
    """Largest memory the run's arrays may need [GiB]; a longer run is refused."""
    step_budget: int = 100_000_000
    """Largest number of physics steps (t_end/dt) of a run; a longer run is refused."""
    settle: float | None = None
    """Start of the settled window of the ``*_after_settle`` metrics [s]; None: 2 s, or
    half the run when the run is 4 s or shorter (so the window always holds samples)."""

    def __post_init__(self) -> None:
        for name, field in SIMULATION_FIELDS.items():
            if getattr(self, name) is None and field.default is None:
                continue  # optional (settle)
            object.__setattr__(self, name, field.check(f"simulation.{name}", getattr(self, name)))
        ratio = self.control_period / self.dt
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ParameterError(
                f"simulation.control_period ({fmt(self.control_period)} s) must be an integer "
                f"multiple of simulation.dt ({fmt(self.dt)} s)"
            )
        if self.t_end < self.control_period * (1 - 1e-9):
            raise ParameterError(
                f"simulation.t_end = {fmt(self.t_end)} s is shorter than one "
                f"control period ({fmt(self.control_period)} s)"
            )
        check_budget(
            self.t_end,
            self.dt,
            self.control_period,
            self.method,
            self.memory_budget_gib,
            self.step_budget,
        )
        last = (self.n_control - 1) * self.control_period
        if self.settle is not None and not 0 <= self.settle <= last:
            raise ParameterError(
                f"simulation.settle (--settle) must be in [0, {last:g}] s "
                f"to leave samples in a {fmt(self.t_end)} s run, got "
                f"{fmt(self.settle)}"
            )

    @property
    def settle_time(self) -> float:
        """The settled window's start [s]: ``settle``, or its default."""
        if self.settle is not None:
            return float(self.settle)
        return SETTLE_TIME if self.t_end > 2 * SETTLE_TIME else 0.5 * self.t_end

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return int(round(self.control_period / self.dt))

    @property
    def n_control(self) -> int:
        """Number of control updates in the run."""
        return int(math.floor(self.t_end / self.control_period + 1e-9))


def run_memory_bytes(t_end: float, dt: float, control_period: float, method: str) -> float:
    """Estimated memory of a run's arrays [B].

    :data:`BYTES_PER_SAMPLE` per control update, and for ``method = "full"`` the whole
    fractional history (controller: about 40 states per update; fractional plant: 4 states
    per physics step; values and weights).
    """
    n_control, n_physics = t_end / control_period, t_end / dt
    full = 8.0 * 2 * (40 * n_control + 4 * n_physics) if method == "full" else 0.0
    return BYTES_PER_SAMPLE * n_control + full


def check_budget(
    t_end: float,
    dt: float,
    control_period: float,
    method: str,
    memory_budget_gib: float,
    step_budget: int,
) -> None:
    """Refuse a run over its memory or step budget, saying what it needs and how to raise it."""
    need = run_memory_bytes(t_end, dt, control_period, method) / 2**30
    if need > memory_budget_gib:
        finite = math.isfinite(need)
        raise ParameterError(
            f"a run of t_end = {fmt(t_end)} s at control_period = {fmt(control_period)} s "
            f"needs {f'about {need:.3g} GiB' if finite else 'unbounded memory'} for its "
            f"arrays, over simulation.memory_budget_gib = {memory_budget_gib:g}; shorten the "
            f"run"
            + (
                f" or raise the budget (--set simulation.memory_budget_gib={_round_up(need)})"
                if finite
                else ""
            )
        )
    steps = t_end / dt
    if steps > step_budget:
        raise ParameterError(
            f"simulation.t_end / simulation.dt = {fmt(t_end)} / {fmt(dt)} = {steps:.3g} "
            f"physics steps, over simulation.step_budget = {step_budget:g}; shorten the run, "
            f"lengthen dt"
            + (
                f", or raise the budget (--set simulation.step_budget={_round_up(steps)})"
                if math.isfinite(steps)
                else ""
            )
        )


def _round_up(x: float) -> str:
    """A round number above x, for a suggested budget."""
    return f"{float(f'{x * 1.1:.2g}'):g}"


SIMULATION_FIELDS: dict[str, Field] = {
    "t_end": Field(float, 20.0, range=(0.0, math.inf), bounds="()", doc="run length [s]"),
    "dt": Field(float, 1e-4, range=(0.0, 0.1), bounds="(]", doc="physics step [s]"),
    "control_period": Field(
        float,
        1e-3,
        range=(0.0, 1.0),
        bounds="(]",
        doc="controller update period [s], a multiple of dt",
    ),
    "integrator": Field(str, "rk4", choices=INTEGRATOR_NAMES, doc="MuJoCo integrator"),
    "method": Field(str, "fast", choices=("fast", "full"), doc="fractional stepping"),
    "memory_budget_gib": Field(
        float, 4.0, range=(0.0, 1e6), bounds="(]", doc="largest memory of a run's arrays [GiB]"
    ),
    "step_budget": Field(
        int, 100_000_000, range=(1, 1e15), doc="largest number of physics steps of a run"
    ),
    "settle": Field(
        float,
        None,
        range=(0.0, math.inf),
        doc="start of the settled window of the after-settling metrics [s]",
    ),
}
"""``[simulation]``. dt ≤ 0.1 s and control_period ≤ 1 s: the link's first mode is about
27 rad/s (Table 1), so slower clocks cannot resolve the plant they control."""
