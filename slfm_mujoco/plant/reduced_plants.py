"""The reduced models as plants of the closed loop, stepped like MuJoCo.

Every plant offers the interface of :class:`~slfm_mujoco.plant.mujoco_plant.MujocoPlant`:
``timestep``, ``time``, ``reset(x0)``, ``set_torque(u)``, ``applied_torque()``,
``set_disturbance(d)``, ``step(n)``, ``x``, ``qpos``, ``warnings()``.

Disturbances d(t) = (d1, d2, d3, d4) of eq. 9 are held over each control period. The
reduced plants add all four to D^q x. On the MuJoCo plants only d2 and d4 have a physical
meaning (accelerations, applied as joint forces M q̈_d); d1 and d3 would add velocity to a
kinematic identity (ẋ1 = x2, ẋ3 = x4), so MuJoCo does not apply them (DESIGN.md).
"""

from __future__ import annotations

import numpy as np

from slfm_mujoco.checks import check_positive
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.jit import njit
from slfm_mujoco.plant.coordinates import paper_to_joint
from slfm_mujoco.plant.friction import at_rest, holds, resting_torque, sliding_torque
from slfm_mujoco.plant.interface import FRACTIONAL, INTEGER, PlantArrays, placeholder_arrays
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.reduced import state_matrices, van_loan


@njit
def exact_steps(phi, gamma, b, u: float, d, x, n: int) -> None:
    """N exact steps x ← Φ x + Γ (B u + d) of the integer model, x (4,) in place."""
    gu, forcing, nxt = np.empty(4), np.empty(4), np.empty(4)
    for i in range(4):
        gu[i] = b[i] * u + d[i]
    for i in range(4):
        acc = 0.0
        for j in range(4):
            acc += gamma[i, j] * gu[j]
        forcing[i] = acc
    for _ in range(n):
        for i in range(4):
            acc = 0.0
            for j in range(4):
                acc += phi[i, j] * x[j]
            nxt[i] = acc + forcing[i]
        x[:] = nxt


@njit
def friction_steps(a, phi, gamma, b, u: float, d, x, n: int, f_c, f_s, state) -> None:
    """N exact steps of :func:`exact_steps` with the hub's dry friction τ_f held over each.

    τ_f follows ``plant/friction.py`` on the hub rate θ̇ = x2 − x4; at rest θ̇ is set to 0
    (x2 = x4) and the drive is θ̈/(b2 − b4) of ẋ = A x + B u + d, b2 − b4 = ω3 = 1/J_eq.
    ``state`` = (the last step's starting rate, 1 if the hub stuck over it), in place.
    """
    gain = b[1] - b[3]
    for _ in range(n):
        rate = x[1] - x[3]
        if at_rest(rate, state[0], state[1] != 0.0):
            x[1] = x[3]
            rate = 0.0
            acc = gain * u + d[1] - d[3]
            for j in range(4):
                acc += (a[1, j] - a[3, j]) * x[j]
            tau = resting_torque(acc / gain, f_c, f_s)
            state[1] = 1.0 if holds(acc / gain, f_c, f_s) else 0.0
        else:
            tau = sliding_torque(rate, f_c)
            state[1] = 0.0
        exact_steps(phi, gamma, b, u + tau, d, x, 1)
        state[0] = rate


@njit
def linear_rhs(a, forcing, y, out) -> bool:
    """The right-hand side A y + forcing (eq. 9, u and d held) into out; False if not finite."""
    total = 0.0
    for i in range(4):
        acc = 0.0
        for j in range(4):
            acc += a[i, j] * y[j]
        out[i] = acc + forcing[i]
        total += out[i]
    return np.isfinite(total)


class IntegerPlant:
    """The integer-order reduced model (eq. 8), stepped exactly.

    x⁺ = e^{A h} x + Γ (B u + d), Γ = ∫_0^h e^{As} ds: exact for the torque and the
    disturbance held as they were set (the closed loop sets both once per control period).
    """

    def __init__(self, params: PlantParams, timestep: float) -> None:
        self.params = params
        self._dt = check_positive("timestep", timestep)
        self._a, self._b = state_matrices(params)
        self._phi, self._gamma = van_loan(self._a, self._dt)
        self.reset()

    timestep = property(lambda self: self._dt, doc="Step [s].")
    time = property(lambda self: self._t, doc="Time [s].")
    x = property(lambda self: self._x.copy(), doc="State (x1, x2, x3, x4), a copy.")
    qpos = property(lambda self: paper_to_joint(self._x)[:2], doc="(θ, α) [rad].")

    def reset(self, x0: np.ndarray | None = None, time: float = 0.0) -> None:
        """Reset to x0 (zeros by default) at ``time``, with no torque and no disturbance."""
        self._x = np.zeros(4) if x0 is None else np.array(x0, dtype=float).reshape(4)
        self._t = time
        self._u = 0.0
        self._d = np.zeros(4)
        self._friction = np.array([self._x[1] - self._x[3], 0.0])  # rate, stuck

    def set_torque(self, u: float) -> None:
        """Hold u [N·m]."""
        self._u = float(u)

    def applied_torque(self) -> float:
        """The held torque [N·m] (an ideal actuator: any torque, as commanded)."""
        return self._u

    def set_disturbance(self, d: np.ndarray) -> None:
        """Hold d = (d1, d2, d3, d4) added to ẋ."""
        self._d = np.ascontiguousarray(d, dtype=float)

    def step(self, n: int = 1) -> None:
        """Advance n steps (with the hub's dry friction, :func:`friction_steps`, if any)."""
        p = self.params
        if p.has_friction:
            friction_steps(
                self._a,
                self._phi,
                self._gamma,
                self._b,
                self._u + p.hub_bias,
                self._d,
                self._x,
                n,
                p.friction,
                p.breakaway,
                self._friction,
            )
        else:
            u = self._u + p.hub_bias
            exact_steps(self._phi, self._gamma, self._b, u, self._d, self._x, n)
        self._t += n * self._dt

    def warnings(self) -> int:
        """No solver warnings exist here."""
        return 0

    def engine_arrays(self) -> PlantArrays:
        """The state x (live), B, Φ, Γ and A (``PlantArrays.mat``)."""
        p = self.params
        mat = np.zeros((14, 5))
        mat[1, :4], mat[2:6, :4], mat[6:10, :4], mat[10:14, :4] = (
            self._b,
            self._phi,
            self._gamma,
            self._a,
        )
        fric = np.array([p.friction, p.breakaway, 1.0, p.hub_bias])
        return placeholder_arrays(INTEGER, self._dt, p.hub_load, fric, x=self._x, mat=mat)

    def engine_sync(self, steps: int) -> None:
        """Move the clock by ``steps`` steps."""
        self._t += steps * self._dt


class FractionalPlant:
    """The fractional-order reduced model D^q x = A x + B u + d (eq. 9, corrected).

    Stepped by the fractional core's PECE method
    (:class:`~slfm_mujoco.fractional.caputo.CaputoStepper`) at the physics step, with u and
    d held between updates.
    """

    def __init__(
        self, params: PlantParams, q: float, timestep: float, t_end: float, method: str = "fast"
    ) -> None:
        if params.hub_load:
            raise ParameterError(
                "plant.friction, plant.breakaway and plant.hub_bias need an integer-order "
                "plant (mujoco, integer or beam): the switch law of the hub's dry friction "
                "resets the hub rate, which a Caputo memory cannot take; set them to 0 on the "
                "fractional plant"
            )
        self.params = params
        self.q = q
        self._dt = check_positive("timestep", timestep)
        self._a, self._b = state_matrices(params)
        self._t_end = t_end
        self._method = method
        self._forcing = np.zeros(4)
        self.reset()

    timestep = property(lambda self: self._dt, doc="Step [s].")
    time = property(lambda self: self._stepper.t, doc="Time [s].")
    x = property(lambda self: self._stepper.y, doc="State (x1, x2, x3, x4), a copy.")
    qpos = property(lambda self: paper_to_joint(self._stepper.y)[:2], doc="(θ, α) [rad].")

    def _rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        out = np.empty(4)
        linear_rhs(self._a, self._forcing, x, out)
        return out

    def reset(self, x0: np.ndarray | None = None, time: float = 0.0) -> None:
        """Reset to x0 (zeros by default) at ``time``; the memory starts there."""
        x0 = np.zeros(4) if x0 is None else np.asarray(x0, dtype=float)
        self._u, self._d = 0.0, np.zeros(4)
        self._forcing = np.zeros(4)
        from slfm_mujoco.fractional.caputo import CaputoStepper

        self._stepper = CaputoStepper(
            self._rhs,
            time,
            x0,
            self.q,
            self._dt,
            method=self._method,
            t_end=time + self._t_end + 2 * self._dt,
        )

    def set_torque(self, u: float) -> None:
        """Hold u [N·m]."""
        self._u = float(u)
        self._forcing = self._b * self._u + self._d

    def applied_torque(self) -> float:
        """The held torque [N·m] (an ideal actuator: any torque, as commanded)."""
        return self._u

    def set_disturbance(self, d: np.ndarray) -> None:
        """Hold d = (d1, d2, d3, d4) added to D^q x."""
        self._d = np.asarray(d, dtype=float)
        self._forcing = self._b * self._u + self._d

    def step(self, n: int = 1) -> None:
        """Advance n steps."""
        for _ in range(n):
            self._stepper.step()

    def warnings(self) -> int:
        """No solver warnings exist here."""
        return 0

    def engine_arrays(self) -> PlantArrays:
        """The stepper's state y (live) and memory, c0, B and A (``PlantArrays.mat``)."""
        y, mem, c0 = self._stepper.engine_arrays()
        mat = np.zeros((14, 5))
        mat[0, 4], mat[1, :4], mat[2:6, :4] = c0, self._b, self._a
        return placeholder_arrays(
            FRACTIONAL,
            self._dt,
            False,
            np.zeros(4),
            x=y,
            mat=mat,
            mem_dims=mem.dims,
            mem_weights=mem.weights,
            mem_fold=mem.fold,
            mem_state=mem.state,
        )

    def engine_sync(self, steps: int) -> None:
        """Count ``steps`` PECE steps made on the stepper's memory."""
        self._stepper.count(steps)
