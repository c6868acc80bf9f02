"""Dynamic surface control (DSC) baseline.

Textbook DSC of Swaroop, Hedrick, Yip and Gerdes, "Dynamic surface control for a class of
nonlinear systems", IEEE TAC 45(10), 2000: backstepping in which each virtual control
z_i passes a first-order filter τ_j ẋ_{j,d} + x_{j,d} = z_{j−1} instead of being
differentiated. It is given the same plant knowledge as the corrected proposed design
(gains b = (1, −K_s/J_l, 1, −ω3) and the drift f4 of eq. 8), and no adaptation or barrier,
so the comparison isolates what the BLF, the RBF networks and the fractional filters add::

    S_1 = x1 − y_d,  z_1 = (−c1 S_1 + ẏ_d)/b_1
    S_i = x_i − x_{i,d},  z_i = (−c_i S_i + ẋ_{i,d} − f̂_i)/b_i,  ẋ_{i,d} = (z_{i−1} − x_{i,d})/τ_i
    u = z_4

On a rig whose actuator saturates, DSC gets the proposed design's saturation compensation
(Farrell et al., IEEE TAC 54(6), 2009), one compensating signal on its last surface:
S_4 is replaced by S_4 − r_4 in z_4, ṙ_4 = −c_4 r_4 + b_4 (u_a − u_asked), with the error
reported through :meth:`applied` after the previous update (0 on an ideal rig, where r_4
stays 0).

Filters start at x_{j,d}(0) = z_{j−1}(0), the usual choice (zero initial filter error).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from slfm_mujoco.control.base import positive_vector
from slfm_mujoco.control.kernel import DSC, KernelController, kernel_rows
from slfm_mujoco.control.layout import Layout
from slfm_mujoco.control.search import SearchDim
from slfm_mujoco.jit import njit


@dataclasses.dataclass(frozen=True)
class DscGains:
    """Gains of the DSC baseline."""

    c: tuple[float, float, float, float] = (150.0, 15.0, 20.0, 40.0)
    """c_i > 0 [1/s] (Table 2 values for DSC)."""
    filter_tau: tuple[float, float, float] = (0.01, 0.01, 0.01)
    """τ_2..τ_4, filter time constants [s]."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "c", positive_vector("dsc.c", self.c, 4))
        object.__setattr__(
            self, "filter_tau", positive_vector("dsc.filter_tau", self.filter_tau, 3)
        )


PARAMS = Layout(("b", 4), ("c", 4), ("tau", 3), ("omega1", 1), ("omega4", 1))
"""The kernel's per-sample parameters p: b_i, c_i, τ_j, ω1, ω4."""
P_B, P_C, P_TAU, P_OMEGA1, P_OMEGA4 = PARAMS.offset("b", "c", "tau", "omega1", "omega4")
STATE = Layout(("x_d", 3), ("r4", 1))
"""The states y: the filters' outputs x_{2,d}, x_{3,d}, x_{4,d}, and r_4."""
Y_XD, Y_R4 = STATE.offset("x_d", "r4")
SIGNAL = Layout(("S", 4), ("x_d", 4), ("z", 4), ("r4", 1))
"""The kernel's signals sig: S_i, x_{i,d}, z_i, r_4."""
SIGNALS = SIGNAL.signals()
SIG_S, SIG_XD, SIG_Z, SIG_R4 = SIGNAL.offset("S", "x_d", "z", "r4")


@njit
def evaluate_kernel(t: float, x, y, p, ref, du: float, deriv, sig) -> float:
    """The torque u = z_4 of one sample, the filters' and r_4's derivatives, the signals.

    x (4,), y (:data:`STATE`), p (:data:`PARAMS`), ref (y_d, ẏ_d), du = u_a − u_asked
    [N·m]; writes deriv (4,) and sig (:data:`SIGNAL`).
    """
    x_d, S, z, dx_d = np.empty(4), np.empty(4), np.empty(4), np.empty(4)
    x_d[0], dx_d[0] = ref[0], ref[1]
    for i in range(3):
        x_d[i + 1] = y[Y_XD + i]
    r4 = y[Y_R4]
    for i in range(4):
        S[i] = x[i] - x_d[i]
    S[3] -= r4
    drift = p[P_OMEGA1] * (x[1] - x[3]) - p[P_OMEGA4] * x[2]
    for i in range(4):
        if i > 0:
            dx_d[i] = (z[i - 1] - x_d[i]) / p[P_TAU + i - 1]
        z[i] = (-p[P_C + i] * S[i] + dx_d[i] - (drift if i == 3 else 0.0)) / p[P_B + i]
    for i in range(3):
        deriv[Y_XD + i] = dx_d[i + 1]
    deriv[Y_R4] = -p[P_C + 3] * r4 + p[P_B + 3] * du
    for i in range(4):
        sig[SIG_S + i], sig[SIG_XD + i], sig[SIG_Z + i] = S[i], x_d[i], z[i]
    sig[SIG_R4] = r4
    return z[3]


@njit
def update_rows(t: float, x, y, p, ref, du, deriv, sig, u) -> None:
    """:func:`evaluate_kernel` for B samples (leading axis B on every array)."""
    for b in range(x.shape[0]):
        u[b] = evaluate_kernel(t, x[b], y[b], p[b], ref[b], du[b], deriv[b], sig[b])


class DscController(KernelController):
    """DSC with first-order filters; integer order. Shapes as for the proposed design."""

    name = "dsc"
    kernel_code = DSC
    kernel_signals = SIGNALS
    gains_type = DscGains
    batched = ("params",)
    search_space = (  # the proposed design's ranges, τ_j = 1/β_{j−1}
        SearchDim("c[1]", 3.0, 60.0, log=True),
        *(SearchDim(f"c[{i}]", 10.0, 300.0, log=True) for i in (2, 3, 4)),
        SearchDim("filter_tau[1]", 1 / 200, 1 / 10, log=True),
        *(SearchDim(f"filter_tau[{i}]", 1 / 800, 1 / 50, log=True) for i in (2, 3)),
    )

    def __init__(self, task, table=None, **options) -> None:
        super().__init__(task, table, **options)
        p = task.plant
        self.b = np.array([1.0, -p.link_gain, 1.0, -p.omega3])
        g = self.gains
        self.params = PARAMS.pack(
            b=self.b, c=g.c, tau=g.filter_tau, omega1=p.omega1, omega4=p.omega4
        )
        """The kernel's parameters (:data:`PARAMS`); (B, k) when stacked."""

    def _evaluate(self, t: float, x: np.ndarray, y: np.ndarray, du=0.0):
        """(u, D y, signals) of :func:`evaluate_kernel` at (t, x, y): (B,) rows or one."""
        u, deriv, signals = kernel_rows(update_rows, self, t, x, SIGNALS, y, du)
        return (u[0], deriv[0], signals) if np.ndim(y) == 1 else (u, deriv, signals)

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Filters start at x_{j,d}(0) = z_{j−1}(0), found level by level."""
        self._tabulate(t0, lambda task, t: [task.reference.value(t), task.reference.value(t, 1)])
        x0 = np.asarray(x0, dtype=float)
        state = np.zeros(x0.shape[:-1] + (STATE.size,))
        for j in range(3):
            _, _, signals = self._evaluate(t0, x0, state)
            state[..., Y_XD + j] = signals["z"][..., j]
        self._shape = state.shape
        from slfm_mujoco.fractional.caputo import CaputoStepper

        self.stepper = CaputoStepper(
            None, t0, state.ravel(), 1.0, self.task.control_period, method="full"
        )
        self.signals = {}
        self._du = 0.0

    def update(self, t: float, x: np.ndarray) -> np.ndarray | float:
        """U = z_4; the filters and r_4 advance one control period (NaN u if not finite)."""
        u, deriv, self.signals = self._evaluate(t, x, self._states().reshape(self._shape), self._du)
        self._du = 0.0
        return self._advance(u, deriv)

    def applied(self, u_applied, u_asked) -> None:
        """Keep u_a − u_asked for r_4's next step (module docstring); (B,) when stacked."""
        self._du = np.asarray(u_applied, dtype=float) - np.asarray(u_asked, dtype=float)
