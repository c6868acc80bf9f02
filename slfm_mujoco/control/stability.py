"""Linear stability of the closed loop: Jacobian at the origin and fractional criteria.

The closed loop (plant x, 4 states, plus the controller's fractional states ξ) is
linearized at the equilibrium of a zero reference without disturbances (x = 0, ξ = 0;
k_bi = k_ci(0)) by central differences of its right-hand side. Its stability is then:

- **Matignon** (1996) for a commensurate order q: D^q X = J X is asymptotically stable iff
  every eigenvalue satisfies |arg λ| > qπ/2.
- **Mixed orders** (integer plant with a fractional controller, or the controller's own
  orders q_chain, q_filter, q_adapt apart; :func:`closed_loop_orders`): D^{α_i} X_i = (J X)_i is
  stable iff Δ(s) = det(diag(s^{α_i}) − J) has no zero with Re s ≥ 0 on the principal
  sheet (Deng, Li, Guo 2007, "Stability analysis of linear fractional differential system
  with multiple time delays", Nonlinear Dyn. 48). The zeros are counted by the argument
  principle along the imaginary axis.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from slfm_mujoco.control.base import Task
from slfm_mujoco.control.proposed import ProposedController
from slfm_mujoco.control.reference import Reference
from slfm_mujoco.plant.reduced import state_matrices


def _quiet(task: Task) -> Task:
    """The task with a zero reference, whose equilibrium is x = 0, ξ = 0."""
    return dataclasses.replace(task, reference=Reference((0.0,), (1.0,)))


def closed_loop_jacobian(
    task: Task, table: dict | None = None, eps: float = 1e-7, **options
) -> np.ndarray:
    """J of the closed loop [x; ξ] with the proposed controller, shape (4 + n_ξ, 4 + n_ξ).

    ``table`` is the controller's gain table, ``options`` override single gains.
    """
    ctrl = ProposedController(_quiet(task), table, **options)
    ctrl.reset(0.0, np.zeros(4))
    a, b = state_matrices(task.plant)
    n = 4 + ctrl.n_states

    def rhs(state: np.ndarray) -> np.ndarray:
        x, xi = state[:4], state[4:]
        u, deriv, _ = ctrl.evaluate(0.0, x, xi)
        return np.concatenate((a @ x + b * u, deriv))

    jac = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = eps
        jac[:, j] = (rhs(e) - rhs(-e)) / (2 * eps)
    return jac


def matignon_margin(jac: np.ndarray, q: float) -> float:
    """Min |arg λ| − qπ/2 over the eigenvalues [rad]; > 0 means stable (Matignon)."""
    return float(np.min(np.abs(np.angle(np.linalg.eigvals(jac)))) - q * np.pi / 2)


def unstable_roots_mixed(
    jac: np.ndarray, orders: np.ndarray, w_max: float = 1e6, n_points: int = 20001
) -> int:
    """Number of zeros of det(diag(s^α) − J) in Re s ≥ 0, by the argument principle.

    The contour runs down the imaginary axis from i w_max to −i w_max and back along the
    right half circle, where Δ(s) ≈ s^{Σα} adds Σα·π to the argument.
    """
    orders = np.asarray(orders, dtype=float)
    w = np.logspace(-6, np.log10(w_max), n_points)
    s = np.concatenate((1j * w[::-1], -1j * w))
    phase = np.empty(s.size)
    for k, sk in enumerate(s):
        sign, _ = np.linalg.slogdet(np.diag(sk**orders) - jac)
        phase[k] = np.angle(sign)
    change = np.sum(np.angle(np.exp(1j * np.diff(phase))))
    return int(round((change + np.pi * orders.sum()) / (2 * np.pi)))


def closed_loop_orders(task: Task, table: dict | None = None, **options) -> np.ndarray:
    """Caputo order of each state of [x; ξ] [(4 + n_ξ,)].

    The plant's order for x, then the controller's (:meth:`ProposedController.state_orders`:
    q_chain, q_filter, q_adapt).
    """
    ctrl = ProposedController(_quiet(task), table, **options)
    return np.concatenate((np.full(4, task.plant_order), ctrl.state_orders()))


def predict_stable(task: Task, table: dict | None = None, **options) -> bool:
    """Linear prediction for the proposed controller on a plant of order task.plant_order.

    Matignon when every state has one order, the argument principle otherwise.
    """
    jac = closed_loop_jacobian(task, table, **options)
    orders = closed_loop_orders(task, table, **options)
    if np.all(orders == orders[0]):
        return matignon_margin(jac, float(orders[0])) > 0
    return unstable_roots_mixed(jac, orders) == 0
