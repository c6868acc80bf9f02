"""The paper's controller, in two forms (Section 3, eqs. 17-42).

Fractional-order command-filtered adaptive RBF backstepping with barrier Lyapunov functions.

Notation as in the paper (its Section 3; DESIGN.md §2 derives both forms); i = 1..4 is the
backstepping step:

==============  =========================  ==============================================
symbol          name                       meaning
==============  =========================  ==============================================
x_{i,d}         ``x_d[i]``                 command (x_{1,d} = y_d; x_{j,d} = φ_{j,1})
S_i             ``S[i]``                   tracking error x_i − x_{i,d} (eq. 18)
r_i             ``r[i]``                   compensating signal
v_i             ``v[i]``                   compensated error S_i − r_i
k_bi            ``kb[i]``                  barrier bound, |v_i| < k_bi
z_i             ``z[i]``                   virtual control, input of filter i+1
Λ_i, Ŵ_i        ``Lambda[i]``, ``W[i]``    adaptive robust gain and RBF weights (ι,)
b_i             ``b[i]``                   gain of x_{i+1} (of u for i = 4) in D^q x_i
f̂_i             ``known_drift``            the part of D^q x_i that the design cancels
==============  =========================  ==============================================

Both forms use one algorithm, for i = 1..4 with S_0 = r_0 = 0 (see DESIGN.md):

    z_i = (1/b_i) [−c_i S_i − ρ_i S_{i−1}/b_{i−1} − S_i/(2(k_bi² − v_i²))
                   − Λ_i tanh(v_i/ϖ) − Ŵ_iᵀ Φ + D^q x_{i,d} − f̂_i]        (u = z_4)
    D^q r_i = −c_i r_i − ρ_i r_{i−1}/b_{i−1} − r_i/(2(k_bi² − v_i²))
              + b_i r_{i+1} + b_i (x_{i+1,d} − z_i)                       (last two: i < 4)
              + b_4 (u_a − u_asked)                                      (i = 4 only)
    D^q Λ_i = γ_i v_i/(k_bi² − v_i²) tanh(v_i/ϖ) − τ_i Λ_i
    D^q Ŵ_i = Γ_i v_i/(k_bi² − v_i²) Φ − σ_i Ŵ_i

The last term is the saturation compensation of command-filtered backstepping (Farrell,
Polycarpou, Sharma and Dong, "Command filtered backstepping", IEEE TAC 54(6), 2009):
the actuator is the last "filter", its output the applied torque u_a instead of z_4 = u.
D^q S_4 = f_4 + b_4 u_a − D^q x_{4,d} = (the ideal loop) + b_4 (u_a − u), and r_4 takes
that term exactly as r_i, i < 4, takes b_i (x_{i+1,d} − z_i), so v_4 = S_4 − r_4 (the
barrier's variable and the adaptation's input) does not see the saturation and the
adaptation does not wind up on it. The loop reports u_a and the torque u_asked of the
command being applied through :meth:`applied` after an update, so u_a − u_asked (the
actuator's error, not the delay) enters r_4's next step; 0 on an ideal rig.

The orders (DESIGN.md §6): D^q above is D^{q_chain} for r_i, for φ_{j,1} and in the
feedforward D^q x_{i,d}; the filters' second states φ_{j,2} are of order ``q_filter`` and
Λ_i, Ŵ_i of order ``q_adapt``. The paper's form is all three equal to ``q``. On an
integer-order plant the consistent design is q_chain = 1 (exact integer backstepping,
ẋ_{j,d} = β φ_{j,2} exactly) with fractional q_filter and q_adapt.

- ``printed``: b = (1, 1, 1, +ω3) and f̂ = 0, eqs. 23-42 exactly as the paper has them.
- ``corrected``: b = (1, −K_s/J_l, 1, −ω3) and f̂_4 = ω1(x2 − x4) − ω4 x3, the gains and
  drift of the physical plant (eq. 8); the RBF networks and Λ_i are left the disturbances
  and any model error.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from slfm_mujoco.checks import check_choice, check_finite, check_positive
from slfm_mujoco.control.base import positive_vector
from slfm_mujoco.control.kernel import PROPOSED, KernelController, kernel_rows
from slfm_mujoco.control.layout import Layout
from slfm_mujoco.control.rbf import rbf_into
from slfm_mujoco.control.search import SearchDim
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.jit import njit

if TYPE_CHECKING:
    from slfm_mujoco.fractional.caputo import MixedStepper

FORMS = ("corrected", "printed")
FILTER_INITS = ("z", "state")
FILTER_STEPS = ("explicit", "implicit")
LYAPUNOV = ("barrier", "quadratic")
ORDERS = ("q", "q_chain", "q_filter", "q_adapt")
"""The order parameters; every one but ``q`` defaults to ``q``."""


@dataclasses.dataclass(frozen=True)
class ProposedGains:
    """Gains of the proposed controller (Table 1 names)."""

    c: tuple[float, float, float, float] = (400.0, 15.0, 20.0, 30.0)
    """c_i > 0, error feedback [1/s^q]."""
    xi: float = 0.8
    """ξ, command-filter damping (eq. 17)."""
    beta: tuple[float, float, float] = (30.0, 30.0, 6.0)
    """β_1..β_3, command-filter bandwidths [1/s^q] for x_{2,d}, x_{3,d}, x_{4,d}."""
    sigma: tuple[float, float, float, float] = (0.1, 0.1, 0.1, 0.1)
    """σ_i, leakage of Ŵ_i."""
    Gamma: tuple[float, float, float, float] = (30.2, 30.2, 30.2, 30.2)  # noqa: N815
    """Γ_i ≥ 0, adaptation gain of Ŵ_i (0: Ŵ_i adapts no more; with W0 = 0 no network)."""
    gamma: tuple[float, float, float, float] = (0.1, 0.1, 0.1, 0.1)
    """γ_i ≥ 0, adaptation gain of Λ_i (0: with Λ0 = 0 no robust term Λ_i tanh(v_i/ϖ))."""
    tau: tuple[float, float, float, float] = (0.03, 0.03, 0.03, 0.03)
    """τ_i, leakage of Λ_i."""
    eta: float = 1.5
    """η, RBF width (φ = exp(−‖X − μ‖²/η²))."""
    centers: tuple[float, ...] = (-1.0, -0.5, 0.0, 0.5, 1.0)
    """Node j has all 8 input components equal to centers[j]."""
    Lambda0: tuple[float, float, float, float] = (0.5, 0.2, 0.1, 0.1)  # noqa: N815
    """Λ_i(0)."""
    W0: tuple[float, float, float, float] = (0.1, 0.2, 0.3, 0.4)  # noqa: N815
    """Ŵ_i(0) = W0[i]·1."""
    varpi: float = 0.1
    """ϖ inside tanh(v_i/ϖ); not given by the paper (DESIGN.md)."""
    q: float = 0.9
    """Common order (the paper's form): the default of ``q_chain``, ``q_filter`` and
    ``q_adapt``. ``"plant"`` in a scenario, here or for any of the three, means the order
    of the plant it runs on (1 for MuJoCo)."""
    q_chain: float | None = None
    """Order of the backstepping chain: of r_i, of φ_{j,1} and of the derivative of y_d in
    the feedforward. Consistent when equal to the plant's order (DESIGN.md §6)."""
    q_filter: float | None = None
    """Order of the command filters' second states φ_{j,2}; a design freedom."""
    q_adapt: float | None = None
    """Order of the adaptation laws of Λ_i and Ŵ_i; a design freedom."""
    form: str = "corrected"
    """``corrected`` or ``printed``."""
    filter_init: str = "z"
    """Command-filter start: ``z`` (φ_{j,1}(0) = z_{j−1}(0), eq. 17) or ``state``
    (φ_{j,1}(0) = x_j(0))."""

    filter_step: str = "implicit"
    """Stepping of the command filters: ``implicit`` (their own linear terms linearly
    implicit, stable for any β h^{q_filter}) or ``explicit`` (every state explicit, which
    needs β h^{q_filter} ≪ 1); DESIGN.md §6, "Stepping"."""
    lyapunov: str = "barrier"
    """``barrier``: the paper's ½ log(k_bi²/(k_bi² − v_i²)); ``quadratic``: k_bi² − v_i²
    replaced by k_bi² in every term (the function v_i²/(2 k_bi²), the barrier's small-error
    limit): the ablation without the barrier (STUDIES.md, ablations)."""
    saturation_compensation: bool = True
    """Whether r_4 takes b_4 (u_a − u_asked) (the compensation of the actuator's limit,
    Farrell et al. 2009); off: the ablation without it."""

    section: ClassVar[str] = "proposed"
    """The scenario table these gains come from (in error messages)."""

    def __post_init__(self) -> None:
        set_, sec = object.__setattr__, self.section
        set_(self, "c", positive_vector(f"{sec}.c", self.c, 4))
        set_(self, "beta", positive_vector(f"{sec}.beta", self.beta, 3))
        for name in ("sigma", "Gamma", "gamma", "tau"):
            zero = name in ("Gamma", "gamma")  # 0: that adaptation off (an ablation)
            set_(self, name, positive_vector(f"{sec}.{name}", getattr(self, name), 4, zero))
        for name in ("xi", "eta", "varpi"):
            set_(self, name, check_positive(f"{sec}.{name}", getattr(self, name)))
        set_(self, "Lambda0", tuple(check_finite(f"{sec}.Lambda0", v) for v in self.Lambda0))
        set_(self, "W0", tuple(check_finite(f"{sec}.W0", v) for v in self.W0))
        set_(self, "centers", tuple(check_finite(f"{sec}.centers", v) for v in self.centers))
        if len(self.Lambda0) != 4 or len(self.W0) != 4 or len(self.centers) < 1:
            raise ParameterError(
                f"{sec}.Lambda0 and {sec}.W0 need 4 values, {sec}.centers at least 1"
            )
        for name in ORDERS:
            value = getattr(self, name)
            if name != "q" and value is None:
                set_(self, name, self.q)
                continue
            if isinstance(value, bool) or not isinstance(value, int | float) or not 0 < value <= 1:
                raise ParameterError(f'{sec}.{name} must be in (0, 1] or "plant", got {value!r}')
            set_(self, name, float(value))
        check_choice(f"{sec}.form", self.form, FORMS)
        check_choice(f"{sec}.filter_init", self.filter_init, FILTER_INITS)
        check_choice(f"{sec}.filter_step", self.filter_step, FILTER_STEPS)
        check_choice(f"{sec}.lyapunov", self.lyapunov, LYAPUNOV)
        if not isinstance(self.saturation_compensation, bool):
            raise ParameterError(
                f"{sec}.saturation_compensation must be true or false, "
                f"got {self.saturation_compensation!r}"
            )


PARAMS = Layout(
    ("b", 4),
    ("c", 4),
    ("beta", 3),
    ("gamma", 4),
    ("tau", 4),
    ("Gamma", 4),
    ("sigma", 4),
    ("xi", 1),
    ("eta", 1),
    ("varpi", 1),
    ("omega1", 1),
    ("omega4", 1),
    ("drift", 1),
    ("kc_mean", 4),
    ("kc_amp", 4),
    ("kc_freq", 1),
    ("Lambda0", 4),
    ("W0", 4),
    ("barrier", 1),
    ("compensate", 1),
    ("centers", None),  # (ι, 8), row by row
)
"""The kernels' per-sample parameters p: b_i, c_i, β_j, γ_i, τ_i, Γ_i, σ_i, ξ, η, ϖ, ω1,
ω4, 1 to cancel f4 (``corrected``) or 0, k_c(t)'s mean, amplitude and ω, Λ_i(0), Ŵ_i(0),
1 for the barrier's −v_i² (0: ``lyapunov = "quadratic"``), 1 to compensate the
saturation (0: off), the RBF centres."""
P_B, P_C, P_BETA, P_GAMMA, P_TAU, P_GAMMA_W, P_SIGMA = PARAMS.offset(
    "b", "c", "beta", "gamma", "tau", "Gamma", "sigma"
)
P_XI, P_ETA, P_VARPI, P_OMEGA1, P_OMEGA4, P_DRIFT = PARAMS.offset(
    "xi", "eta", "varpi", "omega1", "omega4", "drift"
)
P_KC_MEAN, P_KC_AMP, P_KC_FREQ, P_CENTERS = PARAMS.offset("kc_mean", "kc_amp", "kc_freq", "centers")
P_BARRIER, P_COMPENSATE = PARAMS.offset("barrier", "compensate")
STATE = Layout(("phi", 6), ("r", 4), ("Lambda", 4), ("W", None))
"""The packed fractional state y: (φ_{j,1}, φ_{j,2}) for j = 2, 3, 4 interleaved, r_i, Λ_i,
Ŵ_i (ι each, i by i)."""
Y_PHI, Y_R, Y_LAM, Y_W = STATE.offset("phi", "r", "Lambda", "W")
SIGNAL = Layout(
    ("S", 4), ("v", 4), ("r", 4), ("kb", 4), ("Lambda", 4), ("W_norm", 4), ("x_d", 4), ("z", 4)
)
"""The kernel's signals sig: S_i, v_i, r_i, k_bi, Λ_i, ‖Ŵ_i‖, x_{i,d}, z_i."""
SIGNALS = SIGNAL.signals()
SIG_S, SIG_V, SIG_R, SIG_KB, SIG_LAM, SIG_W, SIG_XD, SIG_Z = SIGNAL.offset(
    "S", "v", "r", "kb", "Lambda", "W_norm", "x_d", "z"
)


@njit
def evaluate_kernel(t: float, x, y, p, ref, du: float, deriv, sig) -> float:
    """The torque u (eq. 41), D^q of the packed state and the signals of one sample.

    x (4,), y (n_states,) the packed state (:data:`STATE`), p the parameters
    (:data:`PARAMS`), ref (y_d, D^q y_d) at t, du = u_a − u_asked [N·m]; writes deriv
    (n_states,) and sig (:data:`SIGNAL`). The module docstring gives the equations.
    """
    nn = (y.size - Y_W) // 4
    centers = p[P_CENTERS : P_CENTERS + 8 * nn].reshape((nn, 8))
    # the signals are computed in place in sig (no allocation per update); the rest in work
    S, v, r = sig[SIG_S : SIG_S + 4], sig[SIG_V : SIG_V + 4], sig[SIG_R : SIG_R + 4]
    kb, lam = sig[SIG_KB : SIG_KB + 4], sig[SIG_LAM : SIG_LAM + 4]
    x_d, z = sig[SIG_XD : SIG_XD + 4], sig[SIG_Z : SIG_Z + 4]
    work = np.empty(20 + nn)
    dq_xd, barrier, tanh = work[0:4], work[4:8], work[8:12]
    inputs, features = work[12:20], work[20:]
    x_d[0], dq_xd[0] = ref[0], ref[1]
    for j in range(3):
        x_d[j + 1] = y[Y_PHI + 2 * j]
        dq_xd[j + 1] = p[P_BETA + j] * y[Y_PHI + 2 * j + 1]
    wave = np.sin(p[P_KC_FREQ] * t)  # of k_c(t) = mean + amplitude sin(ω t)
    for i in range(4):
        r[i], lam[i] = y[Y_R + i], y[Y_LAM + i]
        S[i] = x[i] - x_d[i]
        v[i] = S[i] - r[i]
        kc = p[P_KC_MEAN + i] + p[P_KC_AMP + i] * wave
        kb[i] = kc - abs(x_d[i] + r[i])
        barrier[i] = kb[i] ** 2 - p[P_BARRIER] * v[i] ** 2
        tanh[i] = np.tanh(v[i] / p[P_VARPI])
        inputs[i], inputs[4 + i] = x[i], v[i]
    rbf_into(inputs, centers, p[P_ETA], features)
    f4 = p[P_OMEGA1] * (x[1] - x[3]) - p[P_OMEGA4] * x[2]
    for i in range(4):
        b, c = p[P_B + i], p[P_C + i]
        coupling_s = coupling_r = 0.0
        if i:
            rho = barrier[i] / barrier[i - 1]
            coupling_s = rho * S[i - 1] / p[P_B + i - 1]
            coupling_r = rho * r[i - 1] / p[P_B + i - 1]
        network = 0.0
        for j in range(nn):
            network += y[Y_W + i * nn + j] * features[j]
        drift = p[P_DRIFT] * f4 if i == 3 else 0.0
        z[i] = (
            -c * S[i]
            - coupling_s
            - S[i] / (2 * barrier[i])
            - lam[i] * tanh[i]
            - network
            + dq_xd[i]
            - drift
        ) / b
        deriv[Y_R + i] = -c * r[i] - coupling_r - r[i] / (2 * barrier[i])
    for i in range(3):
        beta = p[P_BETA + i]
        deriv[Y_R + i] += p[P_B + i] * (r[i + 1] + x_d[i + 1] - z[i])
        phi1, phi2 = Y_PHI + 2 * i, Y_PHI + 2 * i + 1
        deriv[phi1] = beta * y[phi2]
        deriv[phi2] = -2 * p[P_XI] * beta * y[phi2] - beta * (y[phi1] - z[i])
    deriv[Y_R + 3] += p[P_B + 3] * du * p[P_COMPENSATE]
    for i in range(4):
        weight = v[i] / barrier[i]
        deriv[Y_LAM + i] = p[P_GAMMA + i] * weight * tanh[i] - p[P_TAU + i] * lam[i]
        norm = 0.0
        for j in range(nn):
            w = y[Y_W + i * nn + j]
            deriv[Y_W + i * nn + j] = p[P_GAMMA_W + i] * weight * features[j] - p[P_SIGMA + i] * w
            norm += w * w
        sig[SIG_W + i] = np.sqrt(norm)
    return z[3]


@njit
def filter_solve_kernel(delta, c0, p) -> None:
    """Δ of the linearly implicit filter step, in place, for one sample (delta, c0 (n_states,)).

    J is the filters' own linear part, per filter j: ∂φ̇_{j,1}/∂φ_{j,2} = β,
    ∂D^{q_f}φ_{j,2}/∂(φ_{j,1}, φ_{j,2}) = (−β, −2ξβ); z_{j−1} stays explicit. The 2×2
    system (I − diag(c0) J) Δ = Δ_explicit is solved in closed form; every other state
    keeps its explicit step (``MixedStepper.advance``).
    """
    for j in range(3):
        filter_pair_solve(delta, c0, Y_PHI + 2 * j, p[P_BETA + j], p[P_XI])


@njit
def filter_pair_solve(delta, c0, k: int, beta: float, xi: float) -> None:
    """The 2×2 solve of :func:`filter_solve_kernel` for the filter (φ_1, φ_2) at y[k:k + 2].

    β [1/s^q] and ξ of that filter (eq. 17); delta and c0 as there, delta in place.
    """
    e1, e2, c1, c2 = delta[k], delta[k + 1], c0[k], c0[k + 1]
    diag = 1.0 + 2.0 * c2 * xi * beta
    det = diag + c1 * c2 * beta**2
    delta[k] = (diag * e1 + c1 * beta * e2) / det
    delta[k + 1] = (e2 - c2 * beta * e1) / det


@njit
def update_rows(t: float, x, y, p, ref, du, deriv, sig, u) -> None:
    """:func:`evaluate_kernel` for B samples.

    x (B, 4), y (B, n), p (B, k), ref (B, 2), du (B,); writes deriv (B, n), sig (B, 32),
    u (B,).
    """
    for b in range(x.shape[0]):
        u[b] = evaluate_kernel(t, x[b], y[b], p[b], ref[b], du[b], deriv[b], sig[b])


@njit
def filter_solve_rows(delta, c0, p) -> None:
    """:func:`filter_solve_kernel` for B samples, delta and c0 (B, n), in place."""
    for b in range(delta.shape[0]):
        filter_solve_kernel(delta[b], c0[b], p[b])


class CommandFiltered(KernelController):
    """What the proposed design on x1 and on y (``proposed_y``) share.

    A packed state (:data:`STATE`-like) in a :class:`MixedStepper`, the compiled kernel
    ``rows`` (an ``update_rows``) with the signals of :data:`SIGNAL`, the filters'
    linearly implicit step ``solve_rows``, the actuator's error du for r's last step and
    the barrier (k_b, v). Subclasses set ``n_states`` and ``n_nodes`` and call
    :meth:`_start` from ``reset``.
    """

    rows: ClassVar[Callable[..., None]]
    solve_rows: ClassVar[Callable[..., None]]
    state_layout: ClassVar[Layout]
    """The packed state's layout: fields ``phi`` (φ_{j,1}, φ_{j,2} interleaved), ``r``,
    ``Lambda``, ``W``."""
    n_states: int
    n_nodes: int

    def state_orders(self) -> np.ndarray:
        """Caputo order of each packed state [(n_states,)].

        φ_{j,1} and r_i of ``q_chain``, φ_{j,2} of ``q_filter``, Λ_i and Ŵ_i of ``q_adapt``.
        """
        g, layout = self.gains, self.state_layout
        orders = np.full(self.n_states, g.q_adapt)
        phi = layout.slice("phi")
        orders[phi][0::2] = g.q_chain
        orders[phi][1::2] = g.q_filter
        orders[layout.slice("r")] = g.q_chain
        return orders

    def batch_key(self) -> tuple:
        """Orders, filter start and step, network size and clock are shared by a batch."""
        g = self.gains
        return (
            *super().batch_key(),
            self.task.t_end,
            g.q_chain,
            g.q_filter,
            g.q_adapt,
            g.filter_init,
            g.filter_step,
            self.n_nodes,
        )

    def evaluate(self, t: float, x: np.ndarray, state: np.ndarray, du=0.0):
        """Torque u, D^q of the packed state, and the signals at (t, x, state).

        ``du`` = u_a − u_asked [N·m], the actuator's error that r_4 absorbs. Pure (it
        reads the gains and the reference only), so linear stability can differentiate the
        closed loop through it; computed by the class's kernel ``rows``. Shapes: x (4,) and
        state (n_states,), or (B, 4) and (B, n_states) when stacked; u () or (B,), D^q
        state like state, each signal (4,) or (B, 4).
        """
        u, deriv, signals = kernel_rows(self.rows, self, t, x, SIGNALS, state, du)
        return (u[0], deriv[0], signals) if np.ndim(state) == 1 else (u, deriv, signals)

    def _start(self, t0: float, state: np.ndarray) -> None:
        """Start the stepper at the packed state (..., n_states) of time t0 [s]."""
        task = self.task
        self._shape = state.shape
        lead = int(np.prod(state.shape[:-1], dtype=int))
        from slfm_mujoco.fractional.caputo import MixedStepper

        self.stepper = MixedStepper(
            t0,
            state.ravel(),
            np.tile(self.state_orders(), lead),
            task.control_period,
            method=task.method,
            t_end=t0 + task.t_end + 2 * task.control_period,
        )
        self.signals = {}
        self._du = 0.0

    def update(self, t: float, x: np.ndarray) -> np.ndarray | float:
        """u(t) (eq. 41) from x(t); advance filters, r, Λ, Ŵ by one control period.

        A sample whose state derivative is not finite gets u = NaN (the loop's monitor
        stops it) and a zero derivative, so that the others go on.
        """
        u, deriv, self.signals = self.evaluate(t, x, self._states().reshape(self._shape), self._du)
        self._du = 0.0
        implicit = self.gains.filter_step == "implicit"
        return self._advance(u, deriv, self._filter_solve if implicit else None)

    def _filter_solve(self, delta: np.ndarray, c0: np.ndarray) -> np.ndarray:
        """Δ of the linearly implicit step for the filters (the class's ``solve_rows``)."""
        d = np.array(delta.reshape((-1, self.n_states)))
        self.solve_rows(d, np.ascontiguousarray(c0.reshape(d.shape)), np.atleast_2d(self.params))
        return d.ravel()

    def applied(self, u_applied, u_asked) -> None:
        """Keep u_a − u_asked for r_4's next step (module docstring); (B,) when stacked."""
        self._du = np.asarray(u_applied, dtype=float) - np.asarray(u_asked, dtype=float)

    def barrier(self) -> tuple[np.ndarray, np.ndarray]:
        """(k_b, v) of the last update."""
        return self.signals["kb"], self.signals["v"]


class ProposedController(CommandFiltered):
    """The proposed design; see the module docstring for the equations.

    Shapes: a single controller takes x (4,) and a packed state (n_states,); a stacked
    one (:meth:`~slfm_mujoco.control.base.Controller.stack`) takes (B, 4) and
    (B, n_states), every per-sample gain and model parameter then being (B, ...).
    """

    name = "proposed"
    kernel_code = PROPOSED
    kernel_signals = SIGNALS
    gains_type = ProposedGains
    batched: ClassVar[tuple[str, ...]] = ("params",)
    rows = staticmethod(update_rows)
    solve_rows = staticmethod(filter_solve_rows)
    state_layout = STATE
    # Error gains and filter bandwidths over the ranges of DESIGN.md §4, and the two orders
    # that are a design freedom on any plant (§6); the chain's order is the plant's.
    search_space = (
        SearchDim("c[1]", 3.0, 60.0, log=True),
        *(SearchDim(f"c[{i}]", 10.0, 300.0, log=True) for i in (2, 3, 4)),
        SearchDim("beta[1]", 10.0, 200.0, log=True),
        *(SearchDim(f"beta[{i}]", 50.0, 800.0, log=True) for i in (2, 3)),
        SearchDim("q_filter", 0.5, 1.0),  # the implicit filter step holds at any order (§6)
        SearchDim("q_adapt", 0.5, 1.0),
    )

    def __init__(self, task, table=None, **options) -> None:
        super().__init__(task, table, **options)
        g, p = self.gains, task.plant
        self.n_nodes = len(g.centers)
        if g.form == "corrected":
            self.b = np.array([1.0, -p.link_gain, 1.0, -p.omega3])
            drift = 1.0  # cancel f4 only
        else:
            self.b = np.array([1.0, 1.0, 1.0, p.omega3])
            drift = 0.0
        self.n_states = STATE.size + 4 * self.n_nodes
        con = task.constraints
        self.params = PARAMS.pack(
            b=self.b,
            c=g.c,
            beta=g.beta,
            gamma=g.gamma,
            tau=g.tau,
            Gamma=g.Gamma,
            sigma=g.sigma,
            xi=g.xi,
            eta=g.eta,
            varpi=g.varpi,
            omega1=p.omega1,
            omega4=p.omega4,
            drift=drift,
            kc_mean=con.mean,
            kc_amp=con.amplitude,
            kc_freq=con.frequency,
            Lambda0=g.Lambda0,
            W0=g.W0,
            barrier=float(g.lyapunov == "barrier"),
            compensate=float(g.saturation_compensation),
            centers=np.repeat(np.asarray(g.centers)[:, None], 8, axis=1),  # (ι, 8)
        )
        """The kernels' parameters (:data:`PARAMS`); (B, k) when stacked."""
        self.stepper: MixedStepper | None = None

    def batch_key(self) -> tuple:
        """The shared key (:class:`CommandFiltered`) and the form."""
        return (*super().batch_key(), self.gains.form)

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Start at Λ(0), Ŵ(0) of the gains, r(0) = 0, filters per ``filter_init``.

        ``z``: φ_{j,1}(0) = z_{j−1}(0) (eq. 17). z_{j−1} depends on x_{j−1,d}, so the
        values are found by one sweep per filter, each fixing the next level of the chain
        (the RBF input v makes this a fixed point; four sweeps suffice in practice).
        ``state``: φ_{j,1}(0) = x_j(0), so S_j(0) = 0 for j ≥ 2.
        """
        g = self.gains
        self._tabulate(t0, lambda tk, t: [tk.reference.value(t), tk.reference.caputo(t, g.q_chain)])
        x0 = np.asarray(x0, dtype=float)
        state = np.zeros(x0.shape[:-1] + (self.n_states,))
        params = self.params  # (k,), or (B, k) when stacked
        state[..., STATE.slice("Lambda")] = params[..., PARAMS.slice("Lambda0")]
        w0 = params[..., PARAMS.slice("W0")]
        state[..., STATE.slice("W")] = np.repeat(w0, self.n_nodes, axis=-1)
        phi1 = slice(Y_PHI, Y_PHI + 6, 2)  # φ_{j,1}
        if g.filter_init == "state":
            state[..., phi1] = x0[..., 1:]
        else:
            for _ in range(4):
                _, _, signals = self.evaluate(t0, x0, state)
                state[..., phi1] = signals["z"][..., :3]
        self._start(t0, state)
