"""The rl policy: the committed file runs with numpy alone; export, options, training."""

import json
import subprocess
import sys

import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.control.reference import Reference
from slfm_mujoco.control.rl import DEFAULT_POLICY, INPUT_SCALE, POLICY_DIR, MlpPolicy, policy_input
from slfm_mujoco.errors import ParameterError, SlfmError

NO_TORCH = """
import sys


class Refuse:  # an import of torch or Stable-Baselines3 now raises ImportError
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("torch", "stable_baselines3"):
            raise ImportError(name)


sys.meta_path.insert(0, Refuse())
from slfm_mujoco.sim.closed_loop import simulate
from slfm_mujoco.scenario.scenario import load_scenario
m = simulate(load_scenario("table1-rig", {"simulation.t_end": 0.3}), "mujoco", "rl").metrics
print(m["status"], m["peak_applied_torque"], "torch" in sys.modules)
"""


def test_the_committed_policy_runs_without_torch():
    out = subprocess.run(
        [sys.executable, "-c", NO_TORCH], capture_output=True, text=True, check=True
    ).stdout.split()
    assert out[0] == "ok" and float(out[1]) <= 5.0 and out[2] == "False"


def test_the_committed_policy_is_an_mlp_of_plain_arrays():
    policy = MlpPolicy.load(POLICY_DIR / DEFAULT_POLICY)
    assert policy.weights[0].shape[0] == len(INPUT_SCALE) and policy.weights[-1].shape[1] == 1
    assert policy.torque_limit == 5.0
    assert policy.meta["algorithm"] == "PPO" and policy.meta["timesteps"] > 0


def test_forward_pass_by_hand_and_the_file_round_trips(tmp_path):
    rng = np.random.default_rng(0)
    w = (rng.normal(size=(8, 3)), rng.normal(size=(3, 1)))
    b = (rng.normal(size=3), rng.normal(size=1))
    policy = MlpPolicy(w, b, "tanh", "clip", 5.0, {"algorithm": "test"})
    f = rng.normal(size=8)
    assert policy(f) == pytest.approx(
        float(np.clip(np.tanh(f @ w[0] + b[0]) @ w[1] + b[1], -1, 1)[0])
    )
    policy.save(tmp_path / "p.npz")
    again = MlpPolicy.load(tmp_path / "p.npz")
    assert again(f) == policy(f) and again.meta == {"algorithm": "test"}


def test_policy_input_is_the_scaled_errors_and_reference_derivatives():
    ref = Reference((1.0, 1.0), (1.0, 2.0))
    x = np.array([0.3, -0.2, 0.01, 0.5])
    t = 0.7
    yd = [float(ref.value(t, k)) for k in range(4)]
    expected = np.array([x[0] - yd[0], x[1] - yd[1], x[2], x[3], *yd]) / INPUT_SCALE
    np.testing.assert_allclose(policy_input(x, ref, t), expected, rtol=1e-15)


def test_a_file_that_is_not_a_policy_is_refused(tmp_path):
    np.savez(tmp_path / "x.npz", a=np.zeros(3))
    with pytest.raises(ParameterError, match="is not a policy file"):
        MlpPolicy.load(tmp_path / "x.npz")


def test_train_rl_without_the_extra_is_one_line_exit_2(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    code = main(["train-rl", "--timesteps", "10", "--out", str(tmp_path / "t")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and 'pip install -e ".[rl]"' in err[0]


def test_training_resumes_and_exports_the_policy_it_trained(tmp_path):
    pytest.importorskip("stable_baselines3")
    from slfm_mujoco.interop.rl_train import FILES, PpoSettings, train

    tiny = PpoSettings(n_steps=64, batch_size=32, n_epochs=1, hidden=(8,), expert="")
    first = train(64, 3, tmp_path, tiny)  # train() checks the export against SB3's predict
    assert first["timesteps"] == 64
    again = train(128, 3, tmp_path, tiny)
    assert again["timesteps"] == 128 and again["wall_time_s"] >= first["wall_time_s"]
    assert json.loads((tmp_path / FILES["summary"]).read_text())["timesteps"] == 128
    assert MlpPolicy.load(tmp_path / FILES["policy"]).weights[0].shape == (8, 8)
    assert (tmp_path / FILES["figure"]).is_file()
    with pytest.raises(SlfmError, match="holds a run of seed 3"):
        train(256, 4, tmp_path, tiny)


def test_reward_penalizes_the_last_fifth_before_a_bound_and_a_breach():
    pytest.importorskip("gymnasium")
    from slfm_mujoco.interop.gym_env import CONSTRAINT_ZONE, SlfmEnv

    env = SlfmEnv(
        "table1-rig",
        rig={"gauge_noise": 0.0},
        overrides={"simulation.t_end": 0.3},
        constraint_weight=3.0,
        breach_penalty=7.0,
    )
    env.reset(seed=0)
    total_near = 0.0
    for _ in range(env.n_steps):
        _, reward, terminated, truncated, info = env.step([1.0])  # full torque: x2 breaches
        x, kc = info["x"], info["k_c"]
        near = np.maximum(np.abs(x) / kc - 1 + CONSTRAINT_ZONE, 0.0)
        e = (x[0] - float(env.scenario.reference.value(env.time))) / env.error_scale
        penalty = 3.0 * np.sum(near**2) / CONSTRAINT_ZONE**2
        expected = -env.control_period * (e**2 + env.torque_weight + penalty)
        if terminated:
            expected -= 7.0 * (env.scenario.simulation.t_end - env.time)
        assert reward == pytest.approx(expected, rel=1e-12)
        total_near += penalty
        if terminated or truncated:
            break
    assert terminated and total_near > 0  # within 20 % of a bound, then beyond x2's
