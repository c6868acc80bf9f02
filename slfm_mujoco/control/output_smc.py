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
from slfm_mujoco.control.kernel import SMC_Y, kernel_rows
from slfm_mujoco.control.layout import Layout
from slfm_mujoco.control.output import (
    MODEL,
    P_KAPPA,
    OutputTracker,
    check_output_gains,
    output_terms,
)
from slfm_mujoco.control.search import SearchDim
from slfm_mujoco.jit import njit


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


PARAMS = Layout(*MODEL.fields, ("pole", 1), ("k", 1), ("boundary", 1))
"""The kernel's per-sample parameters p: y's model (:data:`~slfm_mujoco.control.output.MODEL`),
λ_s, k, φ."""
P_POLE, P_K, P_BOUNDARY = PARAMS.offset("pole", "k", "boundary")
SIGNAL = Layout(("S", 4), ("s", 1))
"""The kernel's signals sig: (e, ė, x3 − x3_ref, x4 − x4_ref), s."""
SIGNALS = SIGNAL.signals()
SIG_E, SIG_S = SIGNAL.offset("S", "s")


@njit
def evaluate_kernel(t: float, x, y, p, ref, du: float, deriv, sig) -> float:
    """The torque u of one sample from the sliding variable s (module docstring).

    x (4,), p (:data:`PARAMS`), ref (y_r, ẏ_r, ÿ_r, x3_ref, x4_ref) at t; y, deriv and du
    unused (no internal state); writes sig (:data:`SIGNAL`).
    """
    out, rate, drift, b = output_terms(x, p)
    pole, kappa = p[P_POLE], p[P_KAPPA]
    e, de = out - ref[0], rate - ref[1]
    s = de + pole * e - kappa * (x[2] - ref[3])
    sat = min(max(s / p[P_BOUNDARY], -1.0), 1.0)
    sig[SIG_E], sig[SIG_E + 1] = e, de
    sig[SIG_E + 2], sig[SIG_E + 3], sig[SIG_S] = x[2] - ref[3], x[3] - ref[4], s
    return (ref[2] - drift - pole * de + kappa * (x[3] - ref[4]) - p[P_K] * sat) / b


@njit
def update_rows(t: float, x, y, p, ref, du, deriv, sig, u) -> None:
    """:func:`evaluate_kernel` for B samples (leading axis B on every array)."""
    for b in range(x.shape[0]):
        u[b] = evaluate_kernel(t, x[b], y[b], p[b], ref[b], du[b], deriv[b], sig[b])


class OutputSmcController(OutputTracker):
    """SMC on y with a boundary layer; x (4,), no internal states; one sample."""

    name = "smc_y"
    kernel_code = SMC_Y
    kernel_signals = SIGNALS
    gains_type = OutputSmcGains
    n_states = 0
    search_space = (  # the ranges of the tuning grid of BEAM.md §12: k = (k/φ) φ
        SearchDim("pole", 3.0, 20.0, log=True),
        SearchDim("k", 6.0, 80.0, log=True),
        SearchDim("boundary", 0.3, 1.0, log=True),
        SearchDim("kappa", 0.0, 80.0),
    )

    def __init__(self, task, table=None, **options) -> None:
        super().__init__(task, table, **options)
        g = self.gains
        self.params = PARAMS.pack(**self.model, pole=g.pole, k=g.k, boundary=g.boundary)
        """The kernel's parameters (:data:`PARAMS`)."""

    def state_orders(self) -> np.ndarray:
        """No states: an empty (0,) array."""
        return np.ones(0)

    def evaluate(self, t: float, x: np.ndarray, state=None, du: float = 0.0):
        """(u [N·m], empty derivative, signals) at (t, x); pure, x (4,)."""
        u, signals = kernel_rows(update_rows, self, t, x, SIGNALS)
        return float(u[0]), np.zeros(0), signals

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
        """U(t) from x(t) (:func:`evaluate_kernel`)."""
        u, _, self.signals = self.evaluate(t, np.asarray(x, dtype=float))
        return u
