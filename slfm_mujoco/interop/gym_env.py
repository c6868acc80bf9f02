"""The SLFM as a Gymnasium environment: ``gymnasium.make("slfm_mujoco/SLFM-v0", ...)``.

Needs the optional extra ``gym`` (``pip install -e ".[gym]"``). Importing this module
registers the id (Gymnasium ≥ 1.0 has no plugin entry points), so either
``import slfm_mujoco.interop.gym_env`` first or name the module in the id:
``gymnasium.make("slfm_mujoco.interop.gym_env:slfm_mujoco/SLFM-v0")``.

One step is one control period T_c of the scenario, through the compiled sequence that
:func:`slfm_mujoco.sim.closed_loop.run_loop` steps too
(:class:`~slfm_mujoco.sim.engine.Loop`): the torque u = a τ_max goes through
the scenario's rig (``[rig]``: actuator input, computation delay), is held over the period's
physics steps, the rig's sensors sample the joints, and the scenario's disturbance d(t_k)
(``scenario_disturbance``) acts over the period. So
a policy that returns a registered controller's torque reproduces ``slfm simulate`` of that
controller (``tests/interop/test_interop.py``).

=============  ==================================================================
observation    (x1, x2, x3, x4) measured [rad, rad/s, rad, rad/s], y_d [rad], ẏ_d
               [rad/s], at t_k; the measurement is what the rig's sensors read (the true
               state with the ideal rig), plus Gaussian noise of standard deviations
               ``measurement_noise`` (none by default); ``reset(seed=...)`` seeds both;
               clipped to the box ±(2 max_t k_ci + 10 σ_i), ±Σ|a_k|, ±Σ|a_k| ω_k
action         a ∈ [−1, 1], the torque u = a τ_max [N·m] (``torque_limit`` τ_max); an
               action outside is clipped
reward         −T_c [((y − y_d)/e₀)² + ρ a² + κ Σ_i max(0, |x_i|/k_ci − 1 + δ)²/δ²] at
               t_{k+1}, e₀ = ``error_scale`` (default 0.02 rad, the paper's tracking
               claim), ρ = ``torque_weight`` (default 0.01), κ = ``constraint_weight``
               (default 0), δ = :data:`CONSTRAINT_ZONE`: a penalty that grows from 0 at
               0.8 k_ci to κ at the bound; the return approximates −∫ of the same
               integrand [s]. A breach also costs ``breach_penalty`` (default 0) times
               the time it leaves, t_end − t_{k+1} [s]: ending the episode early must not
               pay (with negative rewards it would otherwise)
terminated     a constraint breach |x_i(t_{k+1})| ≥ k_ci(t_{k+1}) (Table 1's k_c), or a
               non-finite state
truncated      t_{k+1} reaches the scenario's t_end (n_control steps); a step after that,
               or after a non-finite state, is refused until ``reset()``
render         ``render_mode="rgb_array"``: a frame of the video renderer
               (:class:`~slfm_mujoco.outputs.render.ArmRenderer`), the link bent by α,
               the reference ghost at y_d
=============  ==================================================================

The ``rig`` argument holds entries of the scenario's ``[rig]`` table (as ``--set rig.K=V``),
for example ``rig={"actuator": "torque", "torque_limit": 5.0, "gauge_noise": 1e-4}``.
``info`` holds the true state ``x``, ``x_measured``, the torque ``u`` asked, ``u_applied``
(after the actuator's limit) and ``u_asked`` (what the applied command asked for).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from slfm_mujoco.checks import check_nonnegative, check_positive
from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim import engine
from slfm_mujoco.sim.closed_loop import scenario_disturbance
from slfm_mujoco.sim.plants import make_plant

ENV_ID = "slfm_mujoco/SLFM-v0"
DEFAULT_TORQUE_LIMIT = 5.0
"""τ_max [N·m] with the ideal actuator (the ``torque`` actuator's default τ_max)."""
OBSERVATION_NAMES = ("x1", "x2", "x3", "x4", "y_d", "y_d_dot")
OBSERVATION_MARGIN = 2.0
"""The observation box of x_i is ± this times max_t k_ci (plus the noise's NOISE_SIGMAS σ_i):
a state inside the constraints, and the breaching state of a terminating step, fit in it."""
NOISE_SIGMAS = 10.0
CONSTRAINT_ZONE = 0.2
"""δ of the reward's constraint penalty: it acts over the last 20 % before each bound."""


class SlfmEnv(gymnasium.Env):
    """Tracking the scenario's reference with the flexible link (module docstring).

    Args:
        scenario: Built-in scenario name or TOML path.
        plant: ``mujoco``, ``integer``, ``fractional`` or ``beam``.
        rig: Entries of the scenario's ``[rig]`` table.
        overrides: Other dotted scenario keys, as ``slfm simulate --set``.
        segments: Beam segments (``plant="beam"`` only).
        torque_limit: τ_max [N·m], the torque of action 1; default: the rig's (``torque``:
            its τ_max; ``dc_motor``: its stall torque C1 V_max), else
            :data:`DEFAULT_TORQUE_LIMIT`.
        measurement_noise: Standard deviations (4,) of the noise on x [rad, rad/s, ...].
        error_scale: e₀ [rad] of the reward.
        torque_weight: ρ of the reward.
        constraint_weight: κ of the reward's constraint penalty.
        breach_penalty: Cost of a breach per second of the episode it leaves.
        render_mode: None or ``rgb_array``.
        width: Frame width [px].
        height: Frame height [px].
        camera: Renderer camera (``top``, ``perspective``, ``top+perspective``, ...).
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        scenario: str = "table1-tuned",
        plant: str = "mujoco",
        rig: Mapping[str, Any] | None = None,
        overrides: Mapping[str, Any] | None = None,
        segments: int | None = None,
        torque_limit: float | None = None,
        measurement_noise: Sequence[float] | float = 0.0,
        error_scale: float = 0.02,
        torque_weight: float = 0.01,
        constraint_weight: float = 0.0,
        breach_penalty: float = 0.0,
        render_mode: str | None = None,
        width: int = 320,
        height: int = 240,
        camera: str = "top",
        **unknown: Any,
    ) -> None:
        if unknown:
            known = [
                k
                for k in inspect.signature(SlfmEnv.__init__).parameters
                if k not in ("self", "unknown")
            ]
            raise ParameterError(
                f"unknown environment option {sorted(unknown)[0]!r}; known: {', '.join(known)}"
            )
        for name, table in (("rig", rig), ("overrides", overrides)):
            if table is not None and not isinstance(table, Mapping):
                raise ParameterError(
                    f"{name} must be a mapping of scenario keys to values, got {table!r}"
                )
        settings = {**{f"rig.{k}": v for k, v in (rig or {}).items()}, **(overrides or {})}
        self.scenario = load_scenario(scenario, settings)
        self.plant_kind = plant
        self.body = make_plant(plant, self.scenario, segments)
        sim = self.scenario.simulation
        self.control_period = sim.control_period
        self.rig = self.scenario.rig
        self.n_steps = sim.n_control
        self._disturbance = scenario_disturbance(self.scenario, self.n_steps)
        self._loop = self._new_loop(self.rig)
        self.samples, self.substeps = self._loop.rig.samples, self._loop.rig.substeps
        if torque_limit is None:
            torque_limit = {
                "torque": self.rig.torque_limit,
                "dc_motor": self.rig.motor_gain * self.rig.voltage_limit,
            }.get(self.rig.actuator, DEFAULT_TORQUE_LIMIT)
        self.torque_limit = check_positive("torque_limit", torque_limit)
        try:
            noise = (
                np.broadcast_to(np.asarray(measurement_noise, dtype=float), (4,)).copy()
                if np.ndim(measurement_noise) in (0, 1) and np.size(measurement_noise) in (1, 4)
                else None
            )
        except (TypeError, ValueError):  # e.g. "abc"
            noise = None
        if noise is None or not np.all(np.isfinite(noise)) or np.any(noise < 0):
            raise ParameterError(
                f"measurement_noise must be 1 or 4 numbers >= 0, got {measurement_noise!r}"
            )
        self.measurement_noise = noise
        self.error_scale = check_positive("error_scale", error_scale)
        self.torque_weight = check_nonnegative("torque_weight", torque_weight)
        self.constraint_weight = check_nonnegative("constraint_weight", constraint_weight)
        self.breach_penalty = check_nonnegative("breach_penalty", breach_penalty)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ParameterError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        for name, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                raise ParameterError(f"{name} must be an integer number of pixels, got {value!r}")
        self._frame = (int(width), int(height), str(camera))
        self._segments = segments
        self._renderer: Any = None  # an ArmRenderer, made at the first render()
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        cons, ref = self.scenario.constraints, self.scenario.reference
        high = np.concatenate(
            (
                OBSERVATION_MARGIN * (np.asarray(cons.mean) + np.abs(cons.amplitude))
                + NOISE_SIGMAS * self.measurement_noise,
                [
                    ref.bound,
                    sum(abs(a) * w for a, w in zip(ref.amplitudes, ref.frequencies, strict=True)),
                ],
            )
        )
        self.observation_space = spaces.Box(-high, high, dtype=np.float64)
        self._k = 0
        self._diverged = False
        self._x = np.asarray(self.scenario.x0, dtype=float)
        self._x_m = self._x.copy()

    def _new_loop(self, rig) -> engine.Loop:
        """The plant reset at x0 behind ``rig`` (the compiled rig sequence, one episode)."""
        x0 = np.asarray(self.scenario.x0, dtype=float)
        return engine.Loop(
            self.body,
            x0,
            rig,
            self.control_period,
            self.n_steps,
            self._disturbance,
            self.scenario.model if rig.velocity == "observer" else None,
            record=False,
        )

    @property
    def time(self) -> float:
        """t_k [s] of the current observation."""
        return self._k * self.control_period

    @property
    def state(self) -> np.ndarray:
        """The plant's true state x(t_k) (4,), paper coordinates."""
        return self._x.copy()

    def _observation(self) -> np.ndarray:
        ref, t = self.scenario.reference, self.time
        x_m = self._x_m
        if np.any(self.measurement_noise > 0):
            x_m = x_m + self.measurement_noise * self.np_random.standard_normal(4)
        obs = np.concatenate((x_m, [float(ref.value(t)), float(ref.value(t, 1))]))
        return np.clip(obs, self.observation_space.low, self.observation_space.high)

    def _info(self, u: float = 0.0, u_applied: float = 0.0, u_asked: float = 0.0) -> dict[str, Any]:
        return {
            "t": self.time,
            "x": self.state,
            "x_measured": self._x_m.copy(),
            "u": u,
            "u_applied": u_applied,
            "u_asked": u_asked,
            "k_c": self.scenario.constraints.kc(self.time),
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Back to the scenario's x0 at t = 0; ``seed`` seeds every noise of the episode.

        The rig's sensors draw from a generator seeded by the next draw of ``np_random``
        (the environment's seed replaces ``rig.seed``), the measurement noise from
        ``np_random`` itself.
        """
        super().reset(seed=seed)
        if options:
            raise ParameterError(f"reset takes no options, got {sorted(options)}")
        self._k = 0
        self._diverged = False
        seed = int(self.np_random.integers(2**62))
        self._loop = self._new_loop(dataclasses.replace(self.rig, seed=seed))
        self._x_m = self._loop.x_m
        self._x = self.body.x
        return self._observation(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Hold u = clip(a, −1, 1) τ_max over one control period."""
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (1,) or not math.isfinite(a[0]):
            raise ParameterError(f"action must be one finite number, got {action!r}")
        if self._k >= self.n_steps or self._diverged:
            raise SlfmError(
                f"the episode has ended (t = {self.time:g} s, t_end = "
                f"{self.scenario.simulation.t_end:g} s); call reset()"
            )
        a_c = float(np.clip(a[0], -1.0, 1.0))
        u = a_c * self.torque_limit
        # As run_loop: the rig around the plant, one control period (engine.period)
        code = self._loop.period(self._k, u, np.zeros(0))
        u_applied, u_asked = self._loop.applied
        self._k += 1
        self._x = self.body.x
        self._x_m = self._loop.x_m
        t1 = self.time
        finite = code == engine.OK and bool(np.all(np.isfinite(self._x)))
        error = (
            (self._x[0] - float(self.scenario.reference.value(t1))) / self.error_scale
            if finite
            else 0.0
        )
        kc = self.scenario.constraints.kc(t1)
        near = np.maximum(np.abs(self._x) / kc - 1 + CONSTRAINT_ZONE, 0.0) if finite else 0.0
        penalty = self.constraint_weight * float(np.sum(near**2)) / CONSTRAINT_ZONE**2
        reward = -self.control_period * (error**2 + self.torque_weight * a_c**2 + penalty)
        breach = finite and bool(np.any(np.abs(self._x) >= kc))
        terminated = breach or not finite
        if terminated:
            reward -= self.breach_penalty * (self.scenario.simulation.t_end - t1)
        truncated = not terminated and self._k >= self.n_steps
        if not finite:
            self._diverged = True
            self._x = np.zeros(4)  # observations stay finite; the episode is over
            self._x_m = np.zeros(4)
        return (
            self._observation(),
            float(reward),
            terminated,
            truncated,
            self._info(u, u_applied, u_asked),
        )

    def render(self) -> np.ndarray | None:
        """An RGB frame (height, width, 3) uint8 with ``render_mode="rgb_array"``."""
        if self.render_mode is None:
            return None
        from slfm_mujoco.outputs.render import ArmRenderer, plant_model

        if self._renderer is None:
            width, height, camera = self._frame
            model = plant_model(self.plant_kind, self.scenario.plant, self._segments)
            self._renderer = ArmRenderer(model, width, height, camera)
        y_d = float(self.scenario.reference.value(self.time))
        qpos = np.asarray(self.body.qpos, dtype=float)
        text = [
            ("time", f"{self.time:6.2f} s"),
            ("reference y_d", f"{y_d:+.3f} rad"),
            ("tip angle y", f"{self._x[0]:+.3f} rad"),
            ("hub angle theta", f"{self._x[0] - self._x[2]:+.3f} rad"),
        ]
        return self._renderer.render(
            qpos, reference_angle=y_d, text=text, footer=f"{self.scenario.name} | {self.plant_kind}"
        )

    def close(self) -> None:
        """Free the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="slfm_mujoco.interop.gym_env:SlfmEnv")
