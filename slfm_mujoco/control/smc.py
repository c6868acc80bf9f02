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
from slfm_mujoco.control.kernel import SMC, KernelController, kernel_rows
from slfm_mujoco.control.layout import Layout
from slfm_mujoco.control.search import SearchDim
from slfm_mujoco.jit import njit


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


PARAMS = Layout(
    ("g2", 1), ("omega1", 1), ("omega3", 1), ("omega4", 1), ("pole", 1), ("k", 1), ("boundary", 1)
)
"""The kernel's per-sample parameters p: g2 = K_s/J_l, ω1, ω3, ω4, λ, k, φ."""
P_G2, P_OMEGA1, P_OMEGA3, P_OMEGA4, P_POLE, P_K, P_BOUNDARY = PARAMS.offset(
    "g2", "omega1", "omega3", "omega4", "pole", "k", "boundary"
)
SIGNAL = Layout(("S", 1), ("s", 1))
"""The kernel's signals sig: e = x1 − y_d, s."""
SIGNALS = SIGNAL.signals()
SIG_E, SIG_S = SIGNAL.offset("S", "s")


@njit
def evaluate_kernel(t: float, x, y, p, ref, du: float, deriv, sig) -> float:
    """The torque u of one sample from the sliding variable s (module docstring).

    x (4,), p (:data:`PARAMS`), ref (y_d, ..., y_d⁗) at t; y, deriv and du unused (no
    internal state); writes sig (:data:`SIGNAL`).
    """
    g2, lam = p[P_G2], p[P_POLE]
    e0, e1 = x[0] - ref[0], x[1] - ref[1]
    e2, e3 = -g2 * x[2] - ref[2], -g2 * x[3] - ref[3]
    s = lam**3.0 * e0 + 3 * lam**2.0 * e1 + 3 * lam * e2 + e3
    f4 = p[P_OMEGA1] * (x[1] - x[3]) - p[P_OMEGA4] * x[2]
    sat = min(max(s / p[P_BOUNDARY], -1.0), 1.0)
    sig[SIG_E], sig[SIG_S] = e0, s
    return (
        ref[4] + g2 * f4 - (lam**3.0 * e1 + 3 * lam**2.0 * e2 + 3 * lam * e3) - p[P_K] * sat
    ) / (g2 * p[P_OMEGA3])


@njit
def update_rows(t: float, x, y, p, ref, du, deriv, sig, u) -> None:
    """:func:`evaluate_kernel` for B samples (leading axis B on every array)."""
    for b in range(x.shape[0]):
        u[b] = evaluate_kernel(t, x[b], y[b], p[b], ref[b], du[b], deriv[b], sig[b])


class SmcController(KernelController):
    """Tracking SMC with a boundary layer; memoryless. Shapes as for the proposed design."""

    name = "smc"
    kernel_code = SMC
    kernel_signals = SIGNALS
    gains_type = SmcGains
    search_space = (  # around the tuned λ = 20, k = 2·10⁴, φ = 200 (DESIGN.md §5)
        SearchDim("pole", 5.0, 60.0, log=True),
        SearchDim("k", 1e3, 1e5, log=True),
        SearchDim("boundary", 10.0, 2000.0, log=True),
    )
    batched = ("params",)

    def __init__(self, task, table=None, **options) -> None:
        super().__init__(task, table, **options)
        p, g = task.plant, self.gains
        self.params = PARAMS.pack(
            g2=p.link_gain,
            omega1=p.omega1,
            omega3=p.omega3,
            omega4=p.omega4,
            pole=g.pole,
            k=g.k,
            boundary=g.boundary,
        )
        """The kernel's parameters (:data:`PARAMS`); (B, k) when stacked."""

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Tabulate y_d and its first four derivatives on the control grid."""
        self._tabulate(t0, lambda task, t: [task.reference.value(t, k) for k in range(5)])
        self.signals = {}

    def update(self, t: float, x: np.ndarray) -> np.ndarray | float:
        """U from the sliding variable s(t) (:func:`evaluate_kernel`)."""
        u, self.signals = kernel_rows(update_rows, self, t, x, SIGNALS)
        return u if self.tasks is not None else float(u[0])
