"""A policy trained by reinforcement learning, run from plain arrays (numpy only).

The policy is a small multilayer perceptron trained with Stable-Baselines3 on the package's
Gymnasium environment (:mod:`slfm_mujoco.interop.rl_train`, ``slfm train-rl``; extra
``rl``) and exported as a ``.npz`` of its weights, so that running it (``--controller rl``)
needs neither torch nor Stable-Baselines3. The file holds:

=================  ==========  ====================================================
key                shape       meaning
=================  ==========  ====================================================
``W0`` … ``W{L}``  (n_i, n_o)  weights of layer i (input on the left: h = f W + b)
``b0`` … ``b{L}``  (n_o,)      biases
``activation``     ()          hidden activation: ``tanh`` or ``relu``
``squash``         ()          output map to the action a ∈ [−1, 1]: ``clip`` (PPO's
                               Gaussian mean) or ``tanh`` (SAC's)
``torque_limit``   ()          τ_max [N·m]: u = a τ_max
``meta``           ()          JSON: algorithm, timesteps, seed, scenario, wall time
=================  ==========  ====================================================

The policy's input is :func:`policy_input` of the measured state and the reference: the
same function in training (:class:`~slfm_mujoco.interop.rl_train.PolicyInput`) and here, so
the controller on ``slfm simulate`` is the policy it was trained as. Memoryless: the
applied torque of ``applied`` is not needed.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from slfm_mujoco.control.base import Controller
from slfm_mujoco.control.reference import Reference
from slfm_mujoco.control.search import SearchDim
from slfm_mujoco.errors import ParameterError

POLICY_DIR = Path(__file__).with_name("policies")
"""Where the committed policies live (inside the package: they ship in the wheel)."""
DEFAULT_POLICY = "table1-rig.npz"
"""The committed policy, trained on ``table1-rig`` (``slfm train-rl``, DESIGN.md §11)."""
INPUT_SCALE = np.array([0.05, 0.5, 0.05, 2.0, 1.0, 1.0, 2.0, 4.0])
"""Scales of the policy's input features (:func:`policy_input`) [rad, rad/s, rad, rad/s,
rad, rad/s, rad/s², rad/s³]: a tracking error of 0.05 rad is one unit."""
N_FEATURES = len(INPUT_SCALE)
ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "tanh": np.tanh,
    "relu": lambda h: np.maximum(h, 0.0),
}
"""Hidden activations by the name a policy file gives."""
SQUASHES: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "clip": lambda a: np.clip(a, -1.0, 1.0),
    "tanh": np.tanh,
}
"""Output maps to a ∈ [−1, 1] by name."""


def policy_input(x: np.ndarray, reference: Reference, t: float) -> np.ndarray:
    """The policy's features (8,) of the measured x (4,) at t [s], scaled by INPUT_SCALE.

    (x1 − y_d, x2 − ẏ_d, x3, x4, y_d, ẏ_d, ÿ_d, y⃛_d): the tracking errors, the deflection
    and its rate, and the reference with three derivatives. For a y_d of two sines
    (Tables 1 and 2) y⁗_d is a linear function of y_d and ÿ_d, so these are all that the
    flat feedforward of ``lqr`` and ``mpc`` needs.
    """
    yd = [float(reference.value(t, k)) for k in range(4)]
    f = np.array([x[0] - yd[0], x[1] - yd[1], x[2], x[3], *yd])
    return f / INPUT_SCALE


@dataclasses.dataclass(frozen=True)
class MlpPolicy:
    """The exported MLP (module docstring): a ∈ [−1, 1] from the features."""

    weights: tuple[np.ndarray, ...]
    """W_i, (n_i, n_o) each."""
    biases: tuple[np.ndarray, ...]
    """b_i, (n_o,) each."""
    activation: str
    """Hidden activation, a key of ACTIVATIONS."""
    squash: str
    """Output map, a key of SQUASHES."""
    torque_limit: float
    """τ_max [N·m] of a = 1."""
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)
    """How it was trained (algorithm, timesteps, seed, scenario, wall time)."""

    def __call__(self, features: np.ndarray) -> float:
        """The action a ∈ [−1, 1] for the features (N_FEATURES,)."""
        h = features
        act = ACTIVATIONS[self.activation]
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = h @ w + b
            if i < len(self.weights) - 1:
                h = act(h)
        return float(SQUASHES[self.squash](h[0]))

    def save(self, path: Path) -> None:
        """Write the ``.npz`` (module docstring)."""
        arrays: dict[str, Any] = {f"W{i}": w for i, w in enumerate(self.weights)}
        arrays |= {f"b{i}": b for i, b in enumerate(self.biases)}
        np.savez(
            path,
            **arrays,
            activation=np.array(self.activation),
            squash=np.array(self.squash),
            torque_limit=np.array(self.torque_limit),
            meta=np.array(json.dumps(self.meta, sort_keys=True)),
        )

    @classmethod
    def load(cls, path: str | Path) -> MlpPolicy:
        """Read a ``.npz``; one-line errors for a missing or malformed file."""
        path = Path(path)
        if not path.is_file():
            raise ParameterError(f"rl.policy: no policy file {str(path)!r}")
        try:
            with np.load(path, allow_pickle=False) as data:
                layers = sum(1 for k in data.files if k.startswith("W"))
                weights = tuple(np.asarray(data[f"W{i}"], dtype=float) for i in range(layers))
                biases = tuple(np.asarray(data[f"b{i}"], dtype=float) for i in range(layers))
                activation, squash = str(data["activation"]), str(data["squash"])
                torque_limit = float(data["torque_limit"])
                meta = json.loads(str(data["meta"]))
        except (OSError, KeyError, ValueError) as exc:
            raise ParameterError(f"rl.policy: {str(path)!r} is not a policy file ({exc})") from None
        if activation not in ACTIVATIONS or squash not in SQUASHES or not layers:
            raise ParameterError(f"rl.policy: {str(path)!r} is not a policy file")
        return cls(weights, biases, activation, squash, torque_limit, meta)


@dataclasses.dataclass(frozen=True)
class RlGains:
    """The policy to run."""

    policy: str = DEFAULT_POLICY
    """Path of the ``.npz``; a bare name is looked up in the package's POLICY_DIR."""

    def __post_init__(self) -> None:
        if not isinstance(self.policy, str) or not self.policy:
            raise ParameterError(f"rl.policy must be a file name, got {self.policy!r}")

    @property
    def path(self) -> Path:
        """The file: ``policy`` itself if it has a folder, else in POLICY_DIR."""
        given = Path(self.policy)
        return given if given.parent != Path(".") else POLICY_DIR / given


class RlController(Controller):
    """The trained policy as a controller: u = a(features) τ_max (module docstring)."""

    name = "rl"
    gains_type: ClassVar[type] = RlGains
    search_space: ClassVar[tuple[SearchDim, ...]] = ()
    """Nothing to tune: its budget is training (``slfm train-rl --timesteps``)."""

    def __init__(self, task, table=None, **options) -> None:
        super().__init__(task, table, **options)
        self.policy = MlpPolicy.load(self.gains.path)

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """No states."""
        self.signals = {}

    def update(self, t: float, x: np.ndarray) -> float:
        """The torque a τ_max [N·m] for the measured x (4,) at t."""
        a = self.policy(policy_input(np.asarray(x, dtype=float), self.task.reference, t))
        self.signals = {"action": np.array([a])}
        return a * self.policy.torque_limit
