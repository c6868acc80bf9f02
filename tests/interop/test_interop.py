"""python-control and Gymnasium bridges, against hand computations and the closed loop."""

import dataclasses
import json
import subprocess
import sys
import warnings

import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.control import CONTROLLERS
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.reduced import state_matrices

control = pytest.importorskip("control")
gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from slfm_mujoco.interop import gym_env as G  # noqa: E402
from slfm_mujoco.interop import linear as L  # noqa: E402
from slfm_mujoco.sim.closed_loop import make_controller, simulate  # noqa: E402

PARAMS = PlantParams()
A, B = state_matrices(PARAMS)
C = np.array([1.0, 0.0, 0.0, 0.0])


# -- python-control -----------------------------------------------------------------------


def test_exported_plant_is_A_B_C_and_its_poles_are_the_eigenvalues_of_A():
    sys = L.plant_system(PARAMS)
    np.testing.assert_array_equal(sys.A, A)
    np.testing.assert_array_equal(sys.B[:, 0], B)
    np.testing.assert_array_equal(sys.C[0], C)
    poles = np.sort_complex(control.poles(sys))
    np.testing.assert_allclose(poles, np.sort_complex(np.linalg.eigvals(A)), rtol=0, atol=1e-12)


def test_frequency_response_point_is_C_inverse_of_jw_minus_A_times_B():
    sys = L.plant_system(PARAMS)
    for w in (0.7, 18.4, 300.0):
        hand = C @ np.linalg.solve(1j * w * np.eye(4) - A, B)
        got = complex(np.squeeze(sys(1j * w)))
        assert abs(got - hand) <= 1e-12 * abs(hand)


def test_plant_dc_gain_is_infinite_and_closed_loop_dc_gain_is_one():
    # One pole at 0 (the hub turns freely): u → y has no finite static gain.
    assert np.min(np.abs(np.linalg.eigvals(A))) < 1e-12
    assert L.linear_summary(PARAMS).dc_gain is None
    # Closed loop r → y: −C (A − BK)⁻¹ B K₁ by hand, and 1 because the set point (r, 0, 0, 0)
    # is an equilibrium at u = 0 (row 2: x3 = 0; row 4: u = 0; so K₁ (x1 − r) = 0).
    k = L.lqr_gain(PARAMS)
    closed = L.closed_loop_system(PARAMS, k)
    a_cl = A - np.outer(B, k)
    hand = -C @ np.linalg.solve(a_cl, B * k[0])
    assert float(np.real(control.dcgain(closed))) == pytest.approx(hand, rel=1e-12)
    assert hand == pytest.approx(1.0, abs=1e-12)


def test_lqr_gain_solves_the_riccati_equation_and_stabilizes():
    k = L.lqr_gain(PARAMS)
    q = np.diag(L.LQR_STATE_WEIGHTS)
    r = L.LQR_TORQUE_WEIGHT
    p = control.care(A, B[:, None], q, r)[0]
    np.testing.assert_allclose(k, (B @ p) / r, rtol=1e-10)
    assert np.all(np.linalg.eigvals(A - np.outer(B, k)).real < 0)


def test_lqr_margins_match_a_direct_frequency_sweep():
    k = L.lqr_gain(PARAMS)
    summary = L.linear_summary(PARAMS, k)
    w = np.logspace(-2, 5, 200_001)
    rhs = np.broadcast_to(B, (w.size, 4))[..., None]
    loop = np.linalg.solve(1j * w[:, None, None] * np.eye(4) - A, rhs)[..., 0] @ k  # L(jω)
    mag, phase = np.abs(loop), np.degrees(np.unwrap(np.angle(loop)))
    crossing = np.flatnonzero(np.diff(np.sign(mag - 1.0)))
    assert crossing.size == 1  # one gain crossover
    i = crossing[0]
    assert summary.gain_crossover == pytest.approx(w[i], rel=1e-4)
    assert summary.phase_margin_deg == pytest.approx(180.0 + phase[i], abs=1e-2)
    # The phase stays above −180° at every frequency: an infinite gain margin.
    assert phase.min() > -180.0 and summary.gain_margin is None
    # LQR's return-difference inequality |1 + L(jω)| ≥ 1 (Kalman 1964): PM ≥ 60°.
    assert np.min(np.abs(1.0 + loop)) >= 1.0 - 1e-9 and summary.phase_margin_deg >= 60.0


def test_cli_linearize_prints_and_writes_a_bode_plot(tmp_path, capsys):
    bode = tmp_path / "bode.png"
    assert main(["linearize", "--bode", str(bode)]) == 0
    text = capsys.readouterr().out
    assert "poles:" in text and "zeros: none" in text and "DC gain: inf" in text
    assert "phase margin: " in text and "closed-loop DC gain r -> y: 1" in text
    assert bode.stat().st_size > 0
    assert main(["linearize", "--loop", "none", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["poles"]) == 4 and out["dc_gain"] is None and out["gain"] is None


@pytest.mark.parametrize(
    "args, message",
    [
        (["--scenario", "nope"], "unknown scenario 'nope'"),
        (["--set", "plant.k_s=-1"], "k_s"),
        (["--bode", "x.txt"], "figure path must end in"),
    ],
)
def test_cli_linearize_bad_input_exits_2(tmp_path, capsys, args, message):
    args = [a.replace("x.txt", str(tmp_path / "x.txt")) for a in args]
    assert main(["linearize", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("slfm linearize: error: ") and message in err and err.count("\n") == 1


def test_bad_gains_are_one_line_errors():
    with pytest.raises(SlfmError, match=r"^state-feedback gain K must be 4 finite numbers"):
        L.loop_system(PARAMS, [1.0, 2.0])
    with pytest.raises(SlfmError, match=r"^state_weights must be 4 numbers > 0"):
        L.lqr_gain(PARAMS, state_weights=(1, 1, 1, -1))


# -- Gymnasium ----------------------------------------------------------------------------

SHORT = {"simulation.t_end": 0.2}


def test_env_passes_gymnasiums_checker():
    env = gymnasium.make(G.ENV_ID, overrides=SHORT, render_mode="rgb_array", width=64, height=48)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 5
    env.close()


def test_a_thousand_random_steps_raise_no_warning():
    env = gymnasium.make(G.ENV_ID, overrides=SHORT)
    env.action_space.seed(3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=3)
        ends = 0
        for _ in range(1000):
            obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            assert env.observation_space.contains(obs) and np.isfinite(reward) and reward <= 0
            if terminated or truncated:
                ends += 1
                env.reset()
    assert ends >= 2  # 400 steps per episode at most


def test_same_seed_same_noisy_episode_and_another_seed_differs():
    def episode(seed):
        env = G.SlfmEnv(overrides={"simulation.t_end": 0.02}, measurement_noise=1e-3)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for k in range(env.n_steps):
            obs, *_ = env.step([np.sin(k)])
            out.append(obs)
        return np.array(out)

    first = episode(7)
    np.testing.assert_array_equal(first, episode(7))
    assert np.abs(first - episode(8)).max() > 1e-5


def test_termination_on_a_constraint_breach_and_truncation_at_t_end():
    env = G.SlfmEnv(overrides=SHORT, torque_limit=50.0)
    env.reset(seed=0)
    for _ in range(env.n_steps):
        _, _, terminated, truncated, info = env.step([1.0])
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert np.any(np.abs(info["x"]) >= info["k_c"])
    env.reset(seed=0)
    steps = 0
    truncated = False
    while not truncated:
        _, _, terminated, truncated, _ = env.step([0.0])
        assert not terminated
        steps += 1
    assert steps == env.n_steps and env.time == pytest.approx(0.2)


def test_reward_is_the_documented_tracking_and_torque_cost():
    env = G.SlfmEnv(overrides=SHORT, error_scale=0.05, torque_weight=0.3)
    env.reset(seed=0)
    obs, reward, *_ = env.step([0.5])
    e = (obs[0] - obs[4]) / 0.05
    assert reward == pytest.approx(-env.control_period * (e**2 + 0.3 * 0.25), rel=1e-12)


def policy_episode(env, ctrl):
    """Run ``ctrl`` as the policy (action = its torque / τ_max) for the whole episode."""
    obs, info = env.reset(seed=0)
    ctrl.reset(0.0, obs[:4])
    xs, us = [info["x"]], []
    for _ in range(env.n_steps - 1):
        u = ctrl.update(env.time, obs[:4])
        obs, _, terminated, truncated, info = env.step([u / env.torque_limit])
        ctrl.applied(info["u_applied"], info["u_asked"])
        assert not terminated
        xs.append(info["x"])
        us.append(u)
    return np.array(xs).T, np.array(us)


@pytest.mark.parametrize("plant", ["mujoco", "fractional"])
@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_controller_policy_through_the_env_reproduces_simulate(plant, name):
    env = G.SlfmEnv("table1-tuned", plant, overrides=SHORT, torque_limit=1000.0)
    reference = simulate(env.scenario, plant, name).trace
    xs, us = policy_episode(env, make_controller(name, env.scenario, plant))
    assert reference.meta["status"] == "ok" and reference.x.shape == xs.shape
    np.testing.assert_allclose(xs, reference.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(us, reference.u[:-1], rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_controller_policy_on_a_rig_reproduces_simulate(name):
    # table1-rig without its gauge noise (whose seed the environment's seed replaces): the
    # 5 N·m actuator, encoder, gauge quantum, HPF rates, 1-sample delay and link damping.
    env = G.SlfmEnv(
        "table1-rig", rig={"gauge_noise": 0.0}, overrides=SHORT, torque_limit=1000.0
    )  # the actuator clamps at 5 N·m, not the policy
    assert env.rig.actuator == "torque" and env.rig.delay == 1 and not env.rig.exact_sensors
    reference = simulate(env.scenario, "mujoco", name).trace
    assert reference.meta["status"] == "ok"
    xs, us = policy_episode(env, make_controller(name, env.scenario, "mujoco"))
    np.testing.assert_allclose(xs, reference.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(us, reference.u[:-1], rtol=0, atol=1e-9)


def test_rig_noise_follows_the_reset_seed():
    env = G.SlfmEnv("table1-rig", overrides={"simulation.t_end": 0.01})
    assert env.torque_limit == env.rig.torque_limit == 5.0

    def episode(seed):
        obs = [env.reset(seed=seed)[0]]
        obs += [env.step([0.1])[0] for _ in range(env.n_steps)]
        return np.array(obs)

    first = episode(1)
    np.testing.assert_array_equal(first, episode(1))
    assert np.abs(first[:, 2] - episode(2)[:, 2]).max() > 0  # the gauge's noise on x3


@pytest.mark.parametrize(
    "options, message",
    [
        ({"colour": "red"}, "unknown environment option 'colour'; known: scenario, plant"),
        ({"torque_limit": 0}, "torque_limit must be > 0"),
        ({"measurement_noise": [1, 2]}, "measurement_noise must be 1 or 4 numbers >= 0"),
        ({"render_mode": "human"}, "render_mode must be None or 'rgb_array'"),
        ({"plant": "rubber"}, "unknown plant 'rubber'"),
        ({"rig": {"colour": 1}}, "unknown key rig.colour; known in [rig]"),
        ({"overrides": {"plant.kk": 1}}, "unknown key plant.kk"),
    ],
)
def test_bad_environment_options_are_one_line_errors(options, message):
    # gymnasium.make would wrap render_mode="human" before the environment could refuse it.
    make = G.SlfmEnv if "render_mode" in options else lambda **o: gymnasium.make(G.ENV_ID, **o)
    with pytest.raises(SlfmError) as info:
        make(**options)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_cli_lqr_loop_uses_the_scenarios_lqr_weights_and_model(capsys):
    assert (
        main(["linearize", "--json", "--set", "lqr.torque_weight=0.4", "--set", "model.k_s=7.0"])
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    expected = L.lqr_gain(PARAMS.replace(k_s=7.0), L.LQR_STATE_WEIGHTS, 0.4)
    np.testing.assert_allclose(out["gain"], expected, rtol=1e-12)
    # The plant is still the physics' [plant]: its poles are those of A.
    poles = [complex(re, im) for re, im in out["poles"]]
    np.testing.assert_allclose(
        np.sort_complex(poles), np.sort_complex(np.linalg.eigvals(A)), atol=1e-12
    )


# -- the rig's linearization ------------------------------------------------------------------


def _quanser_abcd(j_eq, j_l, k_s, b_eq, c1, c2):
    """Quanser's RFL state-space model (ROTFLEX setup script), states (θ, α, θ̇, α̇), input V.

    A(3,:) = (0, K_s/J_eq, −(C2 + B_eq)/J_eq, 0), A(4,:) = (0, −K_s (J_l + J_eq)/(J_l J_eq),
    (C2 + B_eq)/J_eq, 0), B = (0, 0, C1/J_eq, −C1/J_eq), with C1 = η_g K_g η_m k_t/R_m and
    C2 = C1 K_g k_m; no link damping.
    """
    a = np.array(
        [
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, k_s / j_eq, -(c2 + b_eq) / j_eq, 0.0],
            [0.0, -k_s * (j_l + j_eq) / (j_l * j_eq), (c2 + b_eq) / j_eq, 0.0],
        ]
    )
    b = np.array([0.0, 0.0, c1 / j_eq, -c1 / j_eq])
    return a, b


def test_quanser_rig_linearization_is_quanser_abcd_and_its_poles():
    from slfm_mujoco.plant.reduced import rig_state_matrices
    from slfm_mujoco.scenario.scenario import load_scenario

    scenario = load_scenario("quanser-rig", {"rig.link_damping": 0.0})
    p, rig = scenario.plant, scenario.rig
    # SRV02 high gear, from the manual's constants (not the scenario's rounded C1, C2)
    c1 = 0.9 * 70 * 0.69 * 7.68e-3 / 2.6
    c2 = c1 * 70 * 7.68e-3
    rig = dataclasses.replace(rig, motor_gain=c1, back_emf=c2)
    a_q, b_q = _quanser_abcd(p.j_eq, p.j_l, p.k_s, p.b_eq, c1, c2)
    a, b = rig_state_matrices(p, rig)
    # paper x = T η with η = (θ, α, θ̇, α̇)
    t = np.array(
        [[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    )
    np.testing.assert_allclose(np.linalg.inv(t) @ a @ t, a_q, rtol=1e-13, atol=1e-10)
    np.testing.assert_allclose(np.linalg.inv(t) @ b, b_q, rtol=1e-13, atol=1e-10)


def test_slfm_linearize_quanser_rig_poles_voltage_input_and_delay(capsys):
    assert main(["linearize", "--scenario", "quanser-rig", "--loop", "none", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    # link damping zeta = 0.034: M q'' + diag(B_eq + C2, 2 zeta sqrt(K_s J_l)) q' + K q,
    # eigenvalues of the 4x4 companion by numpy (independent of the code's paper coordinates)
    j_eq, j_l, k_s, b_eq, c2 = 2.28e-3, 3.8e-3, 1.3, 0.015, 0.069
    m = np.array([[j_eq + j_l, j_l], [j_l, j_l]])
    d = np.diag([b_eq + c2, 2 * 0.034 * np.sqrt(k_s * j_l)])
    k = np.diag([0.0, k_s])
    a = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(m, k), -np.linalg.solve(m, d)]])
    hand = np.sort_complex(np.linalg.eigvals(a))
    got = np.sort_complex(np.array([complex(*z) for z in out["poles"]]))
    np.testing.assert_allclose(got, hand, rtol=0, atol=1e-9)
    expect = [-22.49, -8.85 - 21.96j, -8.85 + 21.96j, 0.0]  # the figures, 2 decimals
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(expect), atol=6e-3)
    assert out["input"] == "voltage [V]"
    assert out["delay"] == pytest.approx(2e-3) and out["delay_pade_pole"] == pytest.approx(-1e3)


def test_ideal_rig_linearization_is_eq_8():
    from slfm_mujoco.plant.reduced import rig_state_matrices
    from slfm_mujoco.plant.rig import RigParams

    a, b = rig_state_matrices(PARAMS, RigParams())
    np.testing.assert_allclose(a, A, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(b, B, rtol=1e-12, atol=1e-12)


def test_gymnasium_makes_the_env_from_a_fresh_interpreter_by_its_module_qualified_id():
    """Issue 33 item 7 as Gymnasium ≥ 1.0 allows it (it reads no plugin entry points):
    ``gymnasium.make("MODULE:ID")`` imports the registering module itself."""
    code = (
        "import sys, gymnasium\n"
        "assert 'slfm_mujoco' not in sys.modules\n"
        "env = gymnasium.make('slfm_mujoco.interop.gym_env:slfm_mujoco/SLFM-v0',\n"
        "                     overrides={'simulation.t_end': 0.01})\n"
        "obs, _ = env.reset(seed=0)\n"
        "print(type(env.unwrapped).__name__, obs.shape)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split()[0] == "SlfmEnv", done.stdout
