"""A user's controller through the public API only (the README's 'Adding a controller')."""

import dataclasses

import numpy as np

from slfm_mujoco import Controller


@dataclasses.dataclass(frozen=True)
class PdGains:
    kp: float = 5.0  # [N·m/rad]
    kd: float = 1.0  # [N·m·s/rad]


class PdController(Controller):
    """u = kp (y_d − θ) + kd (ẏ_d − θ̇) on the hub angle θ = x1 − x3 (collocated)."""

    name = "pd"
    gains_type = PdGains

    def reset(self, t0: float, x0: np.ndarray) -> None:
        self.signals = {}

    def update(self, t: float, x: np.ndarray) -> float:
        yd, yd_dot = (float(self.task.reference.value(t, k)) for k in (0, 1))
        self.signals = {"S": np.array([x[0] - yd])}
        return self.gains.kp * (yd - x[0] + x[2]) + self.gains.kd * (yd_dot - x[1] + x[3])
