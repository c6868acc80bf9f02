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
from slfm_mujoco.control.output import OutputTracker, check_output_gains, output_state
from slfm_mujoco.control.search import SearchDim
from slfm_mujoco.fractional.caputo import CaputoStepper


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


class OutputDscController(OutputTracker):
    """DSC on y with a first-order filter; shapes x (4,), states (2,); one sample."""

    name = "dsc_y"
    gains_type = OutputDscGains
    n_states = 2
    search_space = (  # the ranges of the tuning grid of BEAM.md §12 (beam_baselines.py)
        SearchDim("c[1]", 3.0, 20.0, log=True),
        SearchDim("c[2]", 20.0, 80.0, log=True),
        SearchDim("filter_tau", 1 / 150, 1 / 60, log=True),
        SearchDim("kappa", 0.0, 80.0),
    )

    def state_orders(self) -> np.ndarray:
        """Orders of (x_{2,d}, r_2): 1 (integer DSC)."""
        return np.ones(self.n_states)

    def evaluate(self, t: float, x: np.ndarray, state: np.ndarray, du: float = 0.0):
        """(u [N·m], d/dt of (x_{2,d}, r_2), signals) at (t, x, state); pure, x (4,)."""
        g = self.gains
        y, yd = output_state(x, g.lam)
        y_r, dy_r, x3_ref, x4_ref = self._lookup(t)
        x2d, r2 = state
        s1 = y - y_r
        z1 = -g.c[0] * s1 + dy_r + g.kappa * (x[2] - x3_ref)
        dx2d = (z1 - x2d) / g.filter_tau
        s2 = yd - x2d - r2
        u = (-g.c[1] * s2 + dx2d - self.drift(x)) / self.b_y
        deriv = np.array([dx2d, -g.c[1] * r2 + self.b_y * du])
        signals = {
            "S": np.array([s1, s2, x[2] - x3_ref, x[3] - x4_ref]),
            "x_d": np.array([y_r, x2d]),
            "z": np.array([z1, u]),
            "r2": np.array([r2]),
        }
        return float(u), deriv, signals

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
        state = np.zeros(2)
        state[0] = self.evaluate(t0, np.asarray(x0, dtype=float), state)[2]["z"][0]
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
