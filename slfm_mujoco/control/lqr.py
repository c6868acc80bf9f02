"""Linear-quadratic regulator (LQR) baseline with flatness feedforward.

The controller Quanser's own Rotary Flexible Link labs use: full-state feedback from the
linear model, on the state the rig estimates. Here, in the paper's coordinates (eq. 8),

    ẋ = A x + B u,  B = (0, 0, 0, −ω3)        (``plant.reduced.state_matrices``)

is discretized exactly with the torque held over the control period T (zero-order hold,
``zoh_matrices``), and K minimizes Σ_k (e_kᵀ Q e_k + R ũ_k²) for the discrete model:
K = (R + Γᵀ P Γ)⁻¹ Γᵀ P Φ with P from ``scipy.linalg.solve_discrete_are``.

The tip angle y = x1 is a flat output of the chain, so the reference y_d fixes the whole
state and torque it needs (g2 = K_s/J_l):

    x_ref = (y_d, ẏ_d, −ÿ_d/g2, −y⃛_d/g2),   u_ff = (f4(x_ref) + y⁗_d/g2)/ω3,
    u = u_ff − K (x − x_ref).

Q = diag(``state_weights``) and R = ``torque_weight`` follow Bryson's rule, 1/(largest
acceptable value)²: by default 0.02 rad of tracking error, 1 rad/s, 0.045 rad of tip
deflection, 5 rad/s, and 5 N·m of torque (the goals and the torque limit of ``table1-rig``).
Memoryless: the applied torque of ``applied`` is not needed (no integrator to wind up).
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from slfm_mujoco.checks import check_positive
from slfm_mujoco.control.base import positive_vector
from slfm_mujoco.control.kernel import LQR, KernelController, kernel_rows
from slfm_mujoco.control.layout import Layout
from slfm_mujoco.control.search import SearchDim
from slfm_mujoco.jit import njit
from slfm_mujoco.plant.reduced import zoh_matrices


@dataclasses.dataclass(frozen=True)
class LqrGains:
    """Weights of the LQR baseline."""

    state_weights: tuple[float, float, float, float] = (2500.0, 1.0, 494.0, 0.04)
    """diag Q on (x1 − y_d, x2 − ẏ_d, x3 − x3_ref, x4 − x4_ref) [1/rad², s²/rad², ...]."""
    torque_weight: float = 0.04
    """R on the feedback torque [1/(N·m)²]."""

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "state_weights", positive_vector("lqr.state_weights", self.state_weights, 4)
        )
        object.__setattr__(
            self, "torque_weight", check_positive("lqr.torque_weight", self.torque_weight)
        )


PARAMS = Layout(("K", 4), ("g2", 1), ("omega1", 1), ("omega3", 1), ("omega4", 1))
"""The kernel's per-sample parameters p: K, g2 = K_s/J_l, ω1, ω3, ω4."""
P_K, P_G2, P_OMEGA1, P_OMEGA3, P_OMEGA4 = PARAMS.offset("K", "g2", "omega1", "omega3", "omega4")
SIGNAL = Layout(("S", 1), ("x_ref", 4))
"""The kernel's signals sig: x1 − y_d, x_ref."""
SIGNALS = SIGNAL.signals()
SIG_E, SIG_XREF = SIGNAL.offset("S", "x_ref")


@njit
def evaluate_kernel(t: float, x, y, p, ref, du: float, deriv, sig) -> float:
    """U = u_ff − K (x − x_ref) of one sample (module docstring).

    x (4,), p (:data:`PARAMS`), ref (y_d, ..., y_d⁗) at t; y, deriv and du unused
    (memoryless); writes sig (:data:`SIGNAL`).
    """
    g2 = p[P_G2]
    x_ref = np.empty(4)
    x_ref[0], x_ref[1], x_ref[2], x_ref[3] = ref[0], ref[1], -ref[2] / g2, -ref[3] / g2
    f4 = p[P_OMEGA1] * (x_ref[1] - x_ref[3]) - p[P_OMEGA4] * x_ref[2]
    u_ff = (f4 + ref[4] / g2) / p[P_OMEGA3]
    feedback = 0.0
    for i in range(4):
        feedback += p[P_K + i] * (x[i] - x_ref[i])
        sig[SIG_XREF + i] = x_ref[i]
    sig[SIG_E] = x[0] - x_ref[0]
    return u_ff - feedback


@njit
def update_rows(t: float, x, y, p, ref, du, deriv, sig, u) -> None:
    """:func:`evaluate_kernel` for B samples (leading axis B on every array)."""
    for b in range(x.shape[0]):
        u[b] = evaluate_kernel(t, x[b], y[b], p[b], ref[b], du[b], deriv[b], sig[b])


class LqrController(KernelController):
    """Discrete LQR at the control period about the flat reference trajectory."""

    name = "lqr"
    kernel_code = LQR
    kernel_signals = SIGNALS
    gains_type: ClassVar[type] = LqrGains
    batched = ("params",)
    search_space: ClassVar[
        tuple[SearchDim, ...]
    ] = (  # two decades around Bryson's weights (module docstring)
        SearchDim("state_weights[1]", 25.0, 2.5e5, log=True),
        SearchDim("state_weights[3]", 5.0, 5e4, log=True),
        SearchDim("torque_weight", 4e-4, 4.0, log=True),
    )

    def __init__(self, task, table=None, **options) -> None:
        super().__init__(task, table, **options)
        phi, gamma = zoh_matrices(task.plant, task.control_period)
        gamma = gamma[:, None]  # (4, 1)
        q, r = self.weights()
        from scipy.linalg import solve_discrete_are

        p = solve_discrete_are(phi, gamma, q, r)
        self.K = np.linalg.solve(r + gamma.T @ p @ gamma, gamma.T @ p @ phi)[0]  # (4,)
        """State-feedback gain (4,) [N·m per unit of each state]."""
        pl = task.plant
        self.params = PARAMS.pack(
            K=self.K, g2=pl.link_gain, omega1=pl.omega1, omega3=pl.omega3, omega4=pl.omega4
        )
        """The kernel's parameters (:data:`PARAMS`); (B, k) when stacked."""

    def weights(self) -> tuple[np.ndarray, np.ndarray]:
        """(Q (4, 4), R (1, 1)) of the cost: diag(``state_weights``) and ``torque_weight``."""
        return np.diag(self.gains.state_weights), np.array([[self.gains.torque_weight]])

    def reference_state(self, t: float) -> tuple[np.ndarray, np.ndarray | float]:
        """(x_ref (..., 4), u_ff [N·m] (...,)) of the reference at t (module docstring)."""
        y = (
            self._lookup(t)
            if hasattr(self, "_table")
            else np.stack([self.task.reference.value(t, k) for k in range(5)])
        )
        # the kernel's own x_ref, and its torque there: u_ff (the feedback is then 0)
        _, signals = kernel_rows(update_rows, self, t, np.zeros(4), SIGNALS, ref=y)
        x_ref = signals["x_ref"]
        u_ff, _ = kernel_rows(update_rows, self, t, x_ref, SIGNALS, ref=y)
        return x_ref, (u_ff if self.tasks is not None else float(u_ff[0]))

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Tabulate y_d and its first four derivatives on the control grid."""
        self._tabulate(t0, lambda task, t: [task.reference.value(t, k) for k in range(5)])
        self.signals = {}

    def update(self, t: float, x: np.ndarray) -> np.ndarray | float:
        """U = u_ff − K (x − x_ref) (:func:`evaluate_kernel`)."""
        u, self.signals = kernel_rows(update_rows, self, t, x, SIGNALS)
        return u if self.tasks is not None else float(u[0])
