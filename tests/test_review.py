"""Issue 10, item 7 (code review): each finding as a test that failed before its fix."""

import numpy as np
import pytest

from slfm_mujoco.control.stability import closed_loop_orders, predict_stable
from slfm_mujoco.plant.mujoco_plant import MujocoPlant
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.reduced import state_matrices, van_loan, zoh_matrices
from slfm_mujoco.plant.reduced_plants import IntegerPlant
from slfm_mujoco.sim.closed_loop import run_one
from slfm_mujoco.sim.scenario import load_scenario

X0 = np.array([0.2, 0.1, 0.15, 0.05])


class _StateFeedback:
    """u = −K x at each control update: the smallest controller run_one accepts."""

    def __init__(self, k: np.ndarray) -> None:
        self.k, self.signals = np.asarray(k, float), {}

    def barrier(self) -> None:
        return None

    def applied(self, u_applied: float, u_asked: float) -> None:
        pass

    def reset(self, t0: float, x0: np.ndarray) -> None:
        pass

    @classmethod
    def stack(cls, controllers):
        """A batch of one (run_one): the controller itself, fed x of shape (1, 4)."""
        return controllers[0]

    def update(self, t: float, x: np.ndarray) -> np.ndarray:
        return -(np.atleast_2d(x) @ self.k)


def test_control_loop_timing_is_zero_order_hold_without_off_by_one():
    """u_k = −K x_k held over [t_k, t_k + T_c): x_k = (Φ − Γ K)^k x0 with Φ, Γ over T_c.

    A loop that applied u_{k−1} (or stepped before measuring) would differ from the first
    period on.
    """
    params, tc, substeps = PlantParams(), 1e-3, 10
    k_gain = np.array([2.0, 0.5, -1.0, 0.1])
    body = IntegerPlant(params, tc / substeps)
    rec = run_one(body, _StateFeedback(k_gain), X0, 200, tc)
    phi, gamma = zoh_matrices(params, tc)
    closed = phi - np.outer(gamma, k_gain)
    expected = np.empty((4, 200))
    x = X0.copy()
    for k in range(200):
        expected[:, k] = x
        x = closed @ x
    np.testing.assert_allclose(rec.x, expected, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(rec.u, -k_gain @ expected, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(rec.t, tc * np.arange(200))


def test_integer_plant_reset_clears_the_disturbance():
    params = PlantParams()
    plant = IntegerPlant(params, 1e-3)
    plant.set_disturbance(np.array([0.0, 5.0, 0.0, -3.0]))
    plant.step(10)
    plant.reset(X0)
    plant.step(100)
    fresh = IntegerPlant(params, 1e-3)
    fresh.reset(X0)
    fresh.step(100)
    np.testing.assert_array_equal(plant.x, fresh.x)


def test_mujoco_disturbance_matches_exact_solution_with_the_same_d():
    """MuJoCo (RK4, dt = 1e-4 s) with d2, d4 held per step against x⁺ = Φ x + ∫e^{As}ds (B u + d).

    The same tolerance as the undisturbed validation (1e-9 rad, issue 2).
    """
    params, dt, n = PlantParams(), 1e-4, 5000
    t = np.arange(n) * dt
    u = 0.2 * np.sin(3.0 * t)
    d = np.zeros((4, n))
    d[1], d[3] = 0.5 * np.sin(5.0 * t + 0.3), -0.8 * np.cos(2.0 * t)
    plant = MujocoPlant(params, timestep=dt)
    plant.reset(X0)
    a, b = state_matrices(params)
    phi, integral = van_loan(a, dt)
    x = X0.copy()
    err = 0.0
    for k in range(n):
        plant.set_torque(u[k])
        plant.set_disturbance(d[:, k])
        plant.step(1)
        x = phi @ x + integral @ (b * u[k] + d[:, k])
        err = max(err, float(np.abs(plant.x - x)[[0, 2]].max()))
    assert err <= 1e-9
    # and d matters: without it the two differ by far more than the tolerance
    assert float(np.abs(x - _undisturbed(params, u, dt))[[0, 2]].max()) > 1e-4


def _undisturbed(params, u, dt):
    phi, gamma = zoh_matrices(params, dt)
    x = X0.copy()
    for uk in u:
        x = phi @ x + gamma * uk
    return x


@pytest.mark.parametrize("name", ["table1-tuned", "table2-tuned"])
def test_predict_stable_resolves_q_plant_on_the_tuned_scenarios(name):
    """The tuned tables say ``q = "plant"``: the controller's orders follow the plant's."""
    s = load_scenario(name)
    assert s.controllers["proposed"].get("q") == "plant"
    for plant in ("fractional", "integer"):
        task = s.task(plant)
        orders = closed_loop_orders(task, s.controllers["proposed"])
        assert orders[0] == task.plant_order and orders[4] == task.plant_order
        assert predict_stable(task, s.controllers["proposed"]) in (True, False)
