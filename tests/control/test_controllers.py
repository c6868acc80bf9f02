"""Controllers: algebra by hand, registry-generic behaviour, determinism, failure detection."""

import dataclasses
import math

import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.cli.compare import compare
from slfm_mujoco.control import CONTROLLERS, ReplayController, feedback_controllers
from slfm_mujoco.control.rbf import rbf_vector
from slfm_mujoco.control.stability import (
    closed_loop_jacobian,
    closed_loop_orders,
    matignon_margin,
    predict_stable,
    unstable_roots_mixed,
)
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.fractional.exact import caputo_sine_series
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import make_controller, simulate

SHORT = {"simulation.t_end": 0.3}

FEEDBACK = sorted(n for n, c in CONTROLLERS.items() if c.feedback)
"""The built-in tracking controllers (not the excitation signals prbs, chirp, bump)."""
TIP = sorted(feedback_controllers())
"""Those that track the tip angle, the Table 2 designs (not the beam's y = θ + λ x3 ones)."""
GENERIC = [*FEEDBACK, "pd"]
"""The built-in controllers and the user controller of tests/example_pd.py (``pd_plugin``)."""


@pytest.fixture
def registered(request):
    """Register the plug-in when the test's ``name`` is ``pd``; return the name."""
    name = request.param
    if name == "pd":
        request.getfixturevalue("pd_plugin")
    return name


def test_rbf_node_by_hand():
    x = np.array([0.2, -0.1])
    centers = np.array([[0.0, 0.0], [0.5, 0.5]])
    phi = rbf_vector(x, centers, 1.5)
    assert phi[0] == pytest.approx(math.exp(-(0.04 + 0.01) / 2.25))
    assert phi[1] == pytest.approx(math.exp(-(0.09 + 0.36) / 2.25))


@pytest.mark.parametrize("form", ["corrected", "printed"])
def test_proposed_algebra_by_hand(form):
    """z_i, u and D^q r_1 at one state, from EQUATIONS.md §3 written out in scalars."""
    s = load_scenario("table1")
    ctrl = make_controller("proposed", s, "fractional", form=form)
    ctrl.reset(0.0, np.array(s.x0))
    p, g = s.plant, ctrl.gains
    t = 0.5
    x = [0.2, 0.1, 0.15, 0.05]
    phi = [(0.3, 0.1), (0.02, -0.05), (0.4, 1.0)]
    r = [0.01, -0.02, 0.003, 0.1]
    lam = [0.5, 0.2, 0.1, 0.1]
    w = [0.1, 0.2, 0.3, 0.4]
    state = np.concatenate([np.ravel(phi), r, lam, np.repeat(w, 5)])
    u, deriv, sig = ctrl.evaluate(t, np.array(x), state)

    q, beta, c = g.q, g.beta, g.c
    yd = math.sin(t) + math.sin(2 * t)
    xd = [yd, phi[0][0], phi[1][0], phi[2][0]]
    dq_xd = [
        float(caputo_sine_series(t, q, [1, 1], [1, 2])),
        beta[0] * phi[0][1],
        beta[1] * phi[1][1],
        beta[2] * phi[2][1],
    ]
    kc = [m + a * math.sin(t) for m, a in zip((2, 4, 0.4, 25), (0.2, 0.4, 0.04, 2.5), strict=True)]
    S = [x[i] - xd[i] for i in range(4)]
    v = [S[i] - r[i] for i in range(4)]
    kb = [kc[i] - abs(xd[i] + r[i]) for i in range(4)]
    B = [kb[i] ** 2 - v[i] ** 2 for i in range(4)]
    X = x + v
    phis = [math.exp(-sum((xk - mu) ** 2 for xk in X) / 1.5**2) for mu in (-1, -0.5, 0, 0.5, 1)]
    nn = [wi * sum(phis) for wi in w]
    if form == "corrected":
        b = [1.0, -p.k_s / p.j_l, 1.0, -1 / p.j_eq]
        f4 = p.b_eq / p.j_eq * (x[1] - x[3]) - p.k_s * (p.j_l + p.j_eq) / (p.j_l * p.j_eq) * x[2]
    else:
        b = [1.0, 1.0, 1.0, 1 / p.j_eq]
        f4 = 0.0
    z = []
    for i in range(4):
        coupling = 0.0 if i == 0 else (B[i] / B[i - 1]) * S[i - 1] / b[i - 1]
        bracket = (
            -c[i] * S[i]
            - coupling
            - S[i] / (2 * B[i])
            - lam[i] * math.tanh(v[i] / 0.1)
            - nn[i]
            + dq_xd[i]
            - (f4 if i == 3 else 0.0)
        )
        z.append(bracket / b[i])
    assert sig["kb"] == pytest.approx(kb)
    assert sig["z"][:3] == pytest.approx(z[:3], rel=1e-12)
    assert u == pytest.approx(z[3], rel=1e-12)
    d_r1 = -c[0] * r[0] - r[0] / (2 * B[0]) + b[0] * (r[1] + xd[1] - z[0])
    assert deriv[6] == pytest.approx(d_r1, rel=1e-12)
    d_lam1 = 0.1 * v[0] / B[0] * math.tanh(v[0] / 0.1) - 0.03 * lam[0]
    assert deriv[10] == pytest.approx(d_lam1, rel=1e-12)
    d_phi21 = -2 * g.xi * beta[0] * phi[0][1] - beta[0] * (phi[0][0] - z[0])
    assert deriv[1] == pytest.approx(d_phi21, rel=1e-12)


@pytest.mark.parametrize("registered", GENERIC, indirect=True)
def test_registry_controller_runs_and_is_deterministic(registered):
    name = registered
    s = load_scenario("table1-tuned", SHORT)
    a = simulate(s, "integer", name)
    b = simulate(s, "integer", name)
    assert a.metrics["status"] == "ok", a.metrics["message"]
    for field in ("t", "x", "u", "qpos"):
        np.testing.assert_array_equal(getattr(a.trace, field), getattr(b.trace, field))
    for key, value in a.trace.internals.items():
        assert np.all(np.isfinite(value))
        np.testing.assert_array_equal(value, b.trace.internals[key])
    assert a.trace.x.shape == (4, s.simulation.n_control)


@pytest.mark.parametrize("registered", GENERIC, indirect=True)
def test_registry_controller_on_mujoco_tracks_better_than_doing_nothing(registered):
    s = load_scenario("table2-tuned", {"simulation.t_end": 1.0})
    m = simulate(s, "mujoco", registered).metrics
    idle = simulate(s, "mujoco", ReplayController(np.zeros(s.simulation.n_control))).metrics
    assert m["status"] == "ok", m["message"]
    # u = 0 leaves y near x0 while y_d swings by ~1.3 rad: every controller must beat it by
    # a factor of three (the PD on the hub keeps the deflection's transient, ~0.15 rad).
    assert m["rmse"] < idle["rmse"] / 3


@pytest.mark.parametrize("name", TIP)
def test_builtin_controller_on_mujoco_tracks_within_a_tenth(name):
    s = load_scenario("table2-tuned", {"simulation.t_end": 1.0})
    m = simulate(s, "mujoco", name).metrics
    assert m["status"] == "ok"
    # The reference moves by ~1.3 rad within the second; the model-based designs tuned for
    # it follow it. The baselines on the beam's y (dsc_y, smc_y, lqr_y) have no gains for
    # Table 2, and their beam tuning chose slow gains (BEAM.md §12: SMC's 20 s RMSE on
    # table1-beam is 0.074 rad); tests/control/test_beam_baselines.py holds them to their own claim.
    assert m["rmse"] < 0.1


def test_printed_form_failure_is_detected_and_reported():
    s = load_scenario("table1")
    result = simulate(s, "fractional", "proposed", form="printed")
    m = result.metrics
    assert m["status"] in ("diverged", "barrier_breach")
    assert f"t = {m['t_end']:.4f} s" in m["message"]
    assert m["t_end"] < s.simulation.t_end
    for value in (result.trace.x, result.trace.u, *result.trace.internals.values()):
        assert np.all(np.isfinite(value))


def _linear_test_scenario(beta, **orders):
    """Zero reference offset, small initial state, constraints far away: the linear regime."""
    return load_scenario(
        "table1",
        {
            **{f"proposed.{k}": v for k, v in orders.items()},
            "proposed.c": [5.0, 15.0, 20.0, 30.0],
            "proposed.beta": beta,
            "proposed.q": 1.0,
            "proposed.filter_init": "state",
            "plant.disturbance": False,
            "initial.x0": [1e-3, 0.0, 0.0, 0.0],
            "reference.amplitudes": [0.0],
            "reference.frequencies": [1.0],
            "constraints.mean": [1e3, 1e3, 1e3, 1e3],
            "simulation.t_end": 3.0,
            "simulation.control_period": 1e-4,
            "simulation.dt": 1e-4,
            "proposed.W0": [0.0, 0.0, 0.0, 0.0],
            "proposed.Lambda0": [0.0, 0.0, 0.0, 0.0],
        },
    )


@pytest.mark.parametrize(
    "beta,stable", [([100.0, 100.0, 100.0], True), ([30.0, 30.0, 30.0], False)]
)
def test_linear_stability_prediction_matches_simulation(beta, stable):
    s = _linear_test_scenario(beta)
    assert predict_stable(s.task("integer"), s.controllers["proposed"]) is stable
    result = simulate(s, "integer", "proposed")
    x = result.trace.x
    if stable:
        assert result.metrics["status"] == "ok"
        assert np.abs(x[0, -300:]).max() < 0.1 * 1e-3  # decayed by 10x within 3 s
    else:
        grew = result.metrics["status"] != "ok" or np.abs(x[0, -300:]).max() > 10 * 1e-3
        assert grew


@pytest.mark.parametrize("q_filter,stable", [(0.5, True), (1.0, False)])
def test_mixed_order_stability_prediction_matches_simulation(q_filter, stable):
    """Integer plant and chain, D^0.7 adaptation: with β = 45 the filters' order decides.

    The argument principle (orders 1 for plant, r, φ_{j,1}; q_filter for φ_{j,2}; 0.7 for
    Λ, Ŵ) predicts stability for q_filter = 0.5 and two unstable roots for q_filter = 1.
    """
    s = _linear_test_scenario([45.0, 45.0, 45.0], q_chain=1.0, q_filter=q_filter, q_adapt=0.7)
    s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, t_end=2.0))
    task, table = s.task("integer"), s.controllers["proposed"]
    orders = closed_loop_orders(task, table)
    assert sorted(set(orders.tolist())) == sorted({1.0, q_filter, 0.7})
    assert predict_stable(task, table) is stable
    result = simulate(s, "integer", "proposed")
    x = result.trace.x
    if stable:
        assert result.metrics["status"] == "ok"
        assert np.abs(x[0, -300:]).max() < 0.1 * 1e-3
    else:
        assert result.metrics["status"] != "ok" or np.abs(x[0, -300:]).max() > 10 * 1e-3


def test_matignon_margin_of_printed_table1_is_negative():
    s = load_scenario("table1")
    jac = closed_loop_jacobian(s.task("fractional"), s.controllers["proposed"], form="printed")
    assert matignon_margin(jac, 0.9) < 0


@pytest.mark.parametrize(
    "argv,fragment",
    [
        (["--scenario", "nope"], "unknown scenario 'nope'"),
        (["--set", "proposed.bogus=1"], "unknown key proposed.bogus"),
        (["--set", "plant.bogus=1"], "unknown key plant.bogus; known in [plant]"),
        (["--set", "proposed.c=[1,2,-3,4]"], "proposed.c must be 4 numbers > 0"),
        (["--set", "initial.x0=[3.0,0,0,0]"], "outside its constraint"),
        (["--set", "simulation.control_period=1.5e-4"], "integer multiple of simulation.dt"),
    ],
)
def test_simulate_bad_input_exits_2_with_one_line(argv, fragment, capsys, tmp_path):
    code = main(["simulate", "--out", str(tmp_path / "run"), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and fragment in err[0]
    assert not (tmp_path / "run").exists()


def test_simulate_cli_writes_trace_and_metrics(tmp_path, capsys):
    import json

    out = tmp_path / "run"
    code = main(
        [
            "simulate",
            "--scenario",
            "table1-tuned",
            "--plant",
            "integer",
            "--set",
            "simulation.t_end=0.2",
            "--out",
            str(out),
            "--json",
            "--quiet",
        ]
    )
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    on_disk = json.loads((out / "metrics.json").read_text())
    assert printed["status"] == on_disk["status"] == "ok"
    assert set(on_disk) >= {
        "status",
        "message",
        "t_end",
        "rmse",
        "max_abs_error",
        "max_abs_error_after_settle",
        "max_abs_tip_deflection",
        "max_abs_tip_deflection_after_settle",
        "constraints_satisfied",
        "constraint_ratio",
        "peak_torque",
        "steps",
        "dt",
        "control_period",
        "wall_time_s",
    }
    assert (out / "trace.npz").is_file()


def test_beam_plant_bad_segments_and_step_warning(capsys, tmp_path):
    assert (
        main(
            [
                "simulate",
                "--plant",
                "beam",
                "--segments",
                "0",
                "--quiet",
                "--out",
                str(tmp_path / "a"),
            ]
        )
        == 2
    )
    assert capsys.readouterr().err.strip() == (
        "slfm simulate: error: segments must be an integer in [1, 64], got 0"
    )
    s = load_scenario("table1-tuned", {"simulation.t_end": 0.002})
    with pytest.warns(UserWarning, match="above the stable step of the 40-segment beam"):
        result = simulate(s, "beam", "proposed", segments=40)
    assert result.metrics["dt"] == pytest.approx(2.5e-5)  # the step actually used
    assert result.trace.meta["segments"] == 40
    # The finer beam step keeps the control period: the plant's clock ends where the loop's does.
    assert result.trace.meta["plant_time"] == pytest.approx(s.simulation.t_end)


@pytest.mark.parametrize(
    "scenario,overrides,expected",
    [
        ("table1", {}, None),  # printed gains, corrected form: unstable
        ("table1-tuned", {"proposed.q": 0.9}, 0),
    ],
)
def test_argument_principle_agrees_with_matignon_for_a_common_order(scenario, overrides, expected):
    """For D^q X = J X, each eigenvalue in the sector |arg λ| < qπ/2 is one zero s = λ^(1/q)
    of det(s^q I − J) in the right half-plane, so both criteria count the same modes."""
    s = load_scenario(scenario, overrides)
    q = 0.9
    jac = closed_loop_jacobian(s.task("fractional"), s.controllers["proposed"], q=q)
    eig = np.linalg.eigvals(jac)
    in_sector = int(np.sum(np.abs(np.angle(eig)) < q * np.pi / 2))
    if expected is not None:
        assert in_sector == expected
    else:
        assert in_sector > 0
    assert unstable_roots_mixed(jac, np.full(jac.shape[0], q)) == in_sector


@pytest.mark.parametrize(
    "scenario,plant",
    [
        ("table1-tuned", "mujoco"),
        ("table1-tuned", "fractional"),
        ("table1-fo", "mujoco"),
        pytest.param("table1-fo", "fractional", marks=pytest.mark.slow),
        ("table1-rig", "mujoco"),
    ],
)
def test_tuned_design_meets_the_papers_claims(scenario, plant):
    """Section 5 / abstract: tracking error < 0.02 rad after the transient, tip deflection
    < 0.045 rad, every |x_i| < k_ci(t); Table 2's RMSE 0.041944 as an upper bound.

    ``table1-fo`` is the fractional design for an integer plant (q_filter = 0.9,
    q_adapt = 0.8 over the plant-order chain, DESIGN.md §6); ``table1-rig`` the fractional
    design on the rig (torque limit, sensors, observer, delay; DESIGN.md §7), where the
    goals are of the true state."""
    s = load_scenario(scenario)
    if scenario in ("table1-fo", "table1-rig"):
        g = make_controller("proposed", s, plant).gains
        assert max(g.q_filter, g.q_adapt) < 1
        assert g.q_chain == (1.0 if plant == "mujoco" else s.q)  # the plant's order
    m = simulate(s, plant, "proposed").metrics
    assert m["status"] == "ok"
    assert m["constraints_satisfied"]
    assert max(m["constraint_ratio"]) < 1.0
    assert m["rmse"] <= 0.041944
    assert m["max_abs_error_after_settle"] <= 0.02
    assert m["max_abs_tip_deflection_after_settle"] <= 0.045


def test_printed_run_from_the_cli_is_a_result_not_an_error(tmp_path, capsys):
    import json

    code = main(
        [
            "simulate",
            "--scenario",
            "table1",
            "--form",
            "printed",
            "--plant",
            "fractional",
            "--json",
            "--quiet",
            "--out",
            str(tmp_path / "printed"),
        ]
    )
    metrics = json.loads(capsys.readouterr().out)
    assert code == 0
    assert metrics["status"] in ("diverged", "barrier_breach")
    assert json.loads((tmp_path / "printed" / "metrics.json").read_text()) == metrics


def test_lqr_reference_is_a_trajectory_of_the_model():
    """ẋ_ref = A x_ref + B u_ff (flatness of y = x1), by central differences of x_ref(t)."""
    from slfm_mujoco.plant.reduced import state_matrices

    s = load_scenario("table2-tuned")
    ctrl = make_controller("lqr", s)
    a, b = state_matrices(s.model)
    h = 1e-5
    for t in (0.0, 0.37, 1.9, 4.2):
        x_ref, u_ff = ctrl.reference_state(t)
        rate = (ctrl.reference_state(t + h)[0] - ctrl.reference_state(t - h)[0]) / (2 * h)
        np.testing.assert_allclose(rate, a @ x_ref + b * u_ff, rtol=1e-6, atol=1e-6)


def test_lqr_gain_stabilizes_and_minimizes_the_discrete_cost():
    """K beats every nearby gain on Σ eᵀQe + R u² of the held (ZOH) model from a few e0."""
    from slfm_mujoco.plant.reduced import zoh_matrices

    s = load_scenario("table1-tuned")
    ctrl = make_controller("lqr", s)
    phi, gamma = zoh_matrices(s.model, s.simulation.control_period)
    q, r = np.diag(ctrl.gains.state_weights), ctrl.gains.torque_weight

    def cost(k: np.ndarray, e0: np.ndarray) -> float:
        e, total = e0.copy(), 0.0
        for _ in range(20_000):
            u = -k @ e
            total += e @ q @ e + r * u * u
            e = phi @ e + gamma * u
        return total

    closed = phi - np.outer(gamma, ctrl.K)
    assert np.max(np.abs(np.linalg.eigvals(closed))) < 1.0
    rng = np.random.default_rng(0)
    for e0 in (np.array([0.1, 0.0, 0.0, 0.0]), np.array([0.0, 0.5, 0.05, 1.0])):
        best = cost(ctrl.K, e0)
        for _ in range(6):
            other = ctrl.K * (1 + 0.05 * rng.standard_normal(4))
            assert best < cost(other, e0)


@pytest.mark.parametrize("key,value", [("q_filter", 0.0), ("q_adapt", 1.5), ("q_chain", "one")])
def test_bad_order_is_a_one_line_error(key, value):
    s = load_scenario("table1-fo")
    with pytest.raises(ParameterError, match=rf"proposed\.{key} must be in \(0, 1\]"):
        make_controller("proposed", s, "mujoco", **{key: value})


def test_orders_default_to_q_and_plant_means_the_plants_order():
    s = load_scenario("table1-fo")
    g = make_controller("proposed", s, "mujoco").gains
    assert (g.q_chain, g.q_filter, g.q_adapt) == (1.0, 0.9, 0.8)
    assert make_controller("proposed", s, "fractional").gains.q_chain == s.q
    g = make_controller("proposed", load_scenario("table1"), "mujoco").gains
    assert g.q_chain == g.q_filter == g.q_adapt == g.q == 0.9


def _fo_run(filter_step, q_filter, h):
    s = load_scenario(
        "table1-fo",
        {
            "proposed.filter_step": filter_step,
            "proposed.q_filter": q_filter,
            "simulation.t_end": 0.3,
            "simulation.control_period": h,
            "simulation.dt": h,
        },
    )
    return simulate(s, "integer", "proposed")


def test_implicit_filter_step_holds_where_the_explicit_one_breaches():
    """q_filter = 0.7 at 2 kHz: β h^{q_f} = 1.4 is beyond the explicit step (DESIGN.md §6)."""
    assert _fo_run("explicit", 0.7, 5e-4).metrics["status"] == "barrier_breach"
    m = _fo_run("implicit", 0.7, 5e-4).metrics
    assert m["status"] == "ok" and m["constraints_satisfied"]


def test_implicit_and_explicit_filter_steps_converge_together():
    """Both are consistent: their difference shrinks like h^{1+q_f} (≈ 3.7x per halving)."""
    diffs = []
    for h in (2e-4, 1e-4, 5e-5):
        a, b = _fo_run("explicit", 0.9, h), _fo_run("implicit", 0.9, h)
        diffs.append(np.abs(a.trace.x - b.trace.x).max())
    orders = np.log2(np.array(diffs[:-1]) / np.array(diffs[1:]))
    assert (orders > 1.5).all(), orders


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


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["mujoco", "fractional"])
def test_tuned_comparison_every_controller_satisfies_the_constraints(plant):
    """Section 5 compares the controllers under the same constraints k_ci(t)."""
    results = compare(load_scenario("table2-tuned"), plant, None, False)
    for name, result in results.items():
        assert result.metrics["status"] == "ok", name
        assert result.metrics["constraints_satisfied"], name
