"""MPC: its QP against a dense reference solve, the bounds on the horizon, LQR; bad options
(of ``rl`` too)."""

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are
from scipy.optimize import Bounds, LinearConstraint, minimize

from slfm_mujoco.cli import main
from slfm_mujoco.control.mpc import MpcController, delayed_model
from slfm_mujoco.plant.reduced import zoh_matrices
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import make_controller

ACCURATE = {"tolerance": 1e-8, "max_iter": 100_000, "polishing": True}
"""OSQP run to convergence and polished, for the comparisons to 1e-6."""


def _dense_solve(ctrl: MpcController, k: int, x: np.ndarray, u_prev: float) -> np.ndarray:
    """The MPC's QP condensed onto (u, σ), solved by scipy's trust-constr: the inputs u (N,).

    Written from the module docstring, not from ``MpcQp``: predictions by powers of A_d.
    """
    g, task = ctrl.gains, ctrl.task
    n_h, ad, bd = g.horizon, ctrl.ad, ctrl.bd
    nw = ad.shape[0]
    w0 = np.append(x, u_prev)
    t = task.control_period * np.arange(k, k + n_h + 1)
    derivs = np.stack([task.reference.value(t, j) for j in range(5)])
    g2, p = task.plant.link_gain, task.plant
    x_ref = np.stack([derivs[0], derivs[1], -derivs[2] / g2, -derivs[3] / g2])
    u_ff = (p.f4(x_ref) + derivs[4] / g2) / p.omega3
    kc = task.constraints.kc_series(t)
    # w_j = F_j w0 + G_j u, j = 1..N
    F = np.stack([np.linalg.matrix_power(ad, j) for j in range(1, n_h + 1)])
    G = np.zeros((n_h, nw, n_h))
    for j in range(1, n_h + 1):
        for i in range(j):
            G[j - 1, :, i] = np.linalg.matrix_power(ad, j - 1 - i) @ bd
    q = np.zeros((nw, nw))
    q[:4, :4] = np.diag(g.state_weights)
    weights = [q] * (n_h - 1) + [ctrl.terminal]
    w_ref = np.vstack([x_ref[:, 1:], u_ff[None, :-1]]).T  # (N, 5)
    # cost = uᵀ H u + 2 fᵀ u + ρ Σ σ + const
    H = g.torque_weight * np.eye(n_h) + sum(G[j].T @ weights[j] @ G[j] for j in range(n_h))
    f = -g.torque_weight * u_ff[:-1] + sum(
        G[j].T @ weights[j] @ (F[j] @ w0 - w_ref[j]) for j in range(n_h)
    )
    # |x_ij| <= k_ij + m_i σ_i as C z <= d, z = (u, σ)
    means = np.asarray(task.constraints.mean)
    Gx = np.concatenate([G[j][:4] for j in range(n_h)])  # (4N, N)
    Fx = np.concatenate([(F[j] @ w0)[:4] for j in range(n_h)])
    M = np.tile(np.diag(means), (n_h, 1))  # (4N, 4)
    C = np.block([[Gx, -M], [-Gx, -M]])
    d = np.concatenate([kc[:, 1:].T.ravel() - Fx, kc[:, 1:].T.ravel() + Fx])
    u_max = task.rig.torque_limit
    scale = 1.0 / np.abs(H).max()

    def cost(z):
        u = z[:n_h]
        return scale * (u @ H @ u + 2 * f @ u + g.slack_weight * np.sum(z[n_h:]))

    def grad(z):
        return scale * np.concatenate([2 * H @ z[:n_h] + 2 * f, np.full(4, g.slack_weight)])

    hess = np.zeros((n_h + 4, n_h + 4))
    hess[:n_h, :n_h] = 2 * scale * H
    z0 = np.concatenate([np.clip(u_ff[:-1], -u_max, u_max), np.full(4, 1.0)])
    res = minimize(
        cost,
        z0,
        jac=grad,
        hess=lambda z: hess,
        method="trust-constr",
        bounds=Bounds([-u_max] * n_h + [0.0] * 4, [u_max] * n_h + [np.inf] * 4),
        constraints=[LinearConstraint(C, -np.inf, d)],
        options={"gtol": 1e-14, "xtol": 1e-14, "maxiter": 20_000},
    )
    assert res.success, res.message
    return res.x[:n_h]


def test_qp_matches_a_dense_reference_solve_on_random_states():
    s = load_scenario("table1-rig")
    ctrl = make_controller("mpc", s, horizon=6, **ACCURATE)
    ctrl.reset(0.0, np.array(s.x0))
    rng = np.random.default_rng(3)
    lay = ctrl.qp.layout
    softened = saturated = 0
    for trial in range(10):
        k = int(rng.integers(0, 5000))
        kc = s.constraints.kc(k * s.simulation.control_period)
        x = ctrl._x_ref[:, k] + rng.uniform(-1, 1, 4) * np.array([0.02, 0.1, 0.02, 1.0])
        if trial % 2:  # the deflection at its bound and moving out: the bound must soften
            side = rng.choice([-1.0, 1.0])
            x[2], x[3] = side * 0.995 * kc[2], side * 0.3 * kc[3]
        u_prev = float(rng.uniform(-2, 2))
        z, info = ctrl.solve(k, x, u_prev)
        assert info.status == "solved" and info.status_polish == 1, info.status
        softened += np.max(z[lay.slack]) > 1e-6
        saturated += np.max(np.abs(z[lay.u])) > 5 - 1e-6
        np.testing.assert_allclose(z[lay.u], _dense_solve(ctrl, k, x, u_prev), atol=1e-6)
    assert softened and softened < 10  # some draws needed the softening, some did not


def test_state_bounds_on_the_horizon_are_the_papers_k_ci():
    s = load_scenario("table1-rig")
    ctrl = make_controller("mpc", s)
    ctrl.reset(0.0, np.array(s.x0))
    n_h, period = ctrl.gains.horizon, s.simulation.control_period
    rows = ctrl.qp.layout.rows
    k = 1234
    _, lo, hi = ctrl.qp.vectors(k, np.zeros(5), 5.0)
    t = period * np.arange(k + 1, k + n_h + 1)  # t_k + j T, j = 1..N
    expected = s.constraints.kc_series(t).T.ravel()  # (N, 4) row-major: step j, state i
    np.testing.assert_array_equal(hi[rows["upper"]], expected)
    np.testing.assert_array_equal(lo[rows["lower"]], -expected)
    infinity = ctrl.qp.infinity  # OSQP's: no bound
    assert infinity >= 1e30
    assert np.all(lo[rows["upper"]] == -infinity) and np.all(hi[rows["lower"]] == infinity)
    np.testing.assert_array_equal(hi[rows["input"]], 5.0)
    # and the constraint matrix picks exactly x_i of w_j, plus m_i σ_i
    a = ctrl.qp.A.toarray()[rows["upper"]]
    lay = ctrl.qp.layout
    for j in range(n_h):
        for i in range(4):
            row = a[4 * j + i]
            assert row[lay.w][lay.states * j + i] == 1.0
            assert np.count_nonzero(row[lay.w]) == 1 and np.count_nonzero(row[lay.u]) == 0
            assert row[lay.slack][i] == -s.constraints.mean[i]


def _plain_vectors(qp, w0, x_ref, u_ff, kc, u_max):
    """(q, l, u) built the plain way, from the horizon's columns k..k+N (the first version of
    ``MpcQp.vectors``, fresh arrays each call): the reference of the tabulated one."""
    lay, (stage, terminal, r) = qp.layout, qp.weights
    n, horizon = lay.states, lay.horizon
    w_ref = np.zeros((horizon, n))
    w_ref[:, :4] = x_ref[:, 1:].T
    if n > 4:
        w_ref[:, 4] = u_ff[:-1]  # the held input at t_j is u_{j−1}
    q = np.zeros(lay.size)
    q[lay.slack] = qp.rho
    qw = -2 * w_ref @ stage
    qw[-1] = -2 * terminal @ w_ref[-1]
    q[lay.w] = qw.ravel()
    q[lay.u] = -2 * r * u_ff[:-1]
    rows = lay.rows
    lo, hi = np.zeros(qp.A.shape[0]), np.zeros(qp.A.shape[0])
    hi[rows["lower"]] = hi[rows["slack"]] = np.inf
    lo[rows["upper"]] = -np.inf
    lo[:n] = hi[:n] = -qp.ad @ w0  # the first block: −w_1 + B_d u_0 = −A_d w_0
    lo[rows["input"]], hi[rows["input"]] = -u_max, u_max
    bound = kc[:, 1:].T.ravel()
    lo[rows["lower"]] = -bound
    hi[rows["upper"]] = bound
    return q, lo, hi


def _plain_run(self, k, x, u_prev, u_max):
    """``MpcController._run`` the plain way: fresh vectors through OSQP's interface."""
    n, cols = self.qp.layout.states, slice(k, k + self.gains.horizon + 1)
    w0 = np.append(x, u_prev) if n > 4 else np.asarray(x, dtype=float)
    q, lo, hi = _plain_vectors(
        self.qp, w0, self._x_ref[:, cols], self._u_ff[cols], self._kc[:, cols], u_max
    )
    self._solver.update(q=q, l=lo, u=hi)
    res = self._solver.solve(raise_error=False)
    return res.x, res.info


def _same_bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("scenario,horizon", [("table1-rig", 10), ("table2-tuned", 7)])
def test_tabulated_vectors_are_the_plain_ones_bit_for_bit(scenario, horizon):
    """Per update only w_0 and u_max enter; the rest is sliced from tables (module
    docstring, "Solver"): the same bits as built the plain way, after OSQP's clip at
    ±OSQP_INFTY (its interface's), on random states, inputs, limits and updates."""
    s = load_scenario(scenario)
    ctrl = make_controller("mpc", s, horizon=horizon)
    n = ctrl.qp.layout.states
    assert n == (5 if s.rig.delay else 4)
    rng = np.random.default_rng(7)
    infinity = ctrl.qp.infinity
    n_k = s.simulation.n_control
    start = int(rng.integers(0, n_k - 1000))
    # the tables' first updates, strides through a few of its chunks, random ones, the run's
    # last and the grid's last (its horizon at the grid's end)
    last = ctrl._x_ref.shape[1] - horizon - 1
    ks = [0, 1, *range(start, start + 1000, 23), *rng.integers(0, n_k, 15), n_k - 1, last]
    for trial, k in enumerate(map(int, ks)):
        w0 = rng.normal(0.0, [0.1, 1.0, 0.02, 1.0, 2.0][:n])
        w0[rng.random(n) < 0.2] *= -0.0  # signed zeros stay what they were
        u_max = [np.inf, 0.0, 5.0, float(rng.uniform(0, 5))][trial % 4]
        got = ctrl.qp.vectors(k, w0, u_max)
        cols = slice(k, k + horizon + 1)
        q, lo, hi = _plain_vectors(
            ctrl.qp, w0, ctrl._x_ref[:, cols], ctrl._u_ff[cols], ctrl._kc[:, cols], u_max
        )
        want = q, np.maximum(lo, -infinity), np.minimum(hi, infinity)
        for name, a, b in zip("qlu", got, want, strict=True):
            assert _same_bits(a, b), (name, k, np.flatnonzero(a != b))


def test_a_run_is_the_plain_evaluations_bit_for_bit(monkeypatch):
    """A short rig run (delay, torque limit, observer) gives the same trace bits as one
    whose every update builds its vectors the plain way and solves through OSQP's
    interface: the compiled-solver path (``core_solver``) and the tables change nothing,
    iteration counts included."""
    from slfm_mujoco.sim.closed_loop import simulate

    s = load_scenario("table1-rig", {"simulation.t_end": 0.3})
    assert make_controller("mpc", s)._core is not None  # this osqp has it: the path tested
    fast = simulate(s, "mujoco", "mpc")
    monkeypatch.setattr(MpcController, "_run", _plain_run)
    plain = simulate(s, "mujoco", "mpc")
    a, b = fast.trace, plain.trace
    for name in ("t", "x", "u", "qpos"):
        assert _same_bits(getattr(a, name), getattr(b, name)), name
    assert a.internals.keys() == b.internals.keys() == {"S", "slack", "iterations"}
    for name in a.internals:
        assert _same_bits(a.internals[name], b.internals[name]), name
    for name in a.rig:
        assert _same_bits(a.rig[name], b.rig[name]), name
    assert np.max(a.internals["iterations"]) > 0
    ra, rb = fast.metrics["controller_report"], plain.metrics["controller_report"]
    for key in ("updates", "softened_updates", "unsolved_updates"):
        assert ra[key] == rb[key], key


def test_without_active_bounds_the_first_move_is_the_lqr_of_the_delayed_model():
    s = load_scenario(
        "table1-rig",
        {"reference.amplitudes": [0.0], "reference.frequencies": [1.0]},
    )
    ctrl = make_controller("mpc", s, horizon=4, **ACCURATE)
    ctrl.reset(0.0, np.zeros(4))
    g = ctrl.gains
    q = np.zeros((5, 5))
    q[:4, :4] = np.diag(g.state_weights)
    p = solve_discrete_are(ctrl.ad, ctrl.bd[:, None], q, np.array([[g.torque_weight]]))
    gain = ctrl.bd @ p @ ctrl.ad / (g.torque_weight + ctrl.bd @ p @ ctrl.bd)  # (5,)
    x = np.array([0.002, -0.004, 0.001, 0.02])
    z, _ = ctrl.solve(0, x, 0.1)
    assert z[ctrl.qp.layout.u][0] == pytest.approx(-gain @ np.append(x, 0.1), abs=1e-6)


def test_delayed_model_holds_the_last_command_for_the_delay():
    s = load_scenario("table1-rig")
    rig = s.rig.__class__(link_damping=0.0)
    phi, gamma = zoh_matrices(s.model or s.plant, 1e-3)
    ad, bd = delayed_model(s.model or s.plant, rig, 1e-3, 1e-3)  # one whole period
    np.testing.assert_allclose(ad[:4, :4], phi, atol=1e-14)
    np.testing.assert_allclose(ad[:4, 4], gamma, atol=1e-14)
    np.testing.assert_array_equal(bd, [0, 0, 0, 0, 1])
    ad0, bd0 = delayed_model(s.model or s.plant, rig, 1e-3, 0.0)
    np.testing.assert_allclose(ad0, phi, atol=1e-14)
    np.testing.assert_allclose(bd0, gamma, atol=1e-14)


def test_mpc_on_the_rig_holds_bounds_and_reports_its_solver_times():
    s = load_scenario("table1-rig", {"simulation.t_end": 0.5})
    from slfm_mujoco.sim.closed_loop import simulate

    m = simulate(s, "mujoco", "mpc").metrics
    assert m["status"] == "ok" and m["constraints_satisfied"]
    assert m["peak_applied_torque"] <= 5.0 + 1e-12
    report = m["controller_report"]
    assert report["updates"] == s.simulation.n_control
    assert 0 < report["solver_time_median"] <= report["solver_time_p99"]
    assert report["solver_time_p99"] <= report["solver_time_worst"]
    assert report["control_period"] == s.simulation.control_period


@pytest.mark.parametrize(
    "controller,setting,fragment",
    [
        ("mpc", "mpc.horizon=0", "mpc.horizon must be an integer in [1, 200], got 0"),
        ("mpc", "mpc.horizon=2.5", "mpc.horizon must be a finite integer, got 2.5"),
        ("mpc", "mpc.torque_weight=-1", "mpc.torque_weight must be > 0, got -1"),
        ("mpc", "mpc.state_weights=[1,-2,3,4]", "mpc.state_weights must be 4 numbers > 0"),
        ("mpc", "mpc.slack_weight=0", "mpc.slack_weight must be > 0, got 0"),
        ("rl", "rl.policy=missing.npz", "rl.policy: no policy file"),
        ("rl", "rl.policy=/nowhere/p.npz", "rl.policy: no policy file '/nowhere/p.npz'"),
    ],
)
def test_bad_mpc_and_rl_options_are_one_line_and_exit_2(
    controller, setting, fragment, capsys, tmp_path
):
    argv = ["simulate", "--scenario", "table1-rig", "--controller", controller, "--set", setting]
    code = main([*argv, "--quiet", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and fragment in err[0], err
    assert not (tmp_path / "run").exists()
