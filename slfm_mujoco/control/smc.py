"""Sliding mode control (SMC) baseline.

The paper says only "S = c e". This is the textbook tracking SMC of Slotine and Li,
*Applied Nonlinear Control* (1991), §7.1-7.2, for the fourth-order chain y⁗ = g2 ω3 u − g2 f4
(eq. 8, g2 = K_s/J_l): with e = y − y_d,

    s = c·(e, ė, ë, e⃛) = λ³ e + 3λ² ė + 3λ ë + e⃛,   so s = 0 ⇔ (p + λ)³ e = 0,
    u = (y_d⁗ + g2 f4 − λ³ ė − 3λ² ë − 3λ e⃛ − k sat(s/φ)) / (g2 ω3),

where ė, ë, e⃛ come from the measured state through eq. 8 (ë = −g2 x3 − ÿ_d,
e⃛ = −g2 x4 − y⃛_d). The boundary layer φ replaces sign(s) against chattering. Same plant
knowledge as DSC and the corrected proposed design; no internal states.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from slfm_mujoco.checks import check_positive
from slfm_mujoco.control.base import Controller, SearchDim


@dataclasses.dataclass(frozen=True)
class SmcGains:
    """Gains of the SMC baseline."""

    pole: float = 20.0
    """λ > 0, triple pole of the sliding dynamics [1/s]."""
    k: float = 5.0
    """Reaching gain [rad/s⁴]."""
    boundary: float = 0.05
    """φ, boundary-layer width of s [rad/s³]."""

    def __post_init__(self) -> None:
        for name in ("pole", "k", "boundary"):
            object.__setattr__(self, name, check_positive(f"smc.{name}", getattr(self, name)))


class SmcController(Controller):
    """Tracking SMC with a boundary layer; memoryless. Shapes as for the proposed design."""

    name = "smc"
    gains_type = SmcGains
    search_space = (  # around the tuned λ = 20, k = 2·10⁴, φ = 200 (DESIGN.md §5)
        SearchDim("pole", 5.0, 60.0, log=True),
        SearchDim("k", 1e3, 1e5, log=True),
        SearchDim("boundary", 10.0, 2000.0, log=True),
    )
    batched = ("_g2", "_omega1", "_omega3", "_omega4", "_pole", "_k", "_boundary")

    def __init__(self, task, table=None, **options) -> None:
        super().__init__(task, table, **options)
        p, g = task.plant, self.gains
        self._g2, self._omega1, self._omega3, self._omega4 = (p.link_gain, p.omega1, p.omega3,
                                                              p.omega4)
        self._pole, self._k, self._boundary = g.pole, g.k, g.boundary

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Tabulate y_d and its first four derivatives on the control grid."""
        self._tabulate(t0, lambda task, t: [task.reference.value(t, k) for k in range(5)])
        self.signals = {}

    def update(self, t: float, x: np.ndarray) -> np.ndarray | float:
        """U from the sliding variable s(t)."""
        yd = self._lookup(t)  # (..., 5)
        x = np.asarray(x, dtype=float)
        g2, lam = self._g2, self._pole  # scalars, or (B, 1) when stacked
        e = np.concatenate((x[..., 0:2] - yd[..., 0:2], -g2 * x[..., 2:4] - yd[..., 2:4]),
                           axis=-1)
        e0, e1, e2, e3 = (e[..., i : i + 1] for i in range(4))
        s = lam**3 * e0 + 3 * lam**2 * e1 + 3 * lam * e2 + e3
        f4 = self._omega1 * (x[..., 1:2] - x[..., 3:4]) - self._omega4 * x[..., 2:3]
        u = (yd[..., 4:5] + g2 * f4 - (lam**3 * e1 + 3 * lam**2 * e2 + 3 * lam * e3)
             - self._k * np.clip(s / self._boundary, -1.0, 1.0)) / (g2 * self._omega3)
        self.signals = {"S": e0, "s": s}
        return u[..., 0] if self.tasks is not None else float(u[0])
