"""Reduced analytical models of the SLFM in the paper's coordinates x (eqs. 8-9).

Integer order (eq. 8, exact consequence of Lagrange's equations, eq. 6)::

    ẋ1 = x2
    ẋ2 = −(K_s/J_l) x3                       (= (ω2 − ω4) x3)
    ẋ3 = x4
    ẋ4 = ω1 (x2 − x4) − ω4 x3 − ω3 u

Fractional order (eq. 9 with the physically correct right-hand side), Caputo order q::

    D^q x = A x + B u + d(t)

Eq. 9 as printed writes the x2 row as x3 + f2(x3) with f2 = (ω2 − ω4 − 1) x3, which sums
to the same −(K_s/J_l) x3, but writes +ω3 u in the x4 row: the printed sign of u
contradicts eq. 6 and is not used here (see slfm_mujoco/DESIGN.md).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from slfm_mujoco.checks import check_positive
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.rig import RigParams

DisturbanceFn = Callable[[float], np.ndarray]
"""d(t) -> (d1, d2, d3, d4), added to D^q x (eq. 9)."""


def state_matrices(params: PlantParams) -> tuple[np.ndarray, np.ndarray]:
    """Return (A (4, 4), B (4,)) of ẋ = A x + B u in paper coordinates (eq. 8)."""
    p = params
    a = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, p.omega2 - p.omega4, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            p.drift_row,
        ]
    )
    b = np.array([0.0, 0.0, 0.0, -p.omega3])
    return a, b


def rig_state_matrices(params: PlantParams, rig: RigParams) -> tuple[np.ndarray, np.ndarray]:
    """(A (4, 4), B (4,)) of the rig's plant ẋ = A x + B v in paper coordinates.

    v is the actuator input: the torque [N·m], or for a ``dc_motor`` the voltage [V] whose
    torque is C1 v − C2 θ̇. In joint coordinates q = (θ, α) (eq. 6 with the rig's dampers)::

        M q̈ + D q̇ + K q = (1, 0) b v,   M = [[J_eq + J_l, J_l], [J_l, J_l]],
        D = diag(B_eq + C2, B_l),   K = diag(0, K_s),   b = C1 (dc_motor) or 1,

    B_l = 2 ζ_l √(K_s J_l) (:func:`slfm_mujoco.plant.model.link_damping`); C2 = 0 and b = 1
    for the torque actuators. Input limits and the delay are not in A, B. With C2 = B_l = 0
    and b = 1 this is eq. 8 (:func:`state_matrices`), which a test checks.
    """
    from slfm_mujoco.plant.model import link_damping  # here: the reduced models need no MuJoCo

    p = params
    dc = rig.actuator == "dc_motor"
    mass = np.array([[p.j_eq + p.j_l, p.j_l], [p.j_l, p.j_l]])
    damping = np.diag([p.b_eq + (rig.back_emf if dc else 0.0), link_damping(p, rig.link_damping)])
    stiffness = np.diag([0.0, p.k_s])
    inv = np.linalg.inv(mass)
    a_joint = np.block([[np.zeros((2, 2)), np.eye(2)], [-inv @ stiffness, -inv @ damping]])
    b_joint = np.concatenate([np.zeros(2), inv @ np.array([rig.motor_gain if dc else 1.0, 0.0])])
    # x = T η, η = (θ, α, θ̇, α̇): x1 = θ + α, x2 = θ̇ + α̇, x3 = α, x4 = α̇
    t = np.array(
        [[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    )
    return t @ a_joint @ np.linalg.inv(t), t @ b_joint


TIP_SHAPES = ("step", "pulse")
"""Shapes of the tip torque in time: a step from ``tip_start`` on, or a pulse of
``tip_duration`` from ``tip_start``."""


@dataclasses.dataclass(frozen=True)
class Disturbance:
    """d_i(t) = a_i sin(ω_i t + φ_i), i = 1..4, added to D^q x_i (eq. 9); Table 1 by default.

    Table 1: d = (0.05 sin πt, 0.03 cos πt, 0.02 sin t, 0.01 cos t).

    A torque τ_tip(t) [N·m] on the link at its tip (issue 31's robustness conditions) adds
    τ_tip/J_l to d2 and to d4: the link's equation J_l ẍ1 = −K_s x3 + τ_tip (x1 = θ + α is the
    link's own angle) gains it, the hub's J_eq θ̈ = ... does not, and ẍ3 = α̈ = ẍ1 − θ̈. On
    MuJoCo that is the generalized force (τ_tip, τ_tip) on (θ, α) of a torque on the link's
    body (``set_acceleration_disturbance``: M (d2 − d4, d4) with M's second column J_l (1, 1)).
    """

    amplitudes: tuple[float, float, float, float] = (0.05, 0.03, 0.02, 0.01)
    """a_i [rad/s^q for d1, d3; rad/s^(1+q) for d2, d4]."""
    frequencies: tuple[float, float, float, float] = (np.pi, np.pi, 1.0, 1.0)
    """ω_i [rad/s]."""
    phases: tuple[float, float, float, float] = (0.0, np.pi / 2, 0.0, np.pi / 2)
    """φ_i [rad]."""
    tip_torque: float = 0.0
    """τ_tip's size [N·m]; 0: none."""
    tip_shape: str = "step"
    """One of :data:`TIP_SHAPES`."""
    tip_start: float = 10.0
    """When τ_tip starts [s]."""
    tip_duration: float = 0.05
    """A pulse's length [s] (``pulse`` only)."""

    def __post_init__(self) -> None:
        if self.tip_shape not in TIP_SHAPES:
            raise ParameterError(
                f"disturbance.tip_shape must be one of {', '.join(TIP_SHAPES)}, "
                f"got {self.tip_shape!r}"
            )

    def tip(self, t: float | np.ndarray) -> np.ndarray:
        """τ_tip(t) [N·m] at time(s) t [s]: the step or pulse, on from its start (inclusive)."""
        t = np.asarray(t, dtype=float)
        on = t >= self.tip_start
        if self.tip_shape == "pulse":
            on &= t < self.tip_start + self.tip_duration
        return np.where(on, self.tip_torque, 0.0)

    def value(self, t: float | np.ndarray, j_l: float | None = None) -> np.ndarray:
        """d(t): (4,) at one time t [s], (4, n) at n times; the tip torque needs J_l [kg·m²]."""
        t = np.asarray(t, dtype=float)
        col = (slice(None),) + (None,) * t.ndim
        a, w, phi = (
            np.asarray(v, dtype=float)[col]
            for v in (self.amplitudes, self.frequencies, self.phases)
        )
        d = a * np.sin(w * t + phi)
        if self.tip_torque:
            if j_l is None:
                raise ParameterError("disturbance.tip_torque needs the plant's J_l")
            accel = self.tip(t) / j_l
            d[1] = d[1] + accel
            d[3] = d[3] + accel
        return d


TABLE1_DISTURBANCE = Disturbance()


def table1_disturbance(t: float) -> np.ndarray:
    """Table 1 disturbances (0.05 sin πt, 0.03 cos πt, 0.02 sin t, 0.01 cos t)."""
    return TABLE1_DISTURBANCE.value(t)


class ReducedModel:
    """D^q x = A x + B u + d(t): integer order for q = 1, Caputo order q otherwise.

    Args:
        params: Plant parameters.
        q: Order of the Caputo derivative, 0 < q <= 1 (1 gives eq. 8).
        disturbance: Optional d(t) [(4,)], added to the right-hand side (eq. 9).
    """

    def __init__(
        self,
        params: PlantParams | None = None,
        q: float = 1.0,
        disturbance: DisturbanceFn | None = None,
    ) -> None:
        self.params = params if params is not None else PlantParams()
        q = check_positive("q", q)
        if q > 1.0:
            raise ParameterError(f"q must be in (0, 1], got {q:g}")
        self.q = q
        self.disturbance = disturbance
        self.a, self.b = state_matrices(self.params)

    def dynamics(self, t: float, x: np.ndarray, u: float) -> np.ndarray:
        """Right-hand side f(t, x, u) of D^q x = f [(4,)], usable by ``solve_ivp`` for q = 1."""
        dx = self.a @ x + self.b * u
        if self.disturbance is not None:
            dx = dx + self.disturbance(t)
        return dx


def integer_model(
    params: PlantParams | None = None, disturbance: DisturbanceFn | None = None
) -> ReducedModel:
    """The integer-order reduced model (eq. 8)."""
    return ReducedModel(params, 1.0, disturbance)


def fractional_model(
    params: PlantParams | None = None, q: float = 0.9, disturbance: DisturbanceFn | None = None
) -> ReducedModel:
    """The fractional-order reduced model (eq. 9, corrected), default q = 0.9 (Table 1)."""
    return ReducedModel(params, q, disturbance)


def van_loan(a: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(e^{A dt}, ∫_0^dt e^{A s} ds), both from one exponential of [[A, I], [0, 0]] dt."""
    n = a.shape[0]
    aug = np.zeros((2 * n, 2 * n))
    aug[:n, :n], aug[:n, n:] = a, np.eye(n)
    from scipy.linalg import expm

    e = expm(aug * check_positive("dt", dt))
    return e[:n, :n], e[:n, n:]


def zoh_matrices(params: PlantParams, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretization with torque held over each step: x⁺ = Φ x + Γ u.

    Φ = e^{A dt}, Γ = ∫_0^dt e^{A s} ds B (:func:`van_loan`).
    """
    a, b = state_matrices(params)
    phi, integral = van_loan(a, dt)
    return phi, integral @ b


def exact_response(params: PlantParams, x0: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """Exact states (4, n+1) at t_k = k dt under torques u[k] held on [t_k, t_{k+1})."""
    phi, gamma = zoh_matrices(params, dt)
    u = np.asarray(u, dtype=float)
    x = np.empty((4, u.size + 1))
    x[:, 0] = x0
    for k, uk in enumerate(u):
        x[:, k + 1] = phi @ x[:, k] + gamma * uk
    return x
