"""The MuJoCo plant against exact solutions and conservation laws."""

import mujoco
import numpy as np
import pytest
from scipy.integrate import cumulative_simpson, solve_ivp

from slfm_mujoco.cli import main
from slfm_mujoco.plant.coordinates import joint_to_paper, paper_to_joint
from slfm_mujoco.plant.mujoco_plant import MujocoPlant
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.reduced import (
    exact_response,
    integer_model,
    state_matrices,
    van_loan,
    zoh_matrices,
)
from slfm_mujoco.sim.validate import linearize, multisine_torque, run_validation, simulate_open_loop

X0 = np.array([0.2, 0.1, 0.15, 0.05])  # Table 1 initial state


def test_coordinates_round_trip():
    eta = np.array([0.3, -0.1, 2.0, 0.5])
    x = joint_to_paper(eta)
    np.testing.assert_allclose(x, [0.2, 2.5, -0.1, 0.5])
    np.testing.assert_allclose(paper_to_joint(x), eta)


def test_reset_reads_back_paper_state():
    plant = MujocoPlant()
    plant.reset(X0)
    np.testing.assert_allclose(plant.x, X0, atol=1e-15)
    theta, alpha, theta_dot, alpha_dot = plant.joint_state
    assert (theta, alpha) == pytest.approx((0.05, 0.15))
    assert (theta_dot, alpha_dot) == pytest.approx((0.05, 0.05))


def test_mujoco_matches_exact_solution():
    """RK4 at dt = 1e-4 s against e^{A dt} with the torque held per step: ≤ 1e-9 rad over 5 s."""
    report = run_validation()
    assert report.passed
    assert max(report.max_abs_theta, report.max_abs_alpha, report.max_abs_tip) <= 1e-9


def test_rk4_error_is_fourth_order():
    """Halving dt divides the error against the exact solution by ≈ 2⁴ (RK4)."""
    errors = []
    for dt in (2e-3, 1e-3):
        n = int(round(1.0 / dt))
        u = multisine_torque(np.arange(n) * dt)
        sim = simulate_open_loop(MujocoPlant(timestep=dt), X0, u)
        errors.append(np.abs(sim - exact_response(PlantParams(), X0, u, dt)).max())
    order = np.log2(errors[0] / errors[1])
    assert 3.7 < order < 4.3


def test_linearization_matches_analytic():
    plant = MujocoPlant(PlantParams(k_s=5.0, b_eq=0.3))
    a_fd, b_fd = linearize(plant)
    a, b = state_matrices(plant.params)
    np.testing.assert_allclose(a_fd, a, rtol=1e-6, atol=1e-6 * np.abs(a).max())
    np.testing.assert_allclose(b_fd, b, rtol=1e-6, atol=1e-6 * np.abs(b).max())


def _free_response(params, duration=3.0):
    plant = MujocoPlant(params)
    plant.reset(X0)
    n = int(round(duration / plant.timestep))
    energy, theta_dot = np.empty(n + 1), np.empty(n + 1)
    for k in range(n + 1):
        energy[k] = plant.energy()
        theta_dot[k] = plant.joint_state[2]
        if k < n:
            plant.step()
    return plant, energy, theta_dot


def test_energy_decreases_at_rate_beq_thetadot_squared():
    """u = 0: E(t) − E(0) = −∫_0^t B_eq θ̇² ds at every sample.

    The integral is taken by Simpson's rule on the 1e-4 s grid (error O(dt⁴), ~1e-12 J
    here), so a tolerance of 1e-8 E(0) leaves room only for the integrator's own error.
    """
    params = PlantParams()
    plant, energy, theta_dot = _free_response(params)
    dissipated = cumulative_simpson(params.b_eq * theta_dot**2, dx=plant.timestep, initial=0.0)
    assert dissipated[-1] > 0.5 * energy[0]  # the test sees real dissipation
    np.testing.assert_allclose(energy - energy[0], -dissipated, rtol=0, atol=1e-8 * energy[0])


def test_energy_conserved_without_damping():
    _, energy, _ = _free_response(PlantParams(b_eq=0.0))
    assert np.abs(energy - energy[0]).max() <= 1e-10 * energy[0]


def test_energy_formula_matches_mujoco_energy():
    """Our T + V against MuJoCo's own kinetic + spring energy (independent bookkeeping)."""
    plant = MujocoPlant()
    plant.model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    plant.reset(X0)
    mujoco.mj_forward(plant.model, plant.data)
    assert plant.energy() == pytest.approx(plant.data.energy.sum(), rel=1e-12)


@pytest.mark.parametrize("u0", [0.0, 0.25])
def test_integer_model_solve_ivp_matches_matrix_exponential(u0):
    params = PlantParams()
    model = integer_model(params)
    times = np.linspace(0.0, 2.0, 21)
    sol = solve_ivp(
        lambda t, x: model.dynamics(t, x, u0),
        (0.0, 2.0),
        X0,
        t_eval=times,
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
    )
    for k, t in enumerate(times):
        phi, gamma = zoh_matrices(params, t) if t > 0 else (np.eye(4), np.zeros(4))
        np.testing.assert_allclose(sol.y[:, k], phi @ X0 + gamma * u0, atol=1e-9)


def test_validate_cli_exit_codes(capsys):
    assert main(["validate", "--duration", "0.5"]) == 0
    assert main(["validate", "--duration", "0.5", "--integrator", "euler"]) == 1
    assert main(["validate", "--set", "plant.j_l=0"]) == 2
    assert main(["validate", "--set", "j_l=0"]) == 2  # the bare key is refused with the spelling
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "slfm validate: error: j_l must be a number in [1e-08, 1000], got 0.0",
        "slfm validate: error: --set takes plant.KEY=VALUE here (e.g. plant.k_s=5), got 'j_l'",
    ]


def test_mujoco_warning_leaves_no_log_file(tmp_path, monkeypatch, caplog):
    """An unstable step is logged (slfm_mujoco.mujoco), not appended to ./MUJOCO_LOG.TXT."""
    import logging

    from slfm_mujoco.plant.mujoco_plant import MujocoPlant

    monkeypatch.chdir(tmp_path)
    plant = MujocoPlant()
    plant.data.qvel[:] = 1e300
    with caplog.at_level(logging.WARNING, logger="slfm_mujoco.mujoco"):
        plant.step(2)
    assert plant.warnings() >= 1 and "unstable" in caplog.text
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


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
