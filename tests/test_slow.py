"""Long runs (deselected by default; ``python -m pytest -m slow``)."""

import pytest

from slfm_mujoco.cli.compare import compare
from slfm_mujoco.sim.closed_loop import simulate
from slfm_mujoco.sim.scenario import load_scenario

pytestmark = pytest.mark.slow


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


@pytest.mark.parametrize("plant", ["mujoco", "fractional"])
def test_tuned_comparison_every_controller_satisfies_the_constraints(plant):
    """Section 5 compares the controllers under the same constraints k_ci(t)."""
    results = compare(load_scenario("table2-tuned"), plant, None, False)
    for name, result in results.items():
        assert result.metrics["status"] == "ok", name
        assert result.metrics["constraints_satisfied"], name
