"""DSC, SMC and LQR on the beam's redefined output y = θ + λ x3 (BEAM.md §12).

Checked against the lumped model they are designed on (eq. 8, ẋ = A x + B u): each law's
defining property holds there, the error coordinates are those of y, bad gains give
one-line errors, and the selection keeps them out of the tip-output comparisons.
"""

import numpy as np
import pytest

from slfm_mujoco.control import CONTROLLERS, feedback_controllers
from slfm_mujoco.control.output import output_references, output_state
from slfm_mujoco.control.output_lqr import output_transform
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.plant.reduced import state_matrices, zoh_matrices
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import simulate

BASELINES = ("dsc_y", "smc_y", "lqr_y")
RNG = np.random.default_rng(21)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("table1-beam")


def _build(scenario, name, **options):
    ctrl = CONTROLLERS[name](scenario.task("mujoco"), scenario.controllers.get(name, {}), **options)
    ctrl.reset(0.0, scenario.x0)
    return ctrl


def _xdot(task, x, u):
    a, b = state_matrices(task.plant)
    return a @ x + b * u


def _ref(ctrl, t):
    """(y_r, ẏ_r, ÿ_r, x3_ref, x4_ref) at t of the lumped model's inverse."""
    y_r, x3 = output_references(ctrl.task.reference, ctrl.gains.lam, ctrl.task.plant.link_gain)
    return y_r.value(t), y_r.value(t, 1), y_r.value(t, 2), x3.value(t), x3.value(t, 1)


def test_baselines_track_y_and_are_left_out_of_the_tip_comparisons():
    assert all(CONTROLLERS[n].tracks == "redefined" for n in BASELINES)
    assert not set(BASELINES) & set(feedback_controllers())
    assert set(BASELINES) <= set(feedback_controllers(None))
    assert {"proposed", "dsc", "smc", "lqr"} <= set(feedback_controllers())


def test_lumped_model_is_the_one_the_output_laws_use(scenario):
    """ÿ = −g2 x3 − (1 − λ) f4(x) + (1 − λ) ω3 u on eq. 8 (module docstring of output.py)."""
    ctrl = _build(scenario, "dsc_y")
    for _ in range(5):
        x, u = RNG.normal(size=4), RNG.normal()
        dx = _xdot(ctrl.task, x, u)
        lam = ctrl.gains.lam
        assert dx[1] - (1 - lam) * dx[3] == pytest.approx(ctrl.drift(x) + ctrl.b_y * u)


def test_smc_reaches_its_surface_as_designed_on_the_lumped_model(scenario):
    """ṡ = −k sat(s/φ), both inside the boundary layer and outside it."""
    ctrl = _build(scenario, "smc_y")
    g, lam = ctrl.gains, ctrl.gains.lam
    t = 0.37
    y_r, dy_r, ddy_r, x3_ref, x4_ref = _ref(ctrl, t)
    for scale in (1e-3, 1.0):
        x = scale * RNG.normal(size=4)
        u, _, sig = ctrl.evaluate(t, x)
        dx = _xdot(ctrl.task, x, u)
        y, dy = output_state(x, lam)
        s = dy - dy_r + g.pole * (y - y_r) - g.kappa * (x[2] - x3_ref)
        assert sig["s"][0] == pytest.approx(s)
        ds = dx[1] - (1 - lam) * dx[3] - ddy_r + g.pole * (dy - dy_r) - g.kappa * (x[3] - x4_ref)
        assert ds == pytest.approx(-g.k * np.clip(s / g.boundary, -1, 1), rel=1e-9, abs=1e-9)


def test_dsc_last_surface_decays_at_c2_on_the_lumped_model(scenario):
    """With r_2 = 0, d/dt (ẏ − x_{2,d}) = −c_2 (ẏ − x_{2,d}) on eq. 8; the filter is first order."""
    ctrl = _build(scenario, "dsc_y")
    g = ctrl.gains
    x, state, t = RNG.normal(size=4), np.array([RNG.normal(), 0.0]), 0.81
    u, deriv, sig = ctrl.evaluate(t, x, state)
    dx = _xdot(ctrl.task, x, u)
    s2 = output_state(x, g.lam)[1] - state[0]
    d_s2 = dx[1] - (1 - g.lam) * dx[3] - deriv[0]
    assert d_s2 == pytest.approx(-g.c[1] * s2)
    assert deriv[0] == pytest.approx((sig["z"][0] - state[0]) / g.filter_tau)


def test_dsc_and_smc_errors_vanish_on_the_reference_trajectory(scenario):
    """At x = x_ref(t) the lumped inverse puts y on y_r: e = 0, x3 − x3_ref = 0."""
    for name in ("dsc_y", "smc_y"):
        ctrl = _build(scenario, name)
        t = 1.3
        y_r, dy_r, _, x3_ref, x4_ref = _ref(ctrl, t)
        lam = ctrl.gains.lam
        x = np.array([y_r + (1 - lam) * x3_ref, dy_r + (1 - lam) * x4_ref, x3_ref, x4_ref])
        state = np.zeros(ctrl.n_states)
        sig = ctrl.evaluate(t, x, state)[2]
        assert sig["S"][0] == pytest.approx(0, abs=1e-12)
        assert sig["S"][2:] == pytest.approx([0, 0], abs=1e-12)


def test_lqr_on_y_weights_the_error_of_y(scenario):
    """T maps x − x_ref to (y − y_r, ẏ − ẏ_r, x3 − x3_ref, x4 − x4_ref); K stabilizes eq. 8."""
    ctrl = _build(scenario, "lqr_y")
    lam, t = ctrl.gains.lam, 2.1
    x_ref, _ = ctrl.reference_state(t)
    y_r, dy_r, _, x3_ref, x4_ref = _ref(ctrl, t)
    x = x_ref + RNG.normal(size=4)
    y, dy = output_state(x, lam)
    want = [y - y_r, dy - dy_r, x[2] - x3_ref, x[3] - x4_ref]
    np.testing.assert_allclose(output_transform(lam) @ (x - x_ref), want, atol=1e-12)
    q, _ = ctrl.weights()
    assert np.linalg.eigvalsh(q).min() > 0  # T is invertible, so Q is positive definite
    phi, gamma = zoh_matrices(ctrl.task.plant, ctrl.task.control_period)
    assert np.abs(np.linalg.eigvals(phi - np.outer(gamma, ctrl.K))).max() < 1


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("dsc_y.lam", 1.0, "dsc_y.lam must be in [0, 1), got 1.0"),
        ("smc_y.kappa", -1.0, "smc_y.kappa must be >= 0, got -1.0"),
        ("lqr_y.lam", -0.1, "lqr_y.lam must be in [0, 1), got -0.1"),
        ("dsc_y.c", [1.0, 0.0], "dsc_y.c must be 2 numbers > 0, got [1.0, 0.0]"),
        ("smc_y.boundary", 0.0, "smc_y.boundary must be > 0"),
        ("smc_y.pole", -2.0, "smc_y.pole must be > 0, got -2"),
        ("dsc_y.filter_tau", 0.0, "dsc_y.filter_tau must be > 0, got 0"),
        ("dsc_y.kappa", float("nan"), "dsc_y.kappa must be a finite number, got nan"),
        ("lqr_y.torque_weight", -1.0, "lqr_y.torque_weight must be > 0, got -1"),
        ("lqr_y.weights", [1.0, 1.0, 1.0], "lqr_y.weights must be 4 numbers > 0"),
    ],
)
def test_bad_gains_give_one_line_errors(scenario, key, value, message):
    section, field = key.split(".")
    with pytest.raises(ParameterError) as err:
        CONTROLLERS[section](scenario.task("mujoco"), {}, **{field: value})
    assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("name", BASELINES)
def test_shipped_baseline_gains_close_a_stable_loop_on_the_linearized_beam(scenario, name):
    """The tuning's first criterion (BEAM.md §12), at the gains table1-beam ships."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        "beam_linear", Path(__file__).resolve().parents[2] / "scripts" / "beam_linear.py"
    )
    beam_linear = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(beam_linear)
    jac, orders, _ = beam_linear.closed_loop(scenario, 10, scenario.rig.link_damping, name=name)
    assert np.all(orders == 1.0)
    assert np.linalg.eigvals(jac).real.max() < 0


@pytest.mark.parametrize("name", BASELINES)
def test_shipped_baseline_gains_hold_every_constraint_through_the_start_on_the_beam(name):
    """BEAM.md §12: on table1-beam (ideal actuator) every baseline holds every bound; the
    first second is the start transient, where x2's bound is the tightest."""
    s = load_scenario("table1-beam", {"simulation.t_end": 1.0})
    m = simulate(s, "beam", name, segments=10).metrics
    assert m["status"] == "ok", m.get("message")
    assert m["constraints_satisfied"] and max(m["constraint_ratio"]) < 1.0
