"""Dynamic surface control (DSC) on the redefined output y = θ + λ x3 (BEAM.md §11-12).

The baseline of :mod:`slfm_mujoco.control.dsc` (Swaroop, Hedrick, Yip and Gerdes, IEEE TAC
45(10), 2000) on the two-step chain of :mod:`slfm_mujoco.control.output`, with the same
output, the same lumped-model reference and the same damping injection on the deflection as
the proposed design on y, and no barrier, adaptation or fractional operator, so that the
comparison isolates what those add::

    S_1 = y − y_r,   z_1 = −c_1 S_1 + ẏ_r + κ (x3 − x3_ref)
    τ ẋ_{2,d} + x_{2,d} = z_1                               (the first-order filter)
    S_2 = ẏ − x_{2,d} − r_2,   u = (−c_2 S_2 + ẋ_{2,d} − f(x)) / b

with ÿ = f(x) + b u on the lumped model (eq. 8), f = −g2 x3 − (1 − λ) f4(x),
b = (1 − λ) ω3, and y_r = y_d + (1 − λ) ÿ_d/g2, x3_ref = −ÿ_d/g2
(:func:`~slfm_mujoco.control.output.output_references`). On a saturating rig the last
surface carries the saturation compensation of the four-step DSC (Farrell et al., IEEE TAC
54(6), 2009): ṙ_2 = −c_2 r_2 + b (u_a − u_asked). The filter starts at z_1(0).

Notation: ``c`` (c_1, c_2) [1/s], ``filter_tau`` τ [s], ``lam`` λ, ``kappa`` κ [1/s];
states (x_{2,d}, r_2), integer order.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from slfm_mujoco.checks import check_positive
from slfm_mujoco.control.base import positive_vector
from slfm_mujoco.control.kernel import DSC_Y, kernel_rows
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
class OutputDscGains:
    """Gains of DSC on y (module docstring); the shipped ones are in ``table1-beam``."""

    c: tuple[float, float] = (3.0, 30.0)
    """c_1, c_2 > 0 [1/s]."""
    filter_tau: float = 1 / 150
    """τ > 0, time constant of the filter of x_{2,d} [s] (1/β_1 of the proposed design)."""
    lam: float = 0.6
    """λ of y = θ + λ x3, in [0, 1) (BEAM.md §11)."""
    kappa: float = 12.0
    """κ ≥ 0, deflection damping κ (x3 − x3_ref) in z_1 [1/s]."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "c", positive_vector("dsc_y.c", self.c, 2))
        object.__setattr__(self, "filter_tau", check_positive("dsc_y.filter_tau", self.filter_tau))
        check_output_gains("dsc_y", self.lam, self.kappa)


PARAMS = Layout(*MODEL.fields, ("c", 2), ("tau", 1))
"""The kernel's per-sample parameters p: y's model (:data:`~slfm_mujoco.control.output.MODEL`),
c_1, c_2, τ."""
P_C, P_TAU = PARAMS.offset("c", "tau")
STATE = Layout(("x2d", 1), ("r2", 1))
"""The states y: the filter's output x_{2,d} and r_2."""
Y_X2D, Y_R2 = STATE.offset("x2d", "r2")
SIGNAL = Layout(("S", 4), ("x_d", 2), ("z", 2), ("r2", 1))
"""The kernel's signals sig: (S_1, S_2, x3 − x3_ref, x4 − x4_ref), (y_r, x_{2,d}), (z_1, u), r_2."""
SIGNALS = SIGNAL.signals()
SIG_S, SIG_XD, SIG_Z, SIG_R2 = SIGNAL.offset("S", "x_d", "z", "r2")


@njit
def evaluate_kernel(t: float, x, y, p, ref, du: float, deriv, sig) -> float:
    """The torque u of one sample, d/dt of (x_{2,d}, r_2), the signals (module docstring).

    x (4,), y (:data:`STATE`), p (:data:`PARAMS`), ref (y_r, ẏ_r, x3_ref, x4_ref) at t,
    du = u_a − u_asked [N·m]; writes deriv (2,) and sig (:data:`SIGNAL`).
    """
    out, rate, drift, b = output_terms(x, p)
    x2d, r2 = y[Y_X2D], y[Y_R2]
    s1 = out - ref[0]
    z1 = -p[P_C] * s1 + ref[1] + p[P_KAPPA] * (x[2] - ref[2])
    dx2d = (z1 - x2d) / p[P_TAU]
    s2 = rate - x2d - r2
    u = (-p[P_C + 1] * s2 + dx2d - drift) / b
    deriv[Y_X2D], deriv[Y_R2] = dx2d, -p[P_C + 1] * r2 + b * du
    sig[SIG_S], sig[SIG_S + 1] = s1, s2
    sig[SIG_S + 2], sig[SIG_S + 3] = x[2] - ref[2], x[3] - ref[3]
    sig[SIG_XD], sig[SIG_XD + 1], sig[SIG_Z], sig[SIG_Z + 1] = ref[0], x2d, z1, u
    sig[SIG_R2] = r2
    return u


@njit
def update_rows(t: float, x, y, p, ref, du, deriv, sig, u) -> None:
    """:func:`evaluate_kernel` for B samples (leading axis B on every array)."""
    for b in range(x.shape[0]):
        u[b] = evaluate_kernel(t, x[b], y[b], p[b], ref[b], du[b], deriv[b], sig[b])


class OutputDscController(OutputTracker):
    """DSC on y with a first-order filter; shapes x (4,), states (2,); one sample."""

    name = "dsc_y"
    kernel_code = DSC_Y
    kernel_signals = SIGNALS
    gains_type = OutputDscGains
    n_states = STATE.size
    search_space = (  # the ranges of the tuning grid of BEAM.md §12 (beam_baselines.py)
        SearchDim("c[1]", 3.0, 20.0, log=True),
        SearchDim("c[2]", 20.0, 80.0, log=True),
        SearchDim("filter_tau", 1 / 150, 1 / 60, log=True),
        SearchDim("kappa", 0.0, 80.0),
    )

    def __init__(self, task, table=None, **options) -> None:
        super().__init__(task, table, **options)
        self.params = PARAMS.pack(**self.model, c=self.gains.c, tau=self.gains.filter_tau)
        """The kernel's parameters (:data:`PARAMS`)."""

    def state_orders(self) -> np.ndarray:
        """Orders of (x_{2,d}, r_2): 1 (integer DSC)."""
        return np.ones(self.n_states)

    def evaluate(self, t: float, x: np.ndarray, state: np.ndarray, du: float = 0.0):
        """(u [N·m], d/dt of (x_{2,d}, r_2), signals) at (t, x, state); pure, x (4,)."""
        u, deriv, signals = kernel_rows(update_rows, self, t, x, SIGNALS, state, du)
        return float(u[0]), deriv[0], signals

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Tabulate (y_r, ẏ_r, x3_ref, x4_ref); x_{2,d}(0) = z_1(0), r_2(0) = 0."""
        self._tabulate(
            t0,
            lambda task, t: [
                self.y_r.value(t),
                self.y_r.value(t, 1),
                self.x3_ref.value(t),
                self.x3_ref.value(t, 1),
            ],
        )
        state = np.zeros(self.n_states)
        state[Y_X2D] = self.evaluate(t0, np.asarray(x0, dtype=float), state)[2]["z"][0]
        from slfm_mujoco.fractional.caputo import CaputoStepper

        self.stepper = CaputoStepper(None, t0, state, 1.0, self.task.control_period, method="full")
        self.signals = {}
        self._du = 0.0

    def update(self, t: float, x: np.ndarray) -> np.ndarray | float:
        """U(t) from x(t); the filter and r_2 advance one control period."""
        u, deriv, self.signals = self.evaluate(
            t, np.asarray(x, dtype=float), self._states(), self._du
        )
        self._du = 0.0
        return self._advance(np.asarray(u), deriv)

    def applied(self, u_applied, u_asked) -> None:
        """Keep u_a − u_asked for r_2's next step."""
        self._du = float(u_applied) - float(u_asked)
