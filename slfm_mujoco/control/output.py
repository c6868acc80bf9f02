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

each again a sum of sines (:func:`output_references`). What every design on y shares is
here: y and ÿ's model (:func:`output_terms`, compiled, and :class:`OutputTracker`), the
references; the designs are ``proposed_y`` (:mod:`~slfm_mujoco.control.output_proposed`),
``dsc_y``, ``smc_y`` and ``lqr_y`` (``output_dsc``, ``output_smc``, ``output_lqr``). The
backstepping of
:mod:`slfm_mujoco.control.proposed` runs two steps on y, i = 1, 2 (S_1 = y − y_r,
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

Notation: ``lam`` λ, ``kappa`` κ.
"""

from __future__ import annotations

import numpy as np

from slfm_mujoco.checks import check_finite
from slfm_mujoco.control.kernel import KernelController
from slfm_mujoco.control.layout import Layout
from slfm_mujoco.control.reference import Reference
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.jit import njit

MODEL = Layout(("lam", 1), ("kappa", 1), ("g2", 1), ("omega1", 1), ("omega3", 1), ("omega4", 1))
"""The first fields of every parameter layout on y: λ, κ [1/s], g2 = K_s/J_l [1/s²], ω1,
ω3, ω4 of the lumped model (eq. 8)."""
P_LAM, P_KAPPA, P_G2, P_OMEGA1, P_OMEGA3, P_OMEGA4 = MODEL.offset(
    "lam", "kappa", "g2", "omega1", "omega3", "omega4"
)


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


@njit
def output_terms(x, p) -> tuple[float, float, float, float]:
    """(y, ẏ, f, b) of one sample x (4,) with p's :data:`MODEL` fields (module docstring).

    y = x1 − (1 − λ) x3 [rad], ẏ [rad/s], and ÿ = f + b u on the lumped model:
    f = −g2 x3 − (1 − λ) f4(x) [rad/s²], b = (1 − λ) ω3 [1/(kg·m²)].
    """
    lam = p[P_LAM]
    f4 = p[P_OMEGA1] * (x[1] - x[3]) - p[P_OMEGA4] * x[2]
    return (
        x[0] - (1 - lam) * x[2],
        x[1] - (1 - lam) * x[3],
        -p[P_G2] * x[2] - (1 - lam) * f4,
        (1 - lam) * p[P_OMEGA3],
    )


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
    """What the designs on y = θ + λ x3 share (BEAM.md §12): y's model and references."""

    tracks = "redefined"

    def __init__(self, task, table=None, **options) -> None:
        super().__init__(task, table, **options)
        g, p = self.gains, task.plant
        self.model = {
            "lam": g.lam,
            "kappa": g.kappa,
            "g2": p.link_gain,
            "omega1": p.omega1,
            "omega3": p.omega3,
            "omega4": p.omega4,
        }
        """The :data:`MODEL` fields of the kernel's parameters."""
        self.b_y = (1 - g.lam) * p.omega3
        """b of ÿ = f + b u [1/(kg·m²)]."""
        self.y_r, self.x3_ref = output_references(task.reference, g.lam, p.link_gain)

    def drift(self, x: np.ndarray) -> float:
        """f(x) = −g2 x3 − (1 − λ) f4(x) of ÿ = f + b u [rad/s²] (:func:`output_terms`)."""
        p = MODEL.pack(**self.model)
        return float(output_terms(np.asarray(x, dtype=float), p)[2])
