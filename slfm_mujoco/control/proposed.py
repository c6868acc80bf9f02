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
from typing import ClassVar

import numpy as np

from slfm_mujoco.checks import check_choice, check_finite, check_positive
from slfm_mujoco.control.base import positive_vector
from slfm_mujoco.control.kernel import PROPOSED, KernelController, kernel_rows
from slfm_mujoco.control.rbf import rbf_into
from slfm_mujoco.control.search import SearchDim
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.fractional.caputo import MixedStepper
from slfm_mujoco.jit import njit

FORMS = ("corrected", "printed")
OUTPUTS = ("tip", "redefined")
"""Outputs the design tracks (:attr:`ProposedGains.output`)."""
FILTER_INITS = ("z", "state")
FILTER_STEPS = ("explicit", "implicit")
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
    """Γ_i, adaptation gain of Ŵ_i."""
    gamma: tuple[float, float, float, float] = (0.1, 0.1, 0.1, 0.1)
    """γ_i, adaptation gain of Λ_i."""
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

    output: str = "tip"
    """Tracked output: ``tip`` (x1, the paper's four steps) or ``redefined`` (y_λ = θ + λ x3,
    two steps, :mod:`slfm_mujoco.control.output`, which use the first two entries of c, σ,
    Γ, γ, τ, Λ0, W0 and the first of β; the rest are not used)."""
    lam: float = 0.6
    """λ of y_λ = θ + λ x3, in [0, 1) (``redefined`` only; BEAM.md §11)."""
    kappa: float = 12.0
    """κ ≥ 0, deflection damping κ (x3 − x3_ref) in z_1 [1/s] (``redefined`` only)."""

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        check_choice("proposed.output", self.output, OUTPUTS)
        set_(self, "c", positive_vector("proposed.c", self.c, 4))
        set_(self, "beta", positive_vector("proposed.beta", self.beta, 3))
        for name in ("sigma", "Gamma", "gamma", "tau"):
            set_(self, name, positive_vector(f"proposed.{name}", getattr(self, name), 4))
        if not 0 <= check_finite("proposed.lam", self.lam) < 1:
            raise ParameterError(f"proposed.lam must be in [0, 1), got {self.lam!r}")
        if check_finite("proposed.kappa", self.kappa) < 0:
            raise ParameterError(f"proposed.kappa must be >= 0, got {self.kappa!r}")
        for name in ("xi", "eta", "varpi"):
            set_(self, name, check_positive(f"proposed.{name}", getattr(self, name)))
        set_(self, "Lambda0", tuple(check_finite("proposed.Lambda0", v) for v in self.Lambda0))
        set_(self, "W0", tuple(check_finite("proposed.W0", v) for v in self.W0))
        set_(self, "centers", tuple(check_finite("proposed.centers", v) for v in self.centers))
        if len(self.Lambda0) != 4 or len(self.W0) != 4 or len(self.centers) < 1:
            raise ParameterError(
                "proposed.Lambda0 and proposed.W0 need 4 values, proposed.centers at least 1"
            )
        for name in ORDERS:
            value = getattr(self, name)
            if name != "q" and value is None:
                set_(self, name, self.q)
                continue
            if isinstance(value, bool) or not isinstance(value, int | float) or not 0 < value <= 1:
                raise ParameterError(f'proposed.{name} must be in (0, 1] or "plant", got {value!r}')
            set_(self, name, float(value))
        check_choice("proposed.form", self.form, FORMS)
        check_choice("proposed.filter_init", self.filter_init, FILTER_INITS)
        check_choice("proposed.filter_step", self.filter_step, FILTER_STEPS)


# Layout of the packed fractional state vector.
_PHI = slice(0, 6)  # (φ_{j,1}, φ_{j,2}) for j = 2, 3, 4
_PHI1, _PHI2 = slice(0, 6, 2), slice(1, 6, 2)
_R = slice(6, 10)  # r_1..r_4
_LAM = slice(10, 14)  # Λ_1..Λ_4

# Layout of the per-sample parameter vector p of the kernels.
P_B, P_C, P_BETA, P_GAMMA, P_TAU, P_GAMMA_W, P_SIGMA = 0, 4, 8, 11, 15, 19, 23
P_XI, P_ETA, P_VARPI, P_OMEGA1, P_OMEGA4, P_DRIFT = 27, 28, 29, 30, 31, 32
P_KC_MEAN, P_KC_AMP, P_KC_FREQ, P_LAMBDA0, P_W0, P_CENTERS = 33, 37, 41, 42, 46, 50
SIGNALS = tuple(
    (name, 4 * i, 4 * i + 4)
    for i, name in enumerate(("S", "v", "r", "kb", "Lambda", "W_norm", "x_d", "z"))
)


@njit
def evaluate_kernel(t: float, x, y, p, ref, du: float, deriv, sig) -> float:
    """The torque u (eq. 41), D^q of the packed state and the signals of one sample.

    x (4,), y (n_states,) the packed state, p the parameter vector (``P_*`` layout), ref
    (y_d, D^q y_d) at t, du = u_a − u_asked [N·m]; writes deriv (n_states,) and sig
    (32,): S, v, r, kb, Λ, ‖Ŵ‖, x_d, z. The module docstring gives the equations.
    """
    nn = (y.size - 14) // 4
    centers = p[P_CENTERS : P_CENTERS + 8 * nn].reshape((nn, 8))
    # the signals are computed in place in sig (no allocation per update); the rest in work
    S, v, r, kb = sig[0:4], sig[4:8], sig[8:12], sig[12:16]
    lam, x_d, z = sig[16:20], sig[24:28], sig[28:32]
    work = np.empty(20 + nn)
    dq_xd, barrier, tanh = work[0:4], work[4:8], work[8:12]
    inputs, features = work[12:20], work[20:]
    x_d[0], dq_xd[0] = ref[0], ref[1]
    for j in range(3):
        x_d[j + 1] = y[2 * j]
        dq_xd[j + 1] = p[P_BETA + j] * y[2 * j + 1]
    wave = np.sin(p[P_KC_FREQ] * t)  # of k_c(t) = mean + amplitude sin(ω t)
    for i in range(4):
        r[i], lam[i] = y[6 + i], y[10 + i]
        S[i] = x[i] - x_d[i]
        v[i] = S[i] - r[i]
        kc = p[P_KC_MEAN + i] + p[P_KC_AMP + i] * wave
        kb[i] = kc - abs(x_d[i] + r[i])
        barrier[i] = kb[i] ** 2 - v[i] ** 2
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
            network += y[14 + i * nn + j] * features[j]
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
        deriv[6 + i] = -c * r[i] - coupling_r - r[i] / (2 * barrier[i])
    for i in range(3):
        beta = p[P_BETA + i]
        deriv[6 + i] += p[P_B + i] * (r[i + 1] + x_d[i + 1] - z[i])
        deriv[2 * i] = beta * y[2 * i + 1]
        deriv[2 * i + 1] = -2 * p[P_XI] * beta * y[2 * i + 1] - beta * (y[2 * i] - z[i])
    deriv[9] += p[P_B + 3] * du
    for i in range(4):
        weight = v[i] / barrier[i]
        deriv[10 + i] = p[P_GAMMA + i] * weight * tanh[i] - p[P_TAU + i] * lam[i]
        norm = 0.0
        for j in range(nn):
            w = y[14 + i * nn + j]
            deriv[14 + i * nn + j] = p[P_GAMMA_W + i] * weight * features[j] - p[P_SIGMA + i] * w
            norm += w * w
        sig[20 + i] = np.sqrt(norm)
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
        beta, e1, e2 = p[P_BETA + j], delta[2 * j], delta[2 * j + 1]
        c1, c2 = c0[2 * j], c0[2 * j + 1]
        diag = 1.0 + 2.0 * c2 * p[P_XI] * beta
        det = diag + c1 * c2 * beta**2
        delta[2 * j] = (diag * e1 + c1 * beta * e2) / det
        delta[2 * j + 1] = (e2 - c2 * beta * e1) / det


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


class ProposedController(KernelController):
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

    def __new__(cls, task=None, table=None, **options):
        """This class, or for ``output = "redefined"`` its two-step variant.

        The gain table picks the chain
        (:class:`~slfm_mujoco.control.output.OutputProposedController`).
        """
        if cls is ProposedController and {**(table or {}), **options}.get("output") == "redefined":
            from slfm_mujoco.control.output import OutputProposedController

            cls = OutputProposedController
        return super().__new__(cls)

    def __init__(self, task, table=None, **options) -> None:
        super().__init__(task, table, **options)
        g, p = self.gains, task.plant
        self.n_nodes = len(g.centers)
        self.centers = np.repeat(np.asarray(g.centers)[:, None], 8, axis=1)  # (ι, 8)
        if g.form == "corrected":
            self.b = np.array([1.0, -p.link_gain, 1.0, -p.omega3])
            self._drift = 1.0  # cancel f4 only
        else:
            self.b = np.array([1.0, 1.0, 1.0, p.omega3])
            self._drift = 0.0
        self.c = np.asarray(g.c)
        self.beta = np.asarray(g.beta)
        self._gamma, self._tau = np.asarray(g.gamma), np.asarray(g.tau)
        self._Gamma, self._sigma = np.asarray(g.Gamma)[:, None], np.asarray(g.sigma)[:, None]
        self._xi, self._eta, self._varpi = g.xi, g.eta, g.varpi
        self._omega1, self._omega4 = p.omega1, p.omega4
        self._kc_mean = np.asarray(task.constraints.mean)
        self._kc_amp = np.asarray(task.constraints.amplitude)
        self._kc_freq = task.constraints.frequency
        self._lambda0, self._w0 = np.asarray(g.Lambda0), np.asarray(g.W0)
        self.n_states = 14 + 4 * self.n_nodes
        self.params = np.concatenate(
            (
                self.b,
                self.c,
                self.beta,
                self._gamma,
                self._tau,
                self._Gamma[:, 0],
                self._sigma[:, 0],
                [self._xi, self._eta, self._varpi, self._omega1, self._omega4, self._drift],
                self._kc_mean,
                self._kc_amp,
                [self._kc_freq],
                self._lambda0,
                self._w0,
                self.centers.ravel(),
            )
        )
        """The kernels' parameters (``P_*`` layout); (B, k) when stacked."""
        self.stepper: MixedStepper | None = None

    def state_orders(self) -> np.ndarray:
        """Caputo order of each packed state [(n_states,)].

        φ_{j,1} and r_i of ``q_chain``, φ_{j,2} of ``q_filter``, Λ_i and Ŵ_i of ``q_adapt``.
        """
        g = self.gains
        orders = np.full(self.n_states, g.q_adapt)
        orders[_PHI1] = g.q_chain
        orders[_PHI2] = g.q_filter
        orders[_R] = g.q_chain
        return orders

    def batch_key(self) -> tuple:
        """Orders, form, filter start, network size and clock are shared by a batch."""
        g = self.gains
        return (
            *super().batch_key(),
            self.task.t_end,
            g.q_chain,
            g.q_filter,
            g.q_adapt,
            g.form,
            g.filter_init,
            g.filter_step,
            self.n_nodes,
        )

    def evaluate(self, t: float, x: np.ndarray, state: np.ndarray, du=0.0):
        """Torque u, D^q of the packed state, and the signals at (t, x, state).

        ``du`` = u_a − u_asked [N·m], the actuator's error that r_4 absorbs. Pure (it
        reads the gains and the reference only), so linear stability can differentiate the
        closed loop through it; computed by :func:`evaluate_kernel`. Shapes: x (4,) and
        state (n_states,), or (B, 4) and (B, n_states) when stacked; u () or (B,), D^q
        state like state, each signal (4,) or (B, 4).
        """
        u, deriv, signals = kernel_rows(update_rows, self, t, x, SIGNALS, state, du)
        return (u[0], deriv[0], signals) if np.ndim(state) == 1 else (u, deriv, signals)

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Start at Λ(0), Ŵ(0) of the gains, r(0) = 0, filters per ``filter_init``.

        ``z``: φ_{j,1}(0) = z_{j−1}(0) (eq. 17). z_{j−1} depends on x_{j−1,d}, so the
        values are found by one sweep per filter, each fixing the next level of the chain
        (the RBF input v makes this a fixed point; four sweeps suffice in practice).
        ``state``: φ_{j,1}(0) = x_j(0), so S_j(0) = 0 for j ≥ 2.
        """
        g, task = self.gains, self.task
        self._tabulate(t0, lambda tk, t: [tk.reference.value(t), tk.reference.caputo(t, g.q_chain)])
        x0 = np.asarray(x0, dtype=float)
        state = np.zeros(x0.shape[:-1] + (self.n_states,))
        params = self.params  # (k,), or (B, k) when stacked
        state[..., _LAM] = params[..., P_LAMBDA0 : P_LAMBDA0 + 4]
        state[..., 14:] = np.repeat(params[..., P_W0 : P_W0 + 4], self.n_nodes, axis=-1)
        if g.filter_init == "state":
            state[..., 0:6:2] = x0[..., 1:]
        else:
            for _ in range(4):
                _, _, signals = self.evaluate(t0, x0, state)
                state[..., 0:6:2] = signals["z"][..., :3]
        self._shape = state.shape
        lead = int(np.prod(state.shape[:-1], dtype=int))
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
        """Δ of the linearly implicit step for the filters (:func:`filter_solve_kernel`)."""
        d = np.array(delta.reshape((-1, self.n_states)))
        filter_solve_rows(d, np.ascontiguousarray(c0.reshape(d.shape)), np.atleast_2d(self.params))
        return d.ravel()

    def applied(self, u_applied, u_asked) -> None:
        """Keep u_a − u_asked for r_4's next step (module docstring); (B,) when stacked."""
        self._du = np.asarray(u_applied, dtype=float) - np.asarray(u_asked, dtype=float)

    def barrier(self) -> tuple[np.ndarray, np.ndarray]:
        """(k_b, v) of the last update."""
        return self.signals["kb"], self.signals["v"]
