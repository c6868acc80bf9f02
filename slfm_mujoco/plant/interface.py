"""The plant interface every plant of the closed loop offers (dm_control's ``Physics`` habit).

:class:`Plant` declares what ``sim.closed_loop`` and ``sim.engine`` call; the MuJoCo plant,
the reduced models and the beam implement it, and so must a plug-in plant
(``register_plant``). ``tests/sim/test_compiled.py`` checks every registered kind against it.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Plant(Protocol):
    """One plant: reset, hold an actuator input, step, and read the state."""

    @property
    def timestep(self) -> float:
        """Physics step [s]."""

    @property
    def time(self) -> float:
        """Simulation time [s]."""

    @property
    def x(self) -> np.ndarray:
        """True state in paper coordinates (x1, x2, x3, x4) [rad, rad/s], a copy (eq. 8)."""

    @property
    def qpos(self) -> np.ndarray:
        """Joint positions for replaying the motion (MuJoCo's qpos, or (θ, α))."""

    def reset(self, x0: np.ndarray) -> None:
        """Back to the paper-coordinate state x0 at t = 0, no input, no disturbance."""

    def set_torque(self, u: float) -> None:
        """Hold the actuator input u: a torque [N·m] (a voltage [V] for a DC motor)."""

    def applied_torque(self) -> float:
        """The torque the actuator applies now [N·m] (after limits and back-EMF)."""

    def set_disturbance(self, d: np.ndarray) -> None:
        """Hold the disturbance d = (d1, d2, d3, d4) of eq. 9."""

    def step(self, n: int = 1) -> None:
        """Advance n physics steps with the held input and disturbance."""

    def warnings(self) -> int:
        """Solver warnings raised so far."""


@runtime_checkable
class BatchPlant(Protocol):
    """B plants stepped together: the same calls as :class:`Plant`, one row per sample."""

    @property
    def batch(self) -> int:
        """Number of samples B."""

    @property
    def timestep(self) -> float:
        """Physics step [s], the same for every sample."""

    @property
    def time(self) -> float:
        """Simulation time [s]."""

    @property
    def x(self) -> np.ndarray:
        """True states in paper coordinates [rad, rad/s], (B, 4), a copy."""

    @property
    def qpos(self) -> np.ndarray:
        """Joint positions, (B, nq)."""

    def reset(self, x0: np.ndarray) -> None:
        """Sample b back to x0[b] (B, 4) at t = 0, no input, no disturbance."""

    def set_torque(self, u: np.ndarray) -> None:
        """Hold the actuator input u[b] on sample b, (B,) [N·m] (or [V])."""

    def applied_torque(self) -> np.ndarray:
        """The torque each actuator applies now [N·m], (B,)."""

    def set_disturbance(self, d: np.ndarray) -> None:
        """Hold the disturbance d (4,) of eq. 9 on every sample."""

    def step(self, n: int = 1) -> None:
        """Advance every sample n physics steps."""

    def warnings(self) -> int:
        """Solver warnings raised so far, all samples together."""
