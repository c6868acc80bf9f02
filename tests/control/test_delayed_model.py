"""MPC's delayed model for a delay of several samples against the continuous plant.

The continuous plant ẋ = A x + B u(t − τ), u held over each control period T, is integrated
here interval by interval, each interval on which the delayed input is constant by one
matrix exponential of [[A, B], [0, 0]] h (exact for a constant input), with the interval
ends found from the times alone; ``delayed_model``'s discrete state (x, u_{k−1} … u_{k−m})
must give the same x at every t_k.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_are

from slfm_mujoco.control.mpc import delayed_model
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.plant.reduced import rig_state_matrices
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import make_controller, simulate

T = 1e-3


def _continuous(a, b, x0, u, tau, n):
    """x(t_k), k = 0..n, of ẋ = A x + B u(t − τ), u(t) = u[⌊t/T⌋] (0 before t = 0)."""
    edges = sorted({k * T for k in range(n + 1)} | {k * T + tau for k in range(-n, n + 1)})
    edges = [e for e in edges if 0.0 <= e <= n * T]
    aug = np.zeros((5, 5))
    aug[:4, :4], aug[:4, 4] = a, b
    x, out = np.array(x0, dtype=float), [np.array(x0, dtype=float)]
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        if hi - lo < 1e-15:
            continue
        j = math.floor((0.5 * (lo + hi) - tau) / T)  # the command acting on (lo, hi)
        e = expm(aug * (hi - lo))
        x = e[:4, :4] @ x + e[:4, 4] * (u[j] if j >= 0 else 0.0)
        if abs(hi / T - round(hi / T)) < 1e-9:
            out.append(x.copy())
    return np.array(out)


@pytest.mark.parametrize("tau_over_t", [0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.25])
def test_delayed_model_is_the_continuous_plant_with_the_delayed_input(tau_over_t):
    s = load_scenario("table1-rig")
    plant, rig = s.model or s.plant, s.rig
    ad, bd = delayed_model(plant, rig, T, tau_over_t * T)
    assert ad.shape == (4 + math.ceil(tau_over_t), 4 + math.ceil(tau_over_t))
    a, b = rig_state_matrices(plant, dataclasses.replace(rig, actuator="ideal"))
    rng = np.random.default_rng(7)
    n = 30
    u, x0 = rng.uniform(-2, 2, n), np.array([0.1, -0.3, 0.02, 0.5])
    want = _continuous(a, b, x0, u, tau_over_t * T, n)
    w = np.concatenate([x0, np.zeros(ad.shape[0] - 4)])  # the line at rest
    got = [w[:4].copy()]
    for k in range(n):
        w = ad @ w + bd * u[k]
        got.append(w[:4].copy())
    scale = np.max(np.abs(want), axis=0)
    np.testing.assert_allclose(np.array(got) / scale, want / scale, rtol=0, atol=1e-9)


def test_delayed_model_refuses_a_negative_delay():
    s = load_scenario("table1-rig")
    with pytest.raises(ParameterError, match="delay must be a time ≥ 0 s"):
        delayed_model(s.plant, s.rig, T, -1e-3)


def test_mpc_models_the_rigs_delay_of_several_samples_and_moves_as_its_lqr():
    """At d = 3 the state has three held inputs; with no bound active the first move is the
    discrete LQR of that model."""
    s = load_scenario(
        "table1-rig",
        {"rig.delay": 3, "reference.amplitudes": [0.0], "reference.frequencies": [1.0]},
    )
    ctrl = make_controller("mpc", s, horizon=6, tolerance=1e-8, max_iter=100_000, polishing=True)
    assert ctrl.ad.shape == (7, 7)
    ctrl.reset(0.0, np.zeros(4))
    g = ctrl.gains
    q = np.zeros((7, 7))
    q[:4, :4] = np.diag(g.state_weights)
    p = solve_discrete_are(ctrl.ad, ctrl.bd[:, None], q, np.array([[g.torque_weight]]))
    gain = ctrl.bd @ p @ ctrl.ad / (g.torque_weight + ctrl.bd @ p @ ctrl.bd)
    x, held = np.array([0.002, -0.004, 0.001, 0.02]), np.array([0.1, -0.05, 0.02])
    z, _ = ctrl.solve(0, x, held)
    assert z[ctrl.qp.layout.u][0] == pytest.approx(-gain @ np.append(x, held), abs=1e-6)


@pytest.mark.parametrize("delay, horizon", [(2, 10), (5, 3)])
def test_mpc_runs_the_rig_with_a_delay_of_several_samples(delay, horizon):
    """Also a delay longer than the horizon: held inputs the horizon never releases."""
    s = load_scenario(
        "table1-rig", {"rig.delay": delay, "simulation.t_end": 0.05, "mpc.horizon": horizon}
    )
    r = simulate(s, "mujoco", "mpc")
    assert r.metrics["status"] == "ok"
