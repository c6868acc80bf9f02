"""Training the ``rl`` policy: PPO (Stable-Baselines3) on the Gymnasium environment.

Needs the optional extra ``rl`` (``pip install -e ".[rl]"``: Stable-Baselines3 and its
torch); running the trained policy needs numpy only (:mod:`slfm_mujoco.control.rl`).

Each episode is :class:`~slfm_mujoco.interop.gym_env.SlfmEnv` on :data:`TRAIN_SCENARIO`
(the rig: 5 N·m limit, encoder, noisy gauge, observer, 1 kHz, one sample of delay, link
damping) for :data:`EPISODE_SECONDS`, on a plant drawn from the fair Table 2's held-out
spread (:data:`~slfm_mujoco.studies.fair_table2.HELDOUT_VARY`: K_s, J_l, B_eq each × U(0.9, 1.1),
and the sensor-noise seed, :data:`~slfm_mujoco.studies.fair_table2.NOISE_VARY`): domain
randomization, so that the policy is not fitted to one plant. The reward is the
environment's with its constraint terms on (:data:`REWARD`): the tracking error, the
torque, a penalty growing over the last 20 % before each bound |x_i| < k_ci(t), and a breach
(which ends the episode) costing the return the rest of the episode would have had at
worst. The observation is :func:`~slfm_mujoco.control.rl.policy_input`, as the controller
computes it.

``slfm train-rl --timesteps N --seed S --out DIR`` (:func:`train`) writes to DIR
``model.zip`` (the SB3 checkpoint, after every rollout), ``monitor.csv`` (one row per
episode), ``policy.npz`` (the exported MLP), ``training.json`` (steps, simulated seconds,
wall time, summed over resumed sessions) and ``training_curve.png``. Run again with the
same DIR and a larger N, it resumes from the checkpoint.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from slfm_mujoco.control.rl import N_FEATURES, MlpPolicy, policy_input
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.interop.gym_env import SlfmEnv
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.trace import write_json
from slfm_mujoco.studies.fair_table2 import HELDOUT_VARY, NOISE_VARY

TRAIN_SCENARIO = "table1-rig"
EPISODE_SECONDS = 6.5
"""Length of a training episode [s]: one period 2π of Table 1's y_d, and the start."""
REWARD: dict[str, Any] = {
    "error_scale": 0.02,
    "torque_weight": 0.01,
    "constraint_weight": 10.0,
    "breach_penalty": 100.0,
}
"""The environment's reward settings: e₀ [rad], ρ, κ, and the breach's cost per second
left, 100 = the tracking term's integrand at an error of 0.2 rad, Table 1's initial one
(a breach costs more than tracking that badly for the rest of the episode). A cost of
2500 (1 rad) dwarfed the tracking terms: the critic could not fit the returns and PPO
lost the cloned policy within 50 000 steps (DESIGN.md §11)."""
FILES = {
    "model": "model.zip",
    "monitor": "monitor.csv",
    "policy": "policy.npz",
    "summary": "training.json",
    "figure": "training_curve.png",
}


@dataclasses.dataclass(frozen=True)
class PpoSettings:
    """PPO's settings (Stable-Baselines3 names); the defaults trained the committed policy."""

    n_steps: int = 4096
    """Environment steps per rollout (and per checkpoint)."""
    batch_size: int = 256
    """Minibatch size."""
    n_epochs: int = 10
    """Passes over each rollout."""
    learning_rate: float = 3e-5
    """Adam's step size (small: PPO fine-tunes a cloned policy)."""
    clip_range: float = 0.1
    """PPO's clip of the probability ratio."""
    target_kl: float = 0.01
    """Stop an update's epochs once the approximate KL divergence passes this."""
    gamma: float = 0.99
    """Discount per control period (a horizon of ~0.1 s at 1 kHz)."""
    gae_lambda: float = 0.95
    """GAE's λ."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden widths of the policy and value networks (tanh)."""
    log_std_init: float = -3.0
    """Initial log standard deviation of the Gaussian action (σ ≈ 0.05 τ_max)."""
    expert: str = "lqr"
    """The controller whose actions warm-start the actor (behaviour cloning) before PPO;
    empty: PPO from a random network."""
    expert_episodes: int = 8
    """Episodes of the expert on the randomized rig for the warm start."""
    expert_noise: float = 0.1
    """sd of the noise added to the expert's executed action (so the data cover the
    states around its path); the labels are its noise-free actions."""
    pretrain_epochs: int = 30
    """Supervised passes over the expert's data (actor and critic)."""


class RandomizedRig(gymnasium.Env):
    """The training environment: a new plant from the held-out spread at each reset."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, seed: int = 0, scenario: str = TRAIN_SCENARIO) -> None:
        self._scenario = scenario
        self._rng = np.random.default_rng(seed)
        self._nominal = load_scenario(scenario).plant
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(N_FEATURES,), dtype=np.float64)
        self.env = self._draw()

    def _draw(self) -> SlfmEnv:
        """SlfmEnv on a plant of the held-out spread and a noise seed (module docstring)."""
        overrides: dict[str, Any] = {"simulation.t_end": EPISODE_SECONDS}
        for vary in HELDOUT_VARY:
            field = vary.key.removeprefix("plant.")
            overrides[vary.key] = getattr(self._nominal, field) * vary.draw(self._rng)
        overrides[NOISE_VARY.key] = int(NOISE_VARY.draw(self._rng))
        return SlfmEnv(self._scenario, overrides=overrides, **REWARD)

    def _features(self, obs: np.ndarray) -> np.ndarray:
        return policy_input(obs[:4], self.env.scenario.reference, self.env.time)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """A new plant, then the environment's reset."""
        super().reset(seed=seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.env = self._draw()
        obs, info = self.env.reset(seed=int(self._rng.integers(2**31)))
        return self._features(obs), info

    def step(self, action):
        """One control period of the environment."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._features(obs), reward, terminated, truncated, info


def _sb3():
    try:
        import stable_baselines3
        import torch
    except ImportError:
        raise SlfmError(
            'Stable-Baselines3 is not installed; install the extra: pip install -e ".[rl]"'
        ) from None
    return stable_baselines3, torch


def expert_data(settings: PpoSettings, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(features (n, N_FEATURES), expert actions (n,), discounted returns (n,)).

    The expert (a registered controller, built for each episode's drawn plant and run on
    the rig's readings) drives :class:`RandomizedRig` with noise on its executed action.
    """
    from slfm_mujoco.sim.closed_loop import make_controller

    env = RandomizedRig(seed + 1)  # plants the PPO stream does not draw first
    rng = np.random.default_rng(seed + 2)
    feats, actions, returns = [], [], []
    for episode in range(settings.expert_episodes):
        obs, info = env.reset(seed=seed + 1 + episode)
        ctrl = make_controller(settings.expert, env.env.scenario)
        ctrl.reset(0.0, info["x_measured"])
        rewards = []
        done = False
        while not done:
            u = float(ctrl.update(env.env.time, info["x_measured"]))
            a = float(np.clip(u / env.env.torque_limit, -1.0, 1.0))
            feats.append(obs)
            actions.append(a)
            noisy = float(np.clip(a + settings.expert_noise * rng.standard_normal(), -1, 1))
            obs, reward, terminated, truncated, info = env.step([noisy])
            ctrl.applied(info["u_applied"], info["u_asked"])
            rewards.append(reward)
            done = terminated or truncated
        ret, acc = np.empty(len(rewards)), 0.0
        for k in range(len(rewards) - 1, -1, -1):
            acc = rewards[k] + settings.gamma * acc
            ret[k] = acc
        returns.append(ret)
    return np.array(feats), np.array(actions), np.concatenate(returns)


def pretrain(model, settings: PpoSettings, seed: int) -> dict[str, float]:
    """Behaviour cloning of the expert's actions, and the critic on its returns.

    Returns the final mean squared errors of the actor [action²] and the critic.
    """
    _, torch = _sb3()
    feats, actions, returns = expert_data(settings, seed)
    policy = model.policy
    x = torch.as_tensor(feats, dtype=torch.float32)
    a = torch.as_tensor(actions, dtype=torch.float32)[:, None]
    v = torch.as_tensor(returns, dtype=torch.float32)[:, None]
    optim = torch.optim.Adam(policy.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(seed)
    losses = (0.0, 0.0)
    for _ in range(settings.pretrain_epochs):
        for idx in torch.randperm(len(x), generator=gen).split(settings.batch_size):
            latent_pi, latent_vf = policy.mlp_extractor(policy.extract_features(x[idx]))
            actor = torch.mean((policy.action_net(latent_pi) - a[idx]) ** 2)
            critic = torch.mean((policy.value_net(latent_vf) - v[idx]) ** 2)
            optim.zero_grad()
            (actor + critic).backward()
            optim.step()
            losses = (float(actor.detach()), float(critic.detach()))
    return {"actor_mse": losses[0], "critic_mse": losses[1], "samples": len(x)}


def export_policy(model, torque_limit: float, meta: dict[str, Any]) -> MlpPolicy:
    """The PPO actor's deterministic map as an :class:`MlpPolicy` (tanh layers, clip)."""
    _, torch = _sb3()
    layers = [m for m in model.policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    layers.append(model.policy.action_net)
    weights = tuple(layer.weight.detach().cpu().numpy().astype(float).T for layer in layers)
    biases = tuple(layer.bias.detach().cpu().numpy().astype(float) for layer in layers)
    return MlpPolicy(weights, biases, "tanh", "clip", torque_limit, meta)


def training_figure(monitor: Path, out: Path, control_period: float) -> Path:
    """Each episode's cost (−return, log scale) and length against the training steps.

    From ``monitor.csv``; an episode that ended on a breach is marked apart.
    """
    from slfm_mujoco.outputs.plotting import FIGSIZE_TWO, new_figure, save_figure

    rows = [line.split(",")[:2] for line in monitor.read_text().splitlines()[2:] if line]
    data = np.array(rows, dtype=float).reshape(-1, 2)  # (episodes, 2): return, length
    fig = new_figure(FIGSIZE_TWO)
    ax_r, ax_l = fig.subplots(2, 1, sharex=True)
    if len(data):
        cost, length = -data[:, 0], data[:, 1]
        steps = np.cumsum(length)
        full = length == length.max()
        for ax, values in ((ax_r, cost), (ax_l, length * control_period)):
            ax.plot(steps[full], values[full], "o", ms=4, label="ran to t_end")
            ax.plot(steps[~full], values[~full], "x", ms=6, color="C3", label="breached")
        ax_r.set_yscale("log")
        ax_r.legend(loc="center right")
    ax_r.set_ylabel("episode cost (−return)")
    ax_l.set_ylabel("episode length [s]")
    ax_l.set_xlabel("environment steps (after the warm start)")
    ax_r.set_title(f"PPO on {TRAIN_SCENARIO}, held-out plant spread (slfm train-rl)")
    return save_figure(fig, out)


def train(
    timesteps: int,
    seed: int,
    out: Path,
    settings: PpoSettings | None = None,
) -> dict[str, Any]:
    """Train (or resume) PPO to ``timesteps`` steps in ``out``; export; the summary.

    Raises:
        SlfmError: The extra ``rl`` is missing, or ``out`` holds a run of another seed.
    """
    sb3, torch = _sb3()
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.monitor import Monitor

    settings = settings or PpoSettings()
    out.mkdir(parents=True, exist_ok=True)
    paths = {k: out / v for k, v in FILES.items()}
    summary = json.loads(paths["summary"].read_text()) if paths["summary"].is_file() else {}
    if summary and summary.get("seed") != seed:
        raise SlfmError(
            f"--out {str(out)!r} holds a run of seed {summary.get('seed')}, not {seed}; "
            "use another folder"
        )
    torch.set_num_threads(1)
    env = Monitor(
        RandomizedRig(seed), str(paths["monitor"]), override_existing=not paths["model"].is_file()
    )
    if paths["model"].is_file():
        model = sb3.PPO.load(paths["model"], env=env, device="cpu")
    else:
        model = sb3.PPO(
            "MlpPolicy",
            env,
            n_steps=settings.n_steps,
            batch_size=settings.batch_size,
            n_epochs=settings.n_epochs,
            learning_rate=settings.learning_rate,
            clip_range=settings.clip_range,
            target_kl=settings.target_kl,
            gamma=settings.gamma,
            gae_lambda=settings.gae_lambda,
            policy_kwargs={
                "net_arch": list(settings.hidden),
                "log_std_init": settings.log_std_init,
                "activation_fn": torch.nn.Tanh,
            },
            seed=seed,
            device="cpu",
            verbose=0,
        )
    wall_before = float(summary.get("wall_time_s", 0.0))
    start = time.perf_counter()
    warm = summary.get("warm_start")

    def progress(steps: int) -> None:
        """The model and the counts so far: a killed run resumes, its wall time kept."""
        model.save(paths["model"])
        wall = wall_before + time.perf_counter() - start
        write_json(
            paths["summary"],
            {"seed": seed, "timesteps": steps, "wall_time_s": wall, "warm_start": warm},
        )

    if not paths["model"].is_file() and settings.expert:
        warm = {"expert": settings.expert, **pretrain(model, settings, seed)}
        progress(0)

    class Checkpoint(BaseCallback):
        """:func:`progress` after each rollout."""

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            progress(int(self.model.num_timesteps))

    remaining = timesteps - model.num_timesteps
    if remaining > 0:
        model.learn(remaining, callback=Checkpoint(), reset_num_timesteps=False)
        model.save(paths["model"])
    wall = wall_before + time.perf_counter() - start
    period = env.unwrapped.env.control_period
    torque_limit = env.unwrapped.env.torque_limit
    summary = {
        "algorithm": "PPO",
        "seed": seed,
        "timesteps": int(model.num_timesteps),
        "simulated_seconds": float(model.num_timesteps * period),
        "wall_time_s": wall,
        "scenario": TRAIN_SCENARIO,
        "episode_seconds": EPISODE_SECONDS,
        "reward": REWARD,
        "settings": dataclasses.asdict(settings),
        "warm_start": warm,
        "randomization": [v.describe() + f" on {v.key}" for v in (*HELDOUT_VARY, NOISE_VARY)],
        "stable_baselines3": sb3.__version__,
        "torch": torch.__version__,
    }
    policy = export_policy(model, torque_limit, summary)
    probe = np.random.default_rng(0).normal(size=(16, N_FEATURES))
    predicted = model.predict(probe, deterministic=True)[0][:, 0]
    exported = np.array([policy(f) for f in probe])
    if not np.allclose(predicted, exported, atol=1e-5):  # a programming error, not the user's
        raise RuntimeError("the exported policy differs from the trained one")
    policy.save(paths["policy"])
    write_json(paths["summary"], summary)
    training_figure(paths["monitor"], paths["figure"], period)
    return summary
