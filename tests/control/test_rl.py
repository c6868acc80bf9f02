"""The rl policy: the committed file runs without torch; its kernel, export, training."""

import json
import subprocess
import sys

import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.control.reference import Reference
from slfm_mujoco.control.rl import (
    DEFAULT_POLICY,
    INPUT_SCALE,
    POLICY_DIR,
    MlpPolicy,
    NumpyRlController,
    RlController,
    policy_input,
)
from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim import engine
from slfm_mujoco.sim.closed_loop import (
    make_controller,
    run_loop,
    run_one,
    scenario_disturbance,
    simulate,
)
from slfm_mujoco.sim.plants import make_plant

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


def _random_policy(path, activation, squash, widths, seed, gain=1.0):
    """A random MLP of the given widths (N_FEATURES … 1) written to ``path``."""
    rng = np.random.default_rng(seed)
    shapes = list(zip(widths[:-1], widths[1:], strict=True))
    w = tuple(gain * rng.normal(size=s) / np.sqrt(s[0]) for s in shapes)
    b = tuple(0.1 * rng.normal(size=s[1]) for s in shapes)
    MlpPolicy(w, b, activation, squash, 2.0, {"algorithm": "random"}).save(path)
    return str(path)


def _both_paths(scenario, plant, **options):
    """(the compiled run's record, the numpy policy's Python-loop record) of one run."""
    compiled = simulate(scenario, plant, "rl", **options).trace
    body = make_plant(plant, scenario)
    assert engine.supported(body, make_controller("rl", scenario, plant, **options))
    ctrl = NumpyRlController(scenario.task(plant), scenario.controllers.get("rl"), **options)
    assert not engine.supported(body, ctrl)
    n, period = scenario.simulation.n_control, scenario.simulation.control_period
    d = scenario_disturbance(scenario, n)
    python = run_one(body, ctrl, scenario.x0, n, period, d, rig=scenario.rig)
    assert python.status == compiled.meta["status"] == "ok"
    return compiled, python


def _assert_close(compiled, python):
    # 1e-12 of each array's largest magnitude: the kernel's sums run in index order and its
    # tanh is libm's, numpy's @ (BLAS) and np.tanh round otherwise; over a run the
    # rounding stays near 1e-14 (a stable loop does not grow it).
    pairs = {
        "x": (compiled.x, python.x),
        "u": (compiled.u, python.u),
        "x_measured": (compiled.rig["x_measured"], python.rig["x_measured"]),
        "action": (compiled.internals["action"], python.internals["action"]),
    }
    for name, (got, want) in pairs.items():
        assert got.shape == want.shape, name
        assert np.max(np.abs(got - want)) <= 1e-12 * np.max(np.abs(want)), name


@pytest.mark.parametrize(
    ("name", "plant"),
    [("table1-rig", "mujoco"), ("table2-tuned", "mujoco"), ("table1", "integer")],
)
def test_the_compiled_policy_runs_the_numpy_policy_of_the_python_loop(name, plant):
    compiled, python = _both_paths(load_scenario(name, {"simulation.t_end": 0.4}), plant)
    _assert_close(compiled, python)


@pytest.mark.parametrize("activation", ["tanh", "relu"])
@pytest.mark.parametrize("squash", ["clip", "tanh"])
def test_every_activation_and_squash_runs_compiled_as_numpy(tmp_path, activation, squash):
    # Layers of unequal widths (8 → 7 → 3 → 5 → 1), and a gain that saturates the clip at
    # times, so that every branch of the kernel runs.
    path = _random_policy(tmp_path / "p.npz", activation, squash, (8, 7, 3, 5, 1), 1, 2.0)
    s = load_scenario("table1", {"simulation.t_end": 0.3})
    compiled, python = _both_paths(s, "fractional", policy=path)
    _assert_close(compiled, python)
    a = compiled.internals["action"][0]
    assert np.all(np.abs(a) <= 1.0) and np.any(np.abs(a) < 1.0)
    if squash == "clip":
        assert np.any(np.abs(a) == 1.0)


def test_a_one_layer_policy_is_linear_in_the_features(tmp_path):
    path = _random_policy(tmp_path / "p.npz", "relu", "tanh", (8, 1), 2, 0.1)
    policy = MlpPolicy.load(path)
    s = load_scenario("table1", {"simulation.t_end": 0.01})
    ctrl = RlController(s.task("integer"), {"policy": path})
    ctrl.reset(0.0, np.zeros(4))
    x = np.array([0.3, -0.2, 0.01, 0.5])
    f = policy_input(x, s.reference, 0.0)
    expected = np.tanh(f @ policy.weights[0][:, 0] + policy.biases[0][0])
    assert ctrl.update(0.0, x) == pytest.approx(2.0 * expected, rel=1e-14)
    assert ctrl.signals["action"] == pytest.approx([expected], rel=1e-14)


def test_a_policy_whose_layers_do_not_chain_is_refused(tmp_path):
    w = (np.zeros((8, 4)), np.zeros((3, 1)))
    MlpPolicy(w, (np.zeros(4), np.zeros(1)), "tanh", "clip", 5.0).save(tmp_path / "p.npz")
    with pytest.raises(ParameterError, match=r"layer 1 must be W1 \(4, n\) and b1 \(n,\)"):
        MlpPolicy.load(tmp_path / "p.npz")
    w = (np.zeros((8, 4)), np.full((4, 1), np.nan))  # the kernel would run it: refused first
    MlpPolicy(w, (np.zeros(4), np.zeros(1)), "tanh", "clip", 5.0).save(tmp_path / "n.npz")
    with pytest.raises(ParameterError, match="layer 1 has non-finite weights"):
        MlpPolicy.load(tmp_path / "n.npz")


def test_stacked_policies_run_side_by_side_and_shapes_must_match(tmp_path):
    # Controller.stack of two policies of one shape: one kernel call per update on (B, k)
    # rows gives each its compiled single run; a policy of another size does not stack.
    s = load_scenario("table1", {"simulation.t_end": 0.2})
    sim, task = s.simulation, s.task("integer")
    paths = [_random_policy(tmp_path / f"p{i}.npz", "tanh", "clip", (8, 6, 1), i) for i in (3, 4)]
    ctrls = [RlController(task, {"policy": p}) for p in paths]
    stacked = run_loop(
        [make_plant("integer", s) for _ in paths],
        RlController.stack(ctrls),
        np.array([s.x0, s.x0]),
        sim.n_control,
        sim.control_period,
        scenario_disturbance(s, sim.n_control),
    )
    for b, p in enumerate(paths):
        alone = simulate(s, "integer", "rl", policy=p).trace
        scale = np.abs(alone.u).max()
        np.testing.assert_allclose(stacked.u[b], alone.u, rtol=0, atol=1e-12 * scale)
    assert np.ptp(stacked.u[:, -1]) > 0  # two policies, two torques
    other = _random_policy(tmp_path / "q.npz", "tanh", "clip", (8, 5, 1), 5)
    with pytest.raises(SlfmError, match="cannot batch"):
        RlController.stack([ctrls[0], RlController(task, {"policy": other})])
