"""The proposed design on a redefined output y_λ = θ + λ x3, for the distributed link.

On the N-segment beam the transfer u → tip angle x1 has right-half-plane zeros (BEAM.md
§10), so the paper's four-step chain, which inverts u → x1, cannot hold it. As in the
output redefinition for flexible links (Wang and Vidyasagar, "Passive control of a stiff
flexible link", IJRR 11, 1992: outputs between hub and tip), the controller tracks

    y = θ + λ x3 = x1 − (1 − λ) x3,   ẏ = x2 − (1 − λ) x4,   0 ≤ λ < λ*,

whose zeros stay in the left half-plane for λ below a critical λ* (≈ 0.75 for the Table 1
beam; BEAM.md §11 measures it). On the lumped model (eq. 8) y has relative degree 2:

    ÿ = ẋ2 − (1 − λ) ẋ4 = f(x) + b u,   f = −g2 x3 − (1 − λ) f4(x),   b = (1 − λ) ω3,

g2 = K_s/J_l, f4 = ω1 (x2 − x4) − ω4 x3. The reference of y is the lumped model's inverse of
the tip reference y_d (x3_ref = −ÿ_d/g2, so θ_ref + λ x3_ref puts the tip on y_d):

    y_r = y_d + (1 − λ) ÿ_d/g2,   x3_ref = −ÿ_d/g2,   x4_ref = −y⃛_d/g2,

each again a sum of sines (:func:`output_references`). The backstepping of
:mod:`slfm_mujoco.control.proposed` then runs two steps, i = 1, 2 (S_1 = y − y_r,
S_2 = ẏ − x_{2,d}, B_i = k_bi² − v_i², ρ = B_2/B_1):

    z_1 = −c_1 S_1 − S_1/(2 B_1) − Λ_1 tanh(v_1/ϖ) − Ŵ_1ᵀΦ + D^q y_r + κ (x3 − x3_ref)
    u   = (1/b) [−c_2 S_2 − ρ S_1 − S_2/(2 B_2) − Λ_2 tanh(v_2/ϖ) − Ŵ_2ᵀΦ + β φ_2 − f(x)]

with the fractional command filter of x_{2,d} (eq. 17: φ̇_1 = β φ_2,
D^{q_f} φ_2 = −2ξβ φ_2 − β (φ_1 − z_1)), the compensating signals r_i, the adaptation laws of
Λ_i and Ŵ_i of order q_adapt and the saturation compensation on r_2, as in the four-step
design. The term κ (x3 − x3_ref) is new: on y alone the remaining (zero) dynamics of x3
oscillate at ω_s/√(1 − λ) with only the structural damping; asking the hub for the rate
κ x3 makes θ̈ ≈ κ ẋ3, a damper on the deflection (BEAM.md §11). The barrier functions hold
y and ẏ; x3 and x4 are not in the chain, so they have no barrier term: their bounds
k_c3, k_c4 are monitored (``kb``, ``v`` entries 3-4 are k_c3, k_c4 and x3, x4), and held by
the damping, which the linearization shows (``scripts/beam_linear.py --output``).

Notation: ``lam`` λ, ``kappa`` κ; packed state (φ_1, φ_2, r_1, r_2, Λ_1, Λ_2, Ŵ_1, Ŵ_2).
"""

from __future__ import annotations

import numpy as np

from slfm_mujoco.checks import check_finite
from slfm_mujoco.control.kernel import KernelController
from slfm_mujoco.control.proposed import ProposedController
from slfm_mujoco.control.rbf import rbf_vector
from slfm_mujoco.control.reference import Reference
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.fractional.caputo import MixedStepper

_PHI1, _PHI2, _R, _LAM = 0, 1, slice(2, 4), slice(4, 6)
"""Packed state layout; Ŵ_1, Ŵ_2 follow from index 6, ι each."""


def check_output_gains(section: str, lam: float, kappa: float) -> None:
    """One-line errors for λ outside [0, 1) or κ < 0 of table ``section``."""
    if not 0 <= check_finite(f"{section}.lam", lam) < 1:
        raise ParameterError(f"{section}.lam must be in [0, 1), got {lam!r}")
    if check_finite(f"{section}.kappa", kappa) < 0:
        raise ParameterError(f"{section}.kappa must be >= 0, got {kappa!r}")


def output_state(x: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """(y, ẏ) [rad, rad/s] of x (..., 4): y = x1 − (1 − λ) x3, ẏ = x2 − (1 − λ) x4."""
    x = np.asarray(x, dtype=float)
    return x[..., 0] - (1 - lam) * x[..., 2], x[..., 1] - (1 - lam) * x[..., 3]


def output_references(reference: Reference, lam: float, g2: float) -> tuple[Reference, Reference]:
    """(y_r, x3_ref) as sine series: y_d + (1 − λ) ÿ_d/g2 and −ÿ_d/g2 [rad], g2 [1/s²].

    Each term a sin ωt of y_d has ÿ_d = −a ω² sin ωt, so both are sums of the same sines.
    """
    w = np.asarray(reference.frequencies, dtype=float)
    a = np.asarray(reference.amplitudes, dtype=float)
    y_r = Reference(tuple(a * (1 - (1 - lam) * w**2 / g2)), reference.frequencies)
    x3_ref = Reference(tuple(a * w**2 / g2), reference.frequencies)
    return y_r, x3_ref


class OutputTracker(KernelController):
    """What the baselines on y = θ + λ x3 share (BEAM.md §12): y's input gain, references, drift."""

    tracks = "redefined"

    def __init__(self, task, table=None, **options) -> None:
        super().__init__(task, table, **options)
        g, p = self.gains, task.plant
        self.b_y = (1 - g.lam) * p.omega3
        """b of ÿ = f + b u [1/(kg·m²)]."""
        self.y_r, self.x3_ref = output_references(task.reference, g.lam, p.link_gain)

    def drift(self, x: np.ndarray) -> float:
        """f(x) = −g2 x3 − (1 − λ) f4(x) of ÿ = f + b u [rad/s²]."""
        p = self.task.plant
        return -p.link_gain * x[2] - (1 - self.gains.lam) * p.f4(x)


class OutputProposedController(ProposedController):
    """The proposed design on y_λ (module docstring); built for ``output = "redefined"``.

    Shapes: x (4,) and the packed state (n_states,); stacked runs go side by side
    (:class:`~slfm_mujoco.control.base.Sequential`).
    """

    batched = ()
    search_space = ()

    def __init__(self, task, table=None, **options) -> None:
        super().__init__(task, table, **options)
        g, p = self.gains, task.plant
        self.lam, self.kappa = g.lam, g.kappa
        self.b_y = (1 - g.lam) * p.omega3
        """b of ÿ = f + b u [1/(kg·m²)]."""
        self._g2 = p.link_gain
        self.y_r, self.x3_ref = output_references(task.reference, g.lam, p.link_gain)
        self.centers = np.repeat(np.asarray(g.centers)[:, None], 6, axis=1)  # (ι, 6)
        self.n_states = 6 + 2 * self.n_nodes

    def state_orders(self) -> np.ndarray:
        """Caputo orders (n_states,): φ_1, r_i of q_chain, φ_2 of q_filter, Λ, Ŵ q_adapt."""
        g = self.gains
        orders = np.full(self.n_states, g.q_adapt)
        orders[[_PHI1, 2, 3]] = g.q_chain
        orders[_PHI2] = g.q_filter
        return orders

    def batch_key(self) -> tuple:
        """As the four-step design's, with λ and κ."""
        return (*super().batch_key(), self.lam, self.kappa)

    def drift(self, x: np.ndarray) -> float:
        """f(x) = −g2 x3 − (1 − λ) f4(x) of ÿ = f + b u [rad/s²] (module docstring)."""
        return -self._g2 * x[2] - (1 - self.lam) * self.task.plant.f4(x)

    def evaluate(self, t: float, x: np.ndarray, state: np.ndarray, du=0.0):
        """Torque u, D^q of the packed state and the signals at (t, x, state); x (4,).

        Pure (gains and reference only), so the linearization can differentiate it.
        Signals are (4,) like the four-step design's: entries 3-4 of S, v, x_d are
        x3 − x3_ref, x4 − x4_ref, x3_ref, x4_ref, and of kb the monitored k_c3, k_c4.
        """
        g, nn = self.gains, self.n_nodes
        x = np.asarray(x, dtype=float)
        y, yd = output_state(x, self.lam)
        ref = self._lookup(t)  # (y_r, D^q y_r, x3_ref, x4_ref)
        kc = self.task.constraints.kc(t)
        beta, xi, varpi = g.beta[0], g.xi, g.varpi
        phi1, phi2 = state[_PHI1], state[_PHI2]
        r, lam_ = state[_R], state[_LAM]
        w = state[6:].reshape(2, nn)
        x_d = np.array([ref[0], phi1])
        s = np.array([y - ref[0], yd - phi1])
        v = s - r
        kb = kc[:2] - np.abs(x_d + r)
        bar = kb**2 - v**2
        tanh = np.tanh(v / varpi)
        features = rbf_vector(np.array([y, yd, x[2], x[3], v[0], v[1]]), self.centers, g.eta)
        net = w @ features
        c = g.c
        rho = bar[1] / bar[0]
        z1 = (
            -c[0] * s[0]
            - s[0] / (2 * bar[0])
            - lam_[0] * tanh[0]
            - net[0]
            + ref[1]
            + self.kappa * (x[2] - ref[2])
        )
        u = (
            -c[1] * s[1]
            - rho * s[0]
            - s[1] / (2 * bar[1])
            - lam_[1] * tanh[1]
            - net[1]
            + beta * phi2
            - self.drift(x)
        ) / self.b_y
        deriv = np.empty(self.n_states)
        deriv[_PHI1] = beta * phi2
        deriv[_PHI2] = -2 * xi * beta * phi2 - beta * (phi1 - z1)
        deriv[2] = -c[0] * r[0] - r[0] / (2 * bar[0]) + (r[1] + phi1 - z1)
        deriv[3] = -c[1] * r[1] - rho * r[0] - r[1] / (2 * bar[1]) + self.b_y * du
        weight = v / bar
        deriv[_LAM] = np.asarray(g.gamma[:2]) * weight * tanh - np.asarray(g.tau[:2]) * lam_
        deriv[6:] = (
            np.asarray(g.Gamma[:2])[:, None] * weight[:, None] * features[None, :]
            - np.asarray(g.sigma[:2])[:, None] * w
        ).ravel()
        x3_ref, x4_ref = ref[2], ref[3]
        signals = {
            "S": np.array([s[0], s[1], x[2] - x3_ref, x[3] - x4_ref]),
            "v": np.array([v[0], v[1], x[2], x[3]]),
            "r": np.array([r[0], r[1], 0.0, 0.0]),
            "kb": np.array([kb[0], kb[1], kc[2], kc[3]]),
            "Lambda": np.array([lam_[0], lam_[1], 0.0, 0.0]),
            "W_norm": np.array([*np.linalg.norm(w, axis=1), 0.0, 0.0]),
            "x_d": np.array([x_d[0], x_d[1], x3_ref, x4_ref]),
            "z": np.array([z1, u, 0.0, 0.0]),
        }
        return float(u), deriv, signals

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Λ(0), Ŵ(0) of the gains, r(0) = 0; φ_1(0) = ẏ(0) (``state``) or z_1(0) (``z``)."""
        g, task = self.gains, self.task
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
        state[_LAM] = g.Lambda0[:2]
        state[6:] = np.repeat(np.asarray(g.W0[:2]), self.n_nodes)
        if g.filter_init == "state":
            state[_PHI1] = output_state(x0, self.lam)[1]
        else:
            state[_PHI1] = self.evaluate(t0, x0, state)[2]["z"][0]
        self.stepper = MixedStepper(
            t0,
            state,
            self.state_orders(),
            task.control_period,
            method=task.method,
            t_end=t0 + task.t_end + 2 * task.control_period,
        )
        self.signals = {}
        self._du = 0.0

    def update(self, t: float, x: np.ndarray) -> np.ndarray | float:
        """u(t) from x(t); advance the filter, r, Λ, Ŵ one control period."""
        u, deriv, self.signals = self.evaluate(t, x, self._states(), self._du)
        self._du = 0.0
        solve = self._filter_solve if self.gains.filter_step == "implicit" else None
        return self._advance(np.asarray(u), deriv, solve)

    def _filter_solve(self, delta: np.ndarray, c0: np.ndarray) -> np.ndarray:
        """Δ of the linearly implicit step of the filter's own linear part (2×2)."""
        g = self.gains
        beta, e1, e2 = g.beta[0], delta[_PHI1], delta[_PHI2]
        c1, c2 = c0[_PHI1], c0[_PHI2]
        diag = 1.0 + 2.0 * c2 * g.xi * beta
        det = diag + c1 * c2 * beta**2
        out = np.array(delta)
        out[_PHI1] = (diag * e1 + c1 * beta * e2) / det
        out[_PHI2] = (e2 - c2 * beta * e1) / det
        return out
