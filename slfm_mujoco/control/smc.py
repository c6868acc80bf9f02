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
    """Tracking SMC with a boundary layer; memoryless."""

    name = "smc"
    gains_type = SmcGains
    search_space = (  # around the tuned λ = 20, k = 2·10⁴, φ = 200 (DESIGN.md §5)
        SearchDim("pole", 5.0, 60.0, log=True),
        SearchDim("k", 1e3, 1e5, log=True),
        SearchDim("boundary", 10.0, 2000.0, log=True),
    )

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Nothing to initialize."""
        self.signals = {}

    def update(self, t: float, x: np.ndarray) -> float:
        """U from the sliding variable s(t)."""
        p, ref, g = self.task.plant, self.task.reference, self.gains
        g2, lam = p.link_gain, g.pole
        yd = [float(ref.value(t, k)) for k in range(5)]
        e = np.array([x[0] - yd[0], x[1] - yd[1], -g2 * x[2] - yd[2], -g2 * x[3] - yd[3]])
        c = np.array([lam**3, 3 * lam**2, 3 * lam, 1.0])
        s = float(c @ e)
        u = (yd[4] + g2 * p.f4(x) - c[:3] @ e[1:] - g.k * np.clip(s / g.boundary, -1.0, 1.0)) / (
            g2 * p.omega3)
        self.signals = {"S": np.array([e[0]]), "s": np.array([s])}
        return float(u)
