"""Sliding mode control (SMC) on the redefined output y = θ + λ x3 (BEAM.md §11-12).

The tracking SMC of :mod:`slfm_mujoco.control.smc` (Slotine and Li, *Applied Nonlinear
Control*, 1991, §7.1-7.2) for the relative-degree-2 output y of the lumped model (eq. 8),
ÿ = f(x) + b u, f = −g2 x3 − (1 − λ) f4(x), b = (1 − λ) ω3, with the same reference
(y_r, x3_ref of :func:`~slfm_mujoco.control.output.output_references`) and the same damping
injection on the deflection as the proposed design on y, here inside the surface::

    e = y − y_r,   s = ė + λ_s e − κ (x3 − x3_ref)
    u = (ÿ_r − f(x) − λ_s ė + κ (x4 − x4_ref) − k sat(s/φ)) / b,

so that ṡ = −k sat(s/φ) on the model, and s = 0 is ė = −λ_s e + κ (x3 − x3_ref), the
virtual control z_1 of the proposed design with c_1 = λ_s. ė uses the measured ẏ. The
boundary layer φ replaces sign(s) against chattering. Memoryless.

Notation: ``pole`` λ_s [1/s], ``k`` [rad/s²], ``boundary`` φ [rad/s], ``lam`` λ, ``kappa``
κ [1/s].
"""

from __future__ import annotations

import dataclasses

import numpy as np

from slfm_mujoco.checks import check_positive
from slfm_mujoco.control.output import OutputTracker, check_output_gains, output_state
from slfm_mujoco.control.search import SearchDim


@dataclasses.dataclass(frozen=True)
class OutputSmcGains:
    """Gains of SMC on y (module docstring); the shipped ones are in ``table1-beam``."""

    pole: float = 3.0
    """λ_s > 0, pole of the sliding dynamics ė = −λ_s e [1/s]."""
    k: float = 30.0
    """Reaching gain [rad/s²]."""
    boundary: float = 1.0
    """φ > 0, boundary-layer width of s [rad/s]; k/φ [1/s] is the reaching rate inside."""
    lam: float = 0.6
    """λ of y = θ + λ x3, in [0, 1) (BEAM.md §11)."""
    kappa: float = 12.0
    """κ ≥ 0, deflection damping in the surface [1/s]."""

    def __post_init__(self) -> None:
        for name in ("pole", "k", "boundary"):
            object.__setattr__(self, name, check_positive(f"smc_y.{name}", getattr(self, name)))
        check_output_gains("smc_y", self.lam, self.kappa)


class OutputSmcController(OutputTracker):
    """SMC on y with a boundary layer; x (4,), no internal states; one sample."""

    name = "smc_y"
    gains_type = OutputSmcGains
    n_states = 0
    search_space = (  # the ranges of the tuning grid of BEAM.md §12: k = (k/φ) φ
        SearchDim("pole", 3.0, 20.0, log=True),
        SearchDim("k", 6.0, 80.0, log=True),
        SearchDim("boundary", 0.3, 1.0, log=True),
        SearchDim("kappa", 0.0, 80.0),
    )

    def state_orders(self) -> np.ndarray:
        """No states: an empty (0,) array."""
        return np.ones(0)

    def evaluate(self, t: float, x: np.ndarray, state=None, du: float = 0.0):
        """(u [N·m], empty derivative, signals) at (t, x); pure, x (4,)."""
        g = self.gains
        y, yd = output_state(x, g.lam)
        y_r, dy_r, ddy_r, x3_ref, x4_ref = self._lookup(t)
        e, de = y - y_r, yd - dy_r
        s = de + g.pole * e - g.kappa * (x[2] - x3_ref)
        f = self.drift(x)
        sat = min(max(s / g.boundary, -1.0), 1.0)
        u = (ddy_r - f - g.pole * de + g.kappa * (x[3] - x4_ref) - g.k * sat) / self.b_y
        signals = {"S": np.array([e, de, x[2] - x3_ref, x[3] - x4_ref]), "s": np.array([s])}
        return float(u), np.zeros(0), signals

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Tabulate (y_r, ẏ_r, ÿ_r, x3_ref, x4_ref) on the control grid."""
        self._tabulate(
            t0,
            lambda task, t: [
                self.y_r.value(t),
                self.y_r.value(t, 1),
                self.y_r.value(t, 2),
                self.x3_ref.value(t),
                self.x3_ref.value(t, 1),
            ],
        )
        self.signals = {}

    def update(self, t: float, x: np.ndarray) -> float:
        """U(t) from x(t) (:meth:`evaluate`)."""
        u, _, self.signals = self.evaluate(t, np.asarray(x, dtype=float))
        return u if np.isfinite(u) else float("nan")
