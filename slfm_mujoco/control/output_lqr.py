"""Linear-quadratic regulator (LQR) on the redefined output y = θ + λ x3 (BEAM.md §11-12).

The baseline of :mod:`slfm_mujoco.control.lqr`, the same discrete LQR of the lumped model
(eq. 8) about the flat reference trajectory, with its cost on the error of y instead of the
tip's. On the lumped model the reference state of y_r = y_d + (1 − λ) ÿ_d/g2,
x3_ref = −ÿ_d/g2 (:func:`~slfm_mujoco.control.output.output_references`) is the tip's,
x_ref = (y_d, ẏ_d, −ÿ_d/g2, −y⃛_d/g2), so the feedforward u_ff and the law
u = u_ff − K (x − x_ref) are those of :class:`~slfm_mujoco.control.lqr.LqrController`; only
Q changes. In the error coordinates of the output,

    ε = T (x − x_ref) = (y − y_r, ẏ − ẏ_r, x3 − x3_ref, x4 − x4_ref),
    T = [[1, 0, −(1 − λ), 0], [0, 1, 0, −(1 − λ)], [0, 0, 1, 0], [0, 0, 0, 1]],

the cost is Σ_k (ε_kᵀ Q_y ε_k + R ũ_k²), i.e. Q = Tᵀ Q_y T on x. Q_y = diag(``weights``)
follows Bryson's rule as the tip LQR's: by default 0.02 rad of y error, 1 rad/s, 0.045 rad
of deflection, 5 rad/s, 5 N·m. The deflection weight is LQR's damping injection.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from slfm_mujoco.checks import check_positive
from slfm_mujoco.control.base import positive_vector
from slfm_mujoco.control.kernel import LQR, kernel_rows
from slfm_mujoco.control.lqr import SIGNALS, LqrController, update_rows
from slfm_mujoco.control.output import check_output_gains
from slfm_mujoco.control.search import SearchDim


def output_transform(lam: float) -> np.ndarray:
    """T (4, 4) of ε = T (x − x_ref) (module docstring)."""
    t = np.eye(4)
    t[0, 2] = t[1, 3] = -(1 - lam)
    return t


@dataclasses.dataclass(frozen=True)
class OutputLqrGains:
    """Weights of LQR on y (module docstring); the shipped ones are in ``table1-beam``."""

    weights: tuple[float, float, float, float] = (2500.0, 1.0, 494.0, 0.04)
    """diag Q_y on (y − y_r, ẏ − ẏ_r, x3 − x3_ref, x4 − x4_ref) [1/rad², s²/rad², ...]."""
    torque_weight: float = 0.04
    """R on the feedback torque [1/(N·m)²]."""
    lam: float = 0.6
    """λ of y = θ + λ x3, in [0, 1) (BEAM.md §11)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "weights", positive_vector("lqr_y.weights", self.weights, 4))
        object.__setattr__(
            self, "torque_weight", check_positive("lqr_y.torque_weight", self.torque_weight)
        )
        check_output_gains("lqr_y", self.lam, 0.0)


class OutputLqrController(LqrController):
    """The tip LQR's law with Q = Tᵀ diag(weights) T (module docstring); memoryless."""

    name = "lqr_y"
    kernel_code = LQR  # the tip LQR's kernel, with its own K
    kernel_signals = SIGNALS
    gains_type = OutputLqrGains
    tracks = "redefined"
    n_states = 0
    search_space = (  # the ranges of the tuning grid of BEAM.md §12 (beam_baselines.py)
        SearchDim("weights[1]", 280.0, 2e5, log=True),
        SearchDim("weights[2]", 1.0, 100.0, log=True),
        SearchDim("weights[3]", 494e-4, 494e4, log=True),
        SearchDim("torque_weight", 0.004, 0.4, log=True),
    )

    def weights(self) -> tuple[np.ndarray, np.ndarray]:
        """(Q (4, 4), R (1, 1)) on x and the torque."""
        t = output_transform(self.gains.lam)
        return t.T @ np.diag(self.gains.weights) @ t, np.array([[self.gains.torque_weight]])

    def state_orders(self) -> np.ndarray:
        """No states: an empty (0,) array."""
        return np.ones(0)

    def evaluate(self, t: float, x: np.ndarray, state=None, du: float = 0.0):
        """(u [N·m], empty derivative, signals) at (t, x); x (4,)."""
        u, signals = kernel_rows(update_rows, self, t, np.asarray(x, dtype=float), SIGNALS)
        return float(u[0]), np.zeros(0), signals
