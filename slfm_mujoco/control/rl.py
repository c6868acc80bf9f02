"""A policy trained by reinforcement learning, run from plain arrays in a compiled kernel.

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

Two implementations of one map. :class:`MlpPolicy` is the numpy reference (training,
``interop/rl_train.py``, exports and checks it); :class:`RlController` runs the same
MLP in the compiled kernel :func:`evaluate_kernel`, its weights packed into one parameter
row (:data:`PARAMS`, :func:`pack_policy`) and the reference's y_d … y⃛_d tabulated on the
control grid, so a run is one compiled call of the engine (``sim/engine.py``), as for the
other built-in controllers. The kernel sums each neuron's inputs in index order where
numpy's ``@`` (BLAS) blocks them, and its tanh is libm's where numpy has its own: the two
agree to rounding, not bit for bit, and a closed-loop run of the kernel matches the numpy
policy stepped in the Python loop (:class:`NumpyRlController`) to 1e-12 of each array's
largest value (``tests/control/test_rl.py``; about 1e-14 over a 20 s run, DESIGN.md §11).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from slfm_mujoco.control.kernel import RL, KernelController, kernel_rows
from slfm_mujoco.control.layout import Layout
from slfm_mujoco.control.reference import Reference
from slfm_mujoco.control.search import SearchDim
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.jit import njit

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
ACTIVATION_CODES = {"tanh": 0, "relu": 1}
"""The kernel's code of each hidden activation (the ``activation`` field of PARAMS)."""
SQUASH_CODES = {"clip": 0, "tanh": 1}
"""The kernel's code of each output map (the ``squash`` field of PARAMS)."""
TANH, RELU = ACTIVATION_CODES["tanh"], ACTIVATION_CODES["relu"]
CLIP = SQUASH_CODES["clip"]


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

    def widths(self) -> tuple[int, ...]:
        """(n_0, …, n_L): N_FEATURES, each hidden width, 1; one-line error if they do not chain.

        Raises:
            ParameterError: A weight or bias of the wrong shape, or not finite.
        """
        widths = [N_FEATURES]
        if not self.weights or len(self.weights) != len(self.biases):
            raise ParameterError("rl.policy: needs as many biases as weights, at least one each")
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            if w.ndim != 2 or w.shape[0] != widths[-1] or b.shape != (w.shape[1],):
                raise ParameterError(
                    f"rl.policy: layer {i} must be W{i} ({widths[-1]}, n) and b{i} (n,), "
                    f"got {w.shape} and {b.shape}"
                )
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
                raise ParameterError(f"rl.policy: layer {i} has non-finite weights")
            widths.append(w.shape[1])
        if widths[-1] != 1:
            raise ParameterError(f"rl.policy: the last layer must have 1 output, got {widths[-1]}")
        return tuple(widths)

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
        if not (math.isfinite(torque_limit) and torque_limit > 0):
            raise ParameterError(f"rl.policy: {str(path)!r} has torque_limit {torque_limit:g}")
        policy = cls(weights, biases, activation, squash, torque_limit, meta)
        try:
            policy.widths()
        except ParameterError as exc:
            raise ParameterError(f"{exc} (in {str(path)!r})") from None
        return policy


PARAMS = Layout(
    ("torque_limit", 1),
    ("scale", N_FEATURES),
    ("layers", 1),
    ("activation", 1),
    ("squash", 1),
    ("width", 1),
    ("net", None),
)
"""The kernel's parameters p: τ_max, INPUT_SCALE, L + 1 layers, the activation's and the
squash's codes, the widest layer, then ``net``: the widths (n_0, …, n_L) and each layer's
W_i (n_i, n_o) row-major and b_i."""
P_TAU, P_SCALE, P_LAYERS, P_ACT, P_SQUASH, P_WIDTH, P_NET = PARAMS.offset(
    "torque_limit", "scale", "layers", "activation", "squash", "width", "net"
)
SIGNAL = Layout(("action", 1))
"""The kernel's signals sig: the action a ∈ [−1, 1]."""
SIGNALS = SIGNAL.signals()
(SIG_ACTION,) = SIGNAL.offset("action")


def pack_policy(policy: MlpPolicy) -> np.ndarray:
    """The parameter row (:data:`PARAMS`) of ``policy`` that :func:`evaluate_kernel` runs."""
    widths = policy.widths()
    layers = [
        np.concatenate((w.ravel(), b)) for w, b in zip(policy.weights, policy.biases, strict=True)
    ]
    return PARAMS.pack(
        torque_limit=policy.torque_limit,
        scale=INPUT_SCALE,
        layers=len(policy.weights),
        activation=ACTIVATION_CODES[policy.activation],
        squash=SQUASH_CODES[policy.squash],
        width=max(widths),
        net=np.concatenate((np.array(widths, dtype=float), *layers)),
    )


@njit
def evaluate_kernel(t: float, x, y, p, ref, du: float, deriv, sig) -> float:
    """U = a τ_max of one sample: the MLP (:class:`MlpPolicy`) of :func:`policy_input`.

    x (4,) the measured state, p (:data:`PARAMS`), ref (y_d, ẏ_d, ÿ_d, y⃛_d) at t; t, y,
    deriv and du unused (memoryless); writes sig (:data:`SIGNAL`). Each neuron is
    Σ_k h_k W_kj summed in k's order, then + b_j, then the activation (not on the output);
    the loop over j inside the loop over k is what the compiler vectorizes.
    """
    layers, width = int(p[P_LAYERS]), int(p[P_WIDTH])
    h, nxt = np.empty(width), np.empty(width)
    for i in range(2):
        h[i] = (x[i] - ref[i]) / p[P_SCALE + i]
        h[2 + i] = x[2 + i] / p[P_SCALE + 2 + i]
    for i in range(4):
        h[4 + i] = ref[i] / p[P_SCALE + 4 + i]
    act = int(p[P_ACT])
    at = P_NET + layers + 1  # the first layer's W_0
    for i in range(layers):
        n_in, n_out = int(p[P_NET + i]), int(p[P_NET + i + 1])
        bias = at + n_in * n_out
        w, acc = p[at:bias].reshape((n_in, n_out)), nxt[:n_out]  # views: the compiler
        acc[:] = 0.0  # vectorizes the loop over j on them (not on offsets into p)
        for k in range(n_in):  # row k of W_i: neuron j's sum stays in k's order
            hk = h[k]
            for j in range(n_out):
                acc[j] += hk * w[k, j]
        for j in range(n_out):
            s = nxt[j] + p[bias + j]
            if i < layers - 1:
                if act == TANH:
                    s = math.tanh(s)
                elif s < 0.0:  # relu; a NaN goes through, as np.maximum's
                    s = 0.0
            nxt[j] = s
        h, nxt = nxt, h
        at = bias + n_out
    a = h[0]
    if int(p[P_SQUASH]) == CLIP:  # a NaN goes through, as np.clip's
        if a > 1.0:
            a = 1.0
        elif a < -1.0:
            a = -1.0
    else:
        a = math.tanh(a)
    sig[SIG_ACTION] = a
    return a * p[P_TAU]


@njit
def update_rows(t: float, x, y, p, ref, du, deriv, sig, u) -> None:
    """:func:`evaluate_kernel` for B samples (leading axis B on every array)."""
    for b in range(x.shape[0]):
        u[b] = evaluate_kernel(t, x[b], y[b], p[b], ref[b], du[b], deriv[b], sig[b])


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


class RlController(KernelController):
    """The trained policy as a controller: u = a(features) τ_max (module docstring).

    ``policy`` is the :class:`MlpPolicy` read from the file (the numpy reference),
    ``params`` its packed row that the kernel runs (:func:`pack_policy`).
    """

    name = "rl"
    kernel_code = RL
    kernel_signals = SIGNALS
    gains_type: ClassVar[type] = RlGains
    batched: ClassVar[tuple[str, ...]] = ("params",)
    search_space: ClassVar[tuple[SearchDim, ...]] = ()
    """Nothing to tune: its budget is training (``slfm train-rl --timesteps``)."""

    def __init__(self, task, table=None, **options) -> None:
        super().__init__(task, table, **options)
        self.policy = MlpPolicy.load(self.gains.path)
        self.params = pack_policy(self.policy)
        """The kernel's parameters (:data:`PARAMS`); (B, k) when stacked."""

    def batch_key(self) -> tuple:
        """The clock, and the length of the packed policy (rows of one batch stack)."""
        return (*super().batch_key(), np.shape(self.params)[-1])

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Tabulate y_d and its first three derivatives on the control grid (no states)."""
        self._tabulate(t0, lambda task, t: [task.reference.value(t, k) for k in range(4)])
        self.signals = {}

    def update(self, t: float, x: np.ndarray) -> np.ndarray | float:
        """The torque a τ_max [N·m] for the measured x (4,) at t (:func:`evaluate_kernel`)."""
        u, self.signals = kernel_rows(update_rows, self, t, x, SIGNALS)
        return u if self.tasks is not None else float(u[0])


class NumpyRlController(RlController):
    """The same policy stepped by :class:`MlpPolicy` (numpy) in the Python loop; not registered.

    What ``rl`` ran as before its kernel, kept as the reference of the kernel's tests and
    of the benchmark (``scripts/bench_closed_loop.py`` part 9). It declares no
    ``kernel_code`` (the engine does not take it) and no ``batched`` (written for one
    sample, it stacks behind ``Sequential``).
    """

    batched = ()

    def update(self, t: float, x: np.ndarray) -> float:
        """The torque a τ_max [N·m] for the measured x (4,) at t, by numpy."""
        a = self.policy(policy_input(np.asarray(x, dtype=float), self.task.reference, t))
        self.signals = {"action": np.array([a])}
        return a * self.policy.torque_limit
