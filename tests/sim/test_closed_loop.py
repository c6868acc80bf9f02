"""The loop itself: zero-order hold and its timing, convergence in the two clocks."""

import numpy as np
import pytest

from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.reduced import zoh_matrices
from slfm_mujoco.plant.reduced_plants import IntegerPlant
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import run_one, simulate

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


@pytest.mark.slow
def test_halving_both_steps_changes_rmse_by_less_than_one_percent():
    """Issue 4: the tuned run is converged in the physics step and the control period."""
    base = load_scenario("table1-tuned")
    sim = base.simulation
    fine = load_scenario(
        "table1-tuned",
        {"simulation.dt": sim.dt / 2, "simulation.control_period": sim.control_period / 2},
    )
    coarse_rmse = simulate(base, "mujoco", "proposed").metrics["rmse"]
    fine_rmse = simulate(fine, "mujoco", "proposed").metrics["rmse"]
    assert abs(fine_rmse - coarse_rmse) < 0.01 * coarse_rmse
