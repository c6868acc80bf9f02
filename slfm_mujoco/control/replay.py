"""A controller that replays a given torque signal: open-loop runs through the one loop."""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import numpy as np

from slfm_mujoco.control.base import Controller, StackedController, Task
from slfm_mujoco.errors import SlfmError


class ReplayController(Controller):
    """u(t_k) = ``u[k]`` at the k-th update, whatever the measured state.

    Open-loop runs (:mod:`slfm_mujoco.sim.open_loop`) and ``slfm validate`` drive their
    plants with it through :func:`slfm_mujoco.sim.closed_loop.run_loop`, so the reset,
    torque, disturbance, step and monitoring are written once.

    Args:
        u: Torque of each update [N·m], (n,), finite; (B, n) when stacked.
    """

    name = "open-loop"
    gains_type = type(None)

    def __init__(self, u: np.ndarray) -> None:
        self.u = np.asarray(u, dtype=float)
        if self.u.ndim != 1 or not np.all(np.isfinite(self.u)):
            raise SlfmError(
                f"replayed torque must be a finite 1-D signal, got shape {self.u.shape}"
            )
        self.gains = None
        self.signals: dict[str, np.ndarray] = {}
        self._k = 0

    def batch_key(self) -> tuple:
        """Replayed signals of one batch have one length."""
        return (self.u.shape[-1],)

    @classmethod
    def stack(cls, controllers: Sequence[Controller]) -> StackedController:
        """The B signals side by side, u (B, n)."""
        replays = [c for c in controllers if isinstance(c, ReplayController)]
        if len(replays) != len(controllers) or len({c.batch_key() for c in replays}) != 1:
            raise SlfmError("replayed signals of one batch must have one length")
        out = cls(replays[0].u)
        out.u = np.stack([c.u for c in replays])
        # A replayed signal needs no task; one entry per sample marks it stacked.
        out.tasks = cast(tuple[Task, ...], (None,) * len(replays))
        return cast(StackedController, out)

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Start the signal again from u[0]."""
        self._k = 0

    def update(self, t: float, x: np.ndarray) -> np.ndarray | float:
        """The next sample of the signal ((B,) when stacked)."""
        u = self.u[..., self._k]
        self._k += 1
        return u.copy() if self.tasks is not None else float(u)
