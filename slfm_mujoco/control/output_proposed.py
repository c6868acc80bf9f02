"""The proposed design on the redefined output y = θ + λ x3 (``proposed_y``, BEAM.md §11).

The two-step backstepping of :mod:`slfm_mujoco.control.output` (its module docstring has
the equations: z_1, u, the filter of x_{2,d}, r_1, r_2, Λ_i, Ŵ_i), compiled as the four-step
design's (:mod:`slfm_mujoco.control.proposed`), with which it shares the stepping, the
filter's implicit step, the saturation input of r_2 and the barrier
(:class:`~slfm_mujoco.control.proposed.CommandFiltered`). Of the gains of the four-step
design it uses the first two entries of c, σ, Γ, γ, τ, Λ0, W0 and the first of β; ``form``
is not used. ``[proposed] output = "redefined"`` is a deprecated alias of it
(:func:`slfm_mujoco.control.resolve_alias`).

Notation: ``lam`` λ, ``kappa`` κ; packed state (:data:`STATE`) (φ_1, φ_2, r_1, r_2, Λ_1,
Λ_2, Ŵ_1, Ŵ_2); signals as the four-step design's (:data:`~slfm_mujoco.control.proposed.
SIGNAL`), entries 3-4 of S, v, x_d being x3 − x3_ref, x4 − x4_ref, x3, x4, x3_ref, x4_ref,
and of kb the monitored k_c3, k_c4.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from slfm_mujoco.control.kernel import PROPOSED_Y
from slfm_mujoco.control.layout import Layout
from slfm_mujoco.control.output import (
    MODEL,
    P_KAPPA,
    OutputTracker,
    check_output_gains,
    output_state,
    output_terms,
)
from slfm_mujoco.control.proposed import (
    SIG_KB,
    SIG_LAM,
    SIG_R,
    SIG_S,
    SIG_V,
    SIG_W,
    SIG_XD,
    SIG_Z,
    SIGNALS,
    CommandFiltered,
    ProposedGains,
    filter_pair_solve,
)
from slfm_mujoco.control.rbf import rbf_into
from slfm_mujoco.control.search import SearchDim
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.jit import njit


@dataclasses.dataclass(frozen=True)
class OutputProposedGains(ProposedGains):
    """The ``[proposed_y]`` table: the proposed design's gains, with λ and κ.

    The defaults are the four-step design's but for c, β, the orders of the filter and the
    adaptation and the filters' start, which are ``table1-beam``'s (BEAM.md §11: Table 1's
    c_1 = 400 breaches the barrier of y at once).
    """

    c: tuple[float, float, float, float] = (3.0, 30.0, 30.0, 30.0)
    """c_1, c_2 > 0, error feedback [1/s^q] (c_3, c_4 not used)."""
    beta: tuple[float, float, float] = (150.0, 150.0, 150.0)
    """β of the filter of x_{2,d} [1/s^q] (β_2, β_3 not used)."""
    q_filter: float | None = 0.9
    """Order of the filter's second state φ_2."""
    q_adapt: float | None = 0.8
    """Order of the adaptation laws of Λ_i and Ŵ_i."""
    filter_init: str = "state"
    """Filter start: ``state`` (φ_1(0) = ẏ(0)) or ``z`` (φ_1(0) = z_1(0))."""
    lam: float = 0.6
    """λ of y = θ + λ x3, in [0, 1) (BEAM.md §11)."""
    kappa: float = 12.0
    """κ ≥ 0, deflection damping κ (x3 − x3_ref) in z_1 [1/s]."""

    section: ClassVar[str] = "proposed_y"

    def __post_init__(self) -> None:
        super().__post_init__()
        check_output_gains(self.section, self.lam, self.kappa)
        if self.lyapunov != "barrier" or not self.saturation_compensation:
            raise ParameterError(
                f"{self.section}.lyapunov and {self.section}.saturation_compensation are "
                "switches of the four-step design (proposed) only; leave them at their defaults"
            )


PARAMS = Layout(
    *MODEL.fields,
    ("c", 2),
    ("beta", 1),
    ("gamma", 2),
    ("tau", 2),
    ("Gamma", 2),
    ("sigma", 2),
    ("xi", 1),
    ("eta", 1),
    ("varpi", 1),
    ("kc_mean", 4),
    ("kc_amp", 4),
    ("kc_freq", 1),
    ("Lambda0", 2),
    ("W0", 2),
    ("centers", None),  # (ι, 6), row by row
)
"""The kernel's per-sample parameters p: y's model (:data:`~slfm_mujoco.control.output.MODEL`),
c_i, β, γ_i, τ_i, Γ_i, σ_i, ξ, η, ϖ, k_c(t)'s mean, amplitude and ω, Λ_i(0), Ŵ_i(0), the RBF
centres."""
P_C, P_BETA, P_GAMMA, P_TAU, P_GAMMA_W, P_SIGMA = PARAMS.offset(
    "c", "beta", "gamma", "tau", "Gamma", "sigma"
)
P_XI, P_ETA, P_VARPI, P_KC_MEAN, P_KC_AMP, P_KC_FREQ, P_CENTERS = PARAMS.offset(
    "xi", "eta", "varpi", "kc_mean", "kc_amp", "kc_freq", "centers"
)
STATE = Layout(("phi", 2), ("r", 2), ("Lambda", 2), ("W", None))
"""The packed state y: (φ_1, φ_2) of the filter of x_{2,d}, r_i, Λ_i, Ŵ_i (ι each)."""
Y_PHI, Y_R, Y_LAM, Y_W = STATE.offset("phi", "r", "Lambda", "W")


@njit
def evaluate_kernel(t: float, x, y, p, ref, du: float, deriv, sig) -> float:
    """The torque u, D^q of the packed state and the signals of one sample (module docstring).

    x (4,), y (:data:`STATE`), p (:data:`PARAMS`), ref (y_r, D^q y_r, x3_ref, x4_ref) at t,
    du = u_a − u_asked [N·m]; writes deriv like y and sig (32,) (four-step layout).
    """
    nn = (y.size - Y_W) // 2
    centers = p[P_CENTERS : P_CENTERS + 6 * nn].reshape((nn, 6))
    out, rate, drift, b = output_terms(x, p)
    work = np.empty(20 + nn)
    x_d, s, v, kb = work[0:2], work[2:4], work[4:6], work[6:8]
    barrier, tanh, r, lam = work[8:10], work[10:12], work[12:14], work[14:16]
    net = work[16:18]
    inputs, features = np.empty(6), work[20:]
    x_d[0], x_d[1] = ref[0], y[Y_PHI]
    s[0], s[1] = out - ref[0], rate - y[Y_PHI]
    wave = np.sin(p[P_KC_FREQ] * t)
    for i in range(4):
        kc = p[P_KC_MEAN + i] + p[P_KC_AMP + i] * wave
        if i < 2:
            r[i], lam[i] = y[Y_R + i], y[Y_LAM + i]
            v[i] = s[i] - r[i]
            kb[i] = kc - abs(x_d[i] + r[i])
            barrier[i] = kb[i] ** 2 - v[i] ** 2
            tanh[i] = np.tanh(v[i] / p[P_VARPI])
        else:
            sig[SIG_KB + i] = kc
    inputs[0], inputs[1], inputs[2], inputs[3] = out, rate, x[2], x[3]
    inputs[4], inputs[5] = v[0], v[1]
    rbf_into(inputs, centers, p[P_ETA], features)
    for i in range(2):
        net[i] = 0.0
        for j in range(nn):
            net[i] += y[Y_W + i * nn + j] * features[j]
    phi1, phi2 = y[Y_PHI], y[Y_PHI + 1]
    beta, c0, c1 = p[P_BETA], p[P_C], p[P_C + 1]
    rho = barrier[1] / barrier[0]
    z1 = (
        -c0 * s[0]
        - s[0] / (2 * barrier[0])
        - lam[0] * tanh[0]
        - net[0]
        + ref[1]
        + p[P_KAPPA] * (x[2] - ref[2])
    )
    u = (
        -c1 * s[1]
        - rho * s[0]
        - s[1] / (2 * barrier[1])
        - lam[1] * tanh[1]
        - net[1]
        + beta * phi2
        - drift
    ) / b
    deriv[Y_PHI] = beta * phi2
    deriv[Y_PHI + 1] = -2 * p[P_XI] * beta * phi2 - beta * (phi1 - z1)
    deriv[Y_R] = -c0 * r[0] - r[0] / (2 * barrier[0]) + (r[1] + phi1 - z1)
    deriv[Y_R + 1] = -c1 * r[1] - rho * r[0] - r[1] / (2 * barrier[1]) + b * du
    for i in range(2):
        weight = v[i] / barrier[i]
        deriv[Y_LAM + i] = p[P_GAMMA + i] * weight * tanh[i] - p[P_TAU + i] * lam[i]
        norm = 0.0
        for j in range(nn):
            w = y[Y_W + i * nn + j]
            deriv[Y_W + i * nn + j] = p[P_GAMMA_W + i] * weight * features[j] - p[P_SIGMA + i] * w
            norm += w * w
        sig[SIG_W + i], sig[SIG_W + 2 + i] = np.sqrt(norm), 0.0
        sig[SIG_S + i], sig[SIG_V + i], sig[SIG_R + i] = s[i], v[i], r[i]
        sig[SIG_KB + i], sig[SIG_LAM + i], sig[SIG_XD + i] = kb[i], lam[i], x_d[i]
        sig[SIG_R + 2 + i] = sig[SIG_LAM + 2 + i] = sig[SIG_Z + 2 + i] = 0.0
        sig[SIG_S + 2 + i] = x[2 + i] - ref[2 + i]
        sig[SIG_V + 2 + i], sig[SIG_XD + 2 + i] = x[2 + i], ref[2 + i]
    sig[SIG_Z], sig[SIG_Z + 1] = z1, u
    return u


@njit
def filter_solve_kernel(delta, c0, p) -> None:
    """Δ of the linearly implicit step of the filter of x_{2,d}, in place, for one sample.

    As the four-step design's (:func:`~slfm_mujoco.control.proposed.filter_solve_kernel`)
    for its one filter (φ_1, φ_2), of β and ξ; every other state keeps its explicit step.
    """
    filter_pair_solve(delta, c0, Y_PHI, p[P_BETA], p[P_XI])


@njit
def update_rows(t: float, x, y, p, ref, du, deriv, sig, u) -> None:
    """:func:`evaluate_kernel` for B samples (leading axis B on every array)."""
    for b in range(x.shape[0]):
        u[b] = evaluate_kernel(t, x[b], y[b], p[b], ref[b], du[b], deriv[b], sig[b])


@njit
def filter_solve_rows(delta, c0, p) -> None:
    """:func:`filter_solve_kernel` for B samples, delta and c0 (B, n), in place."""
    for b in range(delta.shape[0]):
        filter_solve_kernel(delta[b], c0[b], p[b])


class OutputProposedController(OutputTracker, CommandFiltered):
    """The proposed design on y (module docstring), ``proposed_y``.

    Shapes: x (4,) and the packed state (n_states,); stacked runs go side by side
    (:class:`~slfm_mujoco.control.base.Sequential`).
    """

    name = "proposed_y"
    kernel_code = PROPOSED_Y
    kernel_signals = SIGNALS  # the four-step design's layout (proposed.SIGNAL)
    gains_type = OutputProposedGains
    rows = staticmethod(update_rows)
    solve_rows = staticmethod(filter_solve_rows)
    state_layout = STATE
    search_space = (  # the ranges of the grid of BEAM.md §11 (κ ≥ 0 of them)
        SearchDim("c[1]", 3.0, 20.0, log=True),
        SearchDim("c[2]", 20.0, 80.0, log=True),
        SearchDim("beta[1]", 60.0, 150.0, log=True),
        SearchDim("kappa", 0.0, 40.0),
    )

    def __init__(self, task, table=None, **options) -> None:
        super().__init__(task, table, **options)
        g, con = self.gains, task.constraints
        self.lam, self.kappa = g.lam, g.kappa
        self.n_nodes = len(g.centers)
        self.n_states = STATE.size + 2 * self.n_nodes
        self.params = PARAMS.pack(
            **self.model,
            c=g.c[:2],
            beta=g.beta[:1],
            gamma=g.gamma[:2],
            tau=g.tau[:2],
            Gamma=g.Gamma[:2],
            sigma=g.sigma[:2],
            xi=g.xi,
            eta=g.eta,
            varpi=g.varpi,
            kc_mean=con.mean,
            kc_amp=con.amplitude,
            kc_freq=con.frequency,
            Lambda0=g.Lambda0[:2],
            W0=g.W0[:2],
            centers=np.repeat(np.asarray(g.centers)[:, None], 6, axis=1),  # (ι, 6)
        )
        """The kernel's parameters (:data:`PARAMS`)."""

    def batch_key(self) -> tuple:
        """The shared key (:class:`~slfm_mujoco.control.proposed.CommandFiltered`), λ, κ."""
        return (*super().batch_key(), self.lam, self.kappa)

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Λ(0), Ŵ(0) of the gains, r(0) = 0; φ_1(0) = ẏ(0) (``state``) or z_1(0) (``z``)."""
        g = self.gains
        self._tabulate(
            t0,
            lambda tk, t: [
                self.y_r.value(t),
                self.y_r.caputo(t, g.q_chain),
                self.x3_ref.value(t),
                self.x3_ref.value(t, 1),
            ],
        )
        x0 = np.asarray(x0, dtype=float)
        state = np.zeros(self.n_states)
        state[STATE.slice("Lambda")] = self.params[PARAMS.slice("Lambda0")]
        state[STATE.slice("W")] = np.repeat(self.params[PARAMS.slice("W0")], self.n_nodes)
        if g.filter_init == "state":
            state[Y_PHI] = output_state(x0, self.lam)[1]
        else:
            state[Y_PHI] = self.evaluate(t0, x0, state)[2]["z"][0]
        self._start(t0, state)
