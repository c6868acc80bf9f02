"""Calibrate a scenario's plant to a recording with MuJoCo's system-identification toolbox.

``mujoco.sysid`` (the extra ``mujoco[sysid]``) does the work: the fitted keys are
``sysid.Parameter`` s of a ``ParameterDict``; :func:`sysid.build_residual_fn` rolls the
MJCF model out through ``mujoco.rollout`` under the recorded input and returns the
residuals; :func:`sysid.optimize` minimizes them with MuJoCo's own least squares
(``mujoco.minimize``, or scipy's); :func:`sysid.calculate_intervals` gives the 95 %
intervals from the Jacobian at the optimum. Three pieces are ours, each where the toolbox
does not know the rig (``README.md``, "Calibrating to a rig", says so):

1. **The model.** A key such as J_l sets several spec fields (the link's mass, centre and
   inertia) and the link damping B_l = 2 ζ_l √(K_s J_l) depends on K_s and J_l, so every
   candidate is compiled from the scenario by :func:`slfm_mujoco.plant.model.build_model`
   (the ``build_model`` hook of the residual), not by per-field spec modifiers.
2. **The input.** The toolbox resamples the control signal linearly to the physics step; a
   rig holds each command (zero-order hold) and applies it d samples late. The recorded u
   is therefore expanded here onto the physics grid, held and delayed by d T_s
   (:func:`applied_input`), and the toolbox's resampling is turned off.
3. **The residual** (its ``modify_residual`` hook). The joint positions of the rolled-out
   state at the sample times (not the position sensors: MuJoCo computes those before the
   step whose end time they are stamped with) against the readings, on the fit window
   only, each channel divided by its reading noise σ (the encoder's Δθ/√12, the gauge's
   √(Δα²/12 + σ_α²), at least :data:`NOISE_FLOOR`), so that the pooled variance the
   intervals assume is one noise, not two.

Parameters are fitted relative to their starting values (p = s·p₀, s near 1; ζ_l, which
may start at 0, relative to :data:`LINK_DAMPING_SCALE`), so the Jacobian's condition number
compares like with like. A key whose 95 % half-width is :data:`UNIDENTIFIABLE` of its value
or more (or infinite), or a key of the link the recording cannot see (:func:`link_unseen`),
is reported unidentifiable with that interval, the reason and the condition number, never
silently returned.

The model starts where the scenario's experiment does, its ``[initial]`` x0 (at rest at 0
for ``quanser-rig``: a rig switched on at rest, encoder and gauge zeroed). Table 1's scripted
disturbances d(t) are not a rig's: a scenario with ``plant.disturbance = true`` is refused
(``--set plant.disturbance=false`` to record and to fit).
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import os
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.identify.keys import scenario_value, with_values
from slfm_mujoco.identify.recording import Recording
from slfm_mujoco.plant.coordinates import paper_to_joint
from slfm_mujoco.plant.model import build_model, build_spec
from slfm_mujoco.plant.params import PLANT_FIELDS
from slfm_mujoco.plant.rig import MAX_DELAY, RIG_FIELDS
from slfm_mujoco.scenario.scenario import Scenario

FIT_KEYS = {
    "plant.k_s": "N·m/rad",
    "plant.b_eq": "N·m·s/rad",
    "plant.j_l": "kg·m²",
    "plant.j_eq": "kg·m²",
    "rig.motor_gain": "N·m/V",
    "rig.back_emf": "N·m·s/rad",
    "rig.link_damping": "–",
    "plant.friction": "N·m",
    "plant.breakaway": "N·m",
    "plant.hub_bias": "N·m",
}
"""The keys ``--fit`` takes, with their units."""
FRICTION_KEYS = ("plant.friction", "plant.breakaway", "plant.hub_bias")
"""The hub's dry friction (``plant/friction.py``): fitted by closed-loop rollouts only."""
ZERO_SCALE = {
    "plant.friction": 0.01,
    "plant.breakaway": 0.01,
    "plant.hub_bias": 0.01,
    "plant.b_eq": 0.01,
}
"""Unit of the relative value of a key that starts at 0 [its unit]."""
RESIDUAL_TRUST = 3.0
"""A fitted residual RMS above this many times the reading noise: the model does not
explain the recording, and the intervals (which assume it does) are not to be trusted."""
START_TOLERANCE = 10.0
"""Reading noises by which the scenario's ``[initial]`` may miss the first readings."""
DC_MOTOR_KEYS = ("rig.motor_gain", "rig.back_emf")
"""Keys that exist only on a ``dc_motor`` rig."""
LINK_DAMPING_SCALE = 0.01
"""Unit of the relative ζ_l (it may start at 0)."""
BOUND_FACTOR = 5.0
"""A fitted value stays within [p₀/5, 5 p₀] (and its key's range)."""
UNIDENTIFIABLE = 0.5
"""95 % half-width, relative to the value, at or above which a key is unidentifiable."""
LINK_KEYS = ("plant.k_s", "rig.link_damping")
"""Keys seen only through the link's deflection (J_l is seen through the hub as well)."""
NOISE_FLOOR = 1e-6
"""Smallest reading noise σ [rad] a channel is weighted by (an exact reading)."""
STABLE_STEP = {"rk4": 2.0, "euler": 1.4}
"""ω dt of the stiffest candidate link mode an explicit integrator is allowed (RK4 is
stable to 2.83, MuJoCo's semi-implicit Euler to 2; the margin leaves the inertias room to
fall by half). K_s's upper bound follows (at the starting inertias)."""
UNSTABLE_RESIDUAL = 1e6
"""Weighted residual of every sample where a trial point's rollout is unstable [σ]."""
JOINTS = ("hub", "link")
"""MJCF joints of θ and α."""
CHANNELS = ("theta", "alpha")
"""The readings a residual may compare (``--channels``)."""
CONFIDENCE = 0.95
Z95 = 1.959963984540054
"""The normal 97.5 % quantile: a 95 % half-width of a spread's sd."""
CLOSED_LOOP_DIFF_STEP = 1e-2
"""scipy's relative finite-difference step in a closed-loop fit (``--optimizer scipy``): a
1 % step steps over the residual's small jumps (a stick that moves by one physics step)
and sees its trend; what the real rig of RIG.md needed. ``mujoco.minimize`` keeps its own
step, which was the better one on the synthetic recordings."""
MINIMIZE_OPTIONS = {"mujoco": {"mu_factor": 10.0}}
"""Options of the backend: ``mujoco.minimize`` raises its regularizer tenfold (not by
10^0.1) after a failed step, so that a flat direction (an unidentifiable key) costs a few
rollouts, not a hundred."""


def check_fit_keys(keys: Sequence[str], scenario: Scenario) -> list[str]:
    """The fit keys, checked against :data:`FIT_KEYS` and the scenario's actuator."""
    if not keys:
        raise SlfmError(f"give at least one --fit KEY; choose from {', '.join(FIT_KEYS)}")
    out = []
    for key in keys:
        if key == "rig.delay":
            raise SlfmError(
                f"rig.delay is a whole number of samples (0 to {MAX_DELAY}), not a "
                "continuous parameter: fit with --set rig.delay=0, =1, ... and keep "
                "the smaller residual"
            )
        if key not in FIT_KEYS:
            raise SlfmError(
                f"--fit {key!r} is not a fittable key; choose from {', '.join(FIT_KEYS)}"
            )
        if key in DC_MOTOR_KEYS and scenario.rig.actuator != "dc_motor":
            raise SlfmError(
                f"--fit {key} needs a dc_motor rig; the scenario's rig.actuator "
                f"is {scenario.rig.actuator!r}"
            )
        if key in out:
            raise SlfmError(f"--fit {key} is given twice")
        out.append(key)
    return out


def check_input(recording: Recording, scenario: Scenario) -> None:
    """Refuse an input that cannot be the scenario's actuator's (10× its limit or more)."""
    rig = scenario.rig
    limit = rig.control_limit
    bad = np.flatnonzero(np.abs(recording.u) >= 10.0 * limit)
    if bad.size:
        unit = "V" if rig.actuator == "dc_motor" else "N·m"
        raise SlfmError(
            f"{recording.row(bad[0])}: |u| = "
            f"{abs(recording.u[bad[0]]):.4g} is 10x the rig's limit ±{limit:g} {unit} "
            f"or more (rig.actuator = {rig.actuator!r}); wrong unit or wrong scenario?"
        )


def applied_input(recording: Recording, dt: float, delay: float) -> tuple[np.ndarray, np.ndarray]:
    """(times (m,), input (m, 1)) on the physics grid k dt: u held, applied ``delay`` s late.

    u(t) = u[j] for t_j ≤ t − delay < t_{j+1}; 0 before the first command arrives.
    """
    m = int(math.floor(recording.duration / dt + 1e-9)) + 1
    times = dt * np.arange(m)
    j = np.searchsorted(recording.t, times - delay + 1e-9 * dt, side="right") - 1
    u = np.where(j >= 0, recording.u[np.clip(j, 0, None)], 0.0)
    return times, u[:, None]


def check_size(recording: Recording, scenario: Scenario, n_keys: int) -> None:
    """Refuse a fit whose rollouts exceed ``simulation.step_budget`` or the memory budget.

    One Jacobian rolls the recording out n_keys + 1 times side by side, each keeping the
    state and sensors (about 16 numbers) at every physics step.
    """
    sim = scenario.simulation
    steps = int(recording.duration / sim.dt) + 1
    total = steps * (n_keys + 1)
    need = total * 16 * 8 / 2**30
    if total > sim.step_budget or need > sim.memory_budget_gib:
        raise SlfmError(
            f"fitting {n_keys} keys to {recording.duration:g} s at simulation.dt = {sim.dt:g} s "
            f"rolls out {total:,} physics steps at once ({need:.2g} GiB), over "
            f"simulation.step_budget = {sim.step_budget:,} or simulation.memory_budget_gib = "
            f"{sim.memory_budget_gib:g}; fit a shorter --window of a shorter recording, or "
            "raise the budgets with --set"
        )


def link_unseen(
    recording: Recording,
    scenario: Scenario,
    values: dict[str, float],
    simulated: np.ndarray,
    fit: np.ndarray,
) -> str:
    """Why the recording cannot see the link's stiffness and damping ("" if it can).

    The Jacobian's interval is local: where the deflection is buried in the gauge's noise
    or the link's mode is above the readings' Nyquist frequency, the residual still has
    curvature in K_s (aliased ringing of the steps), and a narrow interval would be a
    confident wrong answer (a hub-only recording at K_s = 1e5 N·m/rad was fitted to
    2.5e4 ± 11 % before this check). Two physical tests:

    - the fitted model's deflection RMS on the fit window is below the gauge's σ_α;
    - the free-hub mode √(K_s (J_l + J_eq)/(J_l J_eq)) is above π/T, T the median sample
      period of the recording.
    """
    plant, _ = with_values(scenario, values)
    sigma = reading_noise(scenario)[1]
    alpha = float(np.sqrt(np.mean(simulated[1, fit] ** 2)))
    if alpha < sigma:
        return (
            f"the link barely moves: deflection RMS {alpha:.3g} rad below the gauge's "
            f"noise {sigma:.3g} rad"
        )
    omega, nyquist = math.sqrt(plant.omega4), math.pi / float(np.median(np.diff(recording.t)))
    if omega > nyquist:
        return (
            f"the link's mode {omega:.4g} rad/s is above the readings' Nyquist {nyquist:.4g} rad/s"
        )
    return ""


def reading_noise(scenario: Scenario) -> np.ndarray:
    """σ of the (θ, α) readings [rad] (2,): the rig's quantization and gauge noise."""
    rig = scenario.rig
    sigma = np.array(
        [
            rig.encoder_step / math.sqrt(12.0),
            math.sqrt(rig.gauge_resolution**2 / 12.0 + rig.gauge_noise**2),
        ]
    )
    return np.maximum(sigma, NOISE_FLOOR)


@dataclasses.dataclass(frozen=True)
class FitResult:
    """What :func:`identify` found.

    Attributes:
        keys: The fitted keys, in order.
        start: Their starting values (the scenario's).
        value: The fitted values.
        half_width: 95 % half-widths (inf: not determined at all).
        identifiable: Whether each key is determined by the recording: its half-width is
            below :data:`UNIDENTIFIABLE` of its value and, for a key of the link
            (:data:`LINK_KEYS`), the recording sees the link (:func:`link_unseen`).
        reasons: Why each unidentifiable key is ("" for an identifiable one).
        condition: Condition number of the Jacobian of the weighted residual with respect
            to the relative parameters, at the optimum.
        rms_fit, rms_validate: Residual RMS of (θ, α) [rad] on the fit and the validation
            window (None without one).
        simulated: (θ, α) of the fitted model at every sample, (2, n).
        simulated_start: The same for the starting values.
        optimizer: The backend's name; ``evaluations``: its residual evaluations.
        loop: ``closed`` (the rig's loop replayed, :mod:`slfm_mujoco.identify.replay`) or
            ``open`` (the recorded input replayed).
        x0: The start state of the rollouts (paper coordinates), (4,).
        at_bound: For each key, the bound its fitted value ends at ("lower 0.1" or
            "upper 5") or "".
        noise: The reading noise σ of (θ, α) [rad], (2,).
        warnings: What the terminal and ``identified.json`` must say (the start state, a
            key at a bound, a residual the model does not explain).
        inflation: The factor the closed-loop fit's reading-noise half-widths were widened
            by for the residual's correlation in time
            (:func:`~slfm_mujoco.identify.replay.correlation_factor`; 1 for the open-loop fit);
            the spread over the replay's noise draws is added to them in quadrature
            (:meth:`~slfm_mujoco.identify.replay.LoopProblem.seed_spread`).
    """

    keys: list[str]
    start: np.ndarray
    value: np.ndarray
    half_width: np.ndarray
    identifiable: np.ndarray
    reasons: list[str]
    condition: float
    rms_fit: np.ndarray
    rms_validate: np.ndarray | None
    simulated: np.ndarray
    simulated_start: np.ndarray
    optimizer: str
    loop: str = "open"
    x0: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(4))
    at_bound: list[str] = dataclasses.field(default_factory=list)
    noise: np.ndarray = dataclasses.field(default_factory=lambda: np.ones(2))
    warnings: list[str] = dataclasses.field(default_factory=list)
    inflation: float = 1.0
    channels: tuple[str, ...] = CHANNELS

    @property
    def values(self) -> dict[str, float]:
        """{key: fitted value}."""
        return dict(zip(self.keys, self.value.tolist(), strict=True))

    @property
    def residual_ratio(self) -> np.ndarray:
        """Fitted residual RMS over the reading noise, (θ, α)."""
        return self.rms_fit / self.noise

    @property
    def explains(self) -> bool:
        """Whether the fitted channels' residual is within :data:`RESIDUAL_TRUST` noises."""
        used = [CHANNELS.index(c) for c in self.channels]
        return bool(np.all(self.residual_ratio[used] <= RESIDUAL_TRUST))


def parameters(scenario: Scenario, keys: Sequence[str]):
    """(``sysid.ParameterDict`` of the relative keys, their scales (k,)), bounds set.

    A key's relative value is value/scale, the scale its start (ζ_l:
    :data:`LINK_DAMPING_SCALE`; a key starting at 0: :data:`ZERO_SCALE`).
    """
    from mujoco import sysid

    scales = []
    params = sysid.ParameterDict()
    for key in keys:
        value = scenario_value(scenario, key)
        if key == "rig.link_damping":
            scale = LINK_DAMPING_SCALE
        else:
            scale = value if value != 0.0 else ZERO_SCALE.get(key, 1.0)
        scales.append(scale)
        lo, hi = _bounds(scenario, key, value / scale, scale)
        params.add(sysid.Parameter(key, value / scale, lo, hi))
    return params, np.array(scales)


def _bounds(scenario: Scenario, key: str, start: float, scale: float) -> tuple[float, float]:
    """Relative box of the key: [start/5, 5 start] inside its field's range."""
    table, _, name = key.partition(".")
    field = (PLANT_FIELDS if table == "plant" else RIG_FIELDS)[name]
    lo, hi = (v / scale for v in field.range)
    integrator, dt = scenario.simulation.integrator, scenario.simulation.dt
    if key == "plant.k_s" and integrator in STABLE_STEP:
        # the free-hub mode ω = √(K_s (J_l + J_eq)/(J_l J_eq)) within ω dt <= limit
        p = scenario.plant
        stable = (STABLE_STEP[integrator] / dt) ** 2 * p.j_l * p.j_eq / (p.j_l + p.j_eq) / scale
        hi = min(hi, max(stable, start))
    if key == "rig.link_damping":
        return 0.0, min(hi * (1 - 1e-9), max(BOUND_FACTOR * start, 50.0))
    if key == "plant.hub_bias":  # either sign
        reach = max(BOUND_FACTOR * abs(start), 50.0)
        return -reach, reach
    if start == 0.0 or key in FRICTION_KEYS:  # may be 0: from 0 up
        return 0.0, min(hi, max(BOUND_FACTOR * start, 50.0))
    return max(lo * (1 + 1e-9), start / BOUND_FACTOR), min(hi, BOUND_FACTOR * start)


class _Problem:
    """The sysid pieces for one recording and scenario (the module docstring's 1-3)."""

    def __init__(
        self,
        recording: Recording,
        scenario: Scenario,
        keys: list[str],
        fit: np.ndarray,
        x0: np.ndarray,
        columns: Sequence[int] = (0, 1),
    ) -> None:
        from mujoco import sysid

        self.sysid = sysid
        self.recording, self.scenario, self.keys, self.fit = recording, scenario, keys, fit
        self.columns = list(columns)
        sim, rig = scenario.simulation, scenario.rig
        self.dt, self.integrator = sim.dt, sim.integrator
        period = rig.sample_period(sim.dt, sim.control_period)
        self.sigma = reading_noise(scenario)
        self.params, self.scale = parameters(scenario, keys)
        model = self._model(self.params)
        self.qpos = [
            int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)])
            for j in JOINTS
        ]
        times, u = applied_input(recording, self.dt, rig.delay * period)
        control = sysid.TimeSeries.from_control_names(times, u, model)
        self.eta0 = paper_to_joint(np.asarray(x0, dtype=float))  # θ, α, θ̇, α̇
        qpos0, qvel0 = np.zeros(model.nq), np.zeros(model.nv)
        for i, joint in enumerate(JOINTS):
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
            qpos0[model.jnt_qposadr[jid]] = self.eta0[i]
            qvel0[model.jnt_dofadr[jid]] = self.eta0[2 + i]
        state0 = sysid.create_initial_state(model, qpos0, qvel0)
        self.mapping = {
            "theta": (sysid.SignalType.MjStateQPos, np.array([0])),
            "alpha": (sysid.SignalType.MjStateQPos, np.array([1])),
        }
        measured = sysid.TimeSeries(
            recording.t, np.column_stack([recording.theta, recording.alpha]), self.mapping
        )
        spec = build_spec(scenario.plant, self.dt, self.integrator, rig=rig)  # the start
        with _quiet():
            self.sequences = sysid.ModelSequences(
                "rig", spec, "recording", state0, control, measured, allow_missing_sensors=True
            )
        self._residual_fn = sysid.build_residual_fn(
            models_sequences=[self.sequences],
            build_model=lambda p, _spec: self._model(p),
            modify_residual=self._residual,
            resample_true=False,
            n_threads=max(1, os.cpu_count() or 1),
        )

    def residual_fn(self, x: np.ndarray, params, **options):
        """The toolbox's residual; a penalty where a trial point's rollout is unstable.

        MuJoCo resets a rollout that blows up (a stiff candidate beyond the integrator's
        stable step), so its time runs backwards and the toolbox's ``TimeSeries`` refuses
        it. The point (or every column of a finite-difference batch) then gets the
        residual :data:`UNSTABLE_RESIDUAL` everywhere, which the optimizer rejects like any
        worse step; an unstable start is an error. The bound of K_s (:meth:`_bounds`)
        keeps the candidates stable in the first place; this is the net under it.
        """
        try:
            return self._residual_fn(x, params, **options)
        except ValueError as exc:
            if "strictly increasing" not in str(exc):
                raise
            if np.ndim(x) == 1 and np.allclose(x, self.params.as_vector()):
                raise SlfmError(
                    f"the starting model is unstable at simulation.dt = {self.dt:g} s "
                    f"({self.integrator}); lower simulation.dt"
                ) from None
            shape = (len(self.columns) * int(self.fit.sum()),) + np.shape(x)[1:]
            return [np.full(shape, UNSTABLE_RESIDUAL)], [], []

    def values(self, x: np.ndarray) -> dict[str, float]:
        """{key: absolute value} of the relative vector x."""
        return {k: float(v) for k, v in zip(self.keys, np.ravel(x) * self.scale, strict=True)}

    def _model(self, params) -> mujoco.MjModel:
        plant, rig = with_values(self.scenario, self.values(params.as_vector()))
        return build_model(plant, self.dt, self.integrator, rig=rig)

    def positions(self, state: np.ndarray) -> np.ndarray:
        """(θ, α) (n, 2) of the rolled-out state at the recording's times (state (m, ·))."""
        times = np.concatenate([[0.0], state[:, 0]])
        q = [np.concatenate([[self.eta0[i]], state[:, 1 + adr]]) for i, adr in enumerate(self.qpos)]
        return np.column_stack([np.interp(self.recording.t, times, qi) for qi in q])

    def _residual(self, params, predicted, measured, model, return_pred_all, state=None, **_):
        """The weighted residual on the fit window (module docstring, 3)."""
        sim = self.positions(state)
        res = ((measured.data - sim)[self.fit] / self.sigma)[:, self.columns]
        ts = self.sysid.TimeSeries
        return (
            res,
            ts(measured.times[self.fit], sim[self.fit], self.mapping),
            ts(measured.times[self.fit], measured.data[self.fit], self.mapping),
        )

    def simulate(self, x: np.ndarray) -> np.ndarray:
        """(θ, α) (2, n) of the model at the relative parameters x, at every sample."""
        params = self.params.copy()
        params.update_from_vector(np.ravel(x))
        model = self._model(params)
        traj = self.sequences.measured_rollout[0]
        control = traj.control
        out = self.sysid.sysid_rollout(model, mujoco.MjData(model), control, traj.initial_state)
        return self.positions(out[0].state.data).T


@contextlib.contextmanager
def _quiet():
    """Silence absl's warnings and the optimizer's iteration log for the block."""
    from absl import logging as absl_logging

    level = absl_logging.get_verbosity()
    absl_logging.set_verbosity(absl_logging.ERROR)
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            yield
    finally:
        absl_logging.set_verbosity(level)


def _rms(recording: Recording, simulated: np.ndarray, mask: np.ndarray) -> np.ndarray:
    measured = np.stack([recording.theta, recording.alpha])
    return np.sqrt(np.mean((measured - simulated)[:, mask] ** 2, axis=1))


def identify(
    recording: Recording,
    scenario: Scenario,
    keys: Sequence[str],
    window: tuple[float, float] | None = None,
    validate: tuple[float, float] | None = None,
    optimizer: str = "mujoco",
    max_iters: int = 50,
    open_loop: bool = False,
    channels: Sequence[str] = CHANNELS,
) -> FitResult:
    """Fit ``keys`` of ``scenario`` to ``recording`` on ``window`` (module docstring).

    Args:
        recording: The rig's input and readings (and its reference, if closed loop).
        scenario: The starting model (its plant, rig, dt and integrator).
        keys: Keys of :data:`FIT_KEYS`.
        window: (a, b) [s] of the samples fitted (all by default), less ``validate``'s.
        validate: (a, b) [s] of the validation samples, never fitted (none by default).
        optimizer: ``mujoco`` (``mujoco.minimize``) or ``scipy``.
        max_iters: Iterations at most.
        open_loop: Replay the recorded input even if the recording carries its reference
            (a closed-loop recording is otherwise replayed in closed loop,
            :mod:`slfm_mujoco.identify.replay`).
        channels: The readings the residual compares (:data:`CHANNELS`): ``("theta",)``
            fits the hub alone, where the gauge is too coarse or its ringing's phase
            cannot be predicted over the recording.
    """
    from slfm_mujoco.identify import replay

    try:
        from mujoco import sysid

        sysid.optimize  # noqa: B018 - present only with the extra's dependencies
    except (ImportError, AttributeError):
        raise SlfmError(
            'mujoco.sysid needs the extra: pip install -e ".[sysid]" (mujoco[sysid])'
        ) from None
    keys = check_fit_keys(keys, scenario)
    if scenario.disturbance:
        raise SlfmError(
            f"scenario {scenario.name} has plant.disturbance = true: Table 1's "
            "scripted d(t) is not in a rig's recording and not in the fitted "
            "model; record and fit with --set plant.disturbance=false"
        )
    check_input(recording, scenario)
    if optimizer not in ("mujoco", "scipy"):
        raise SlfmError(f"optimizer must be mujoco or scipy, got {optimizer!r}")
    closed = recording.closed_loop and not open_loop
    friction = [k for k in keys if k in FRICTION_KEYS]
    if not closed and (friction or scenario.plant.hub_load):
        raise SlfmError(
            f"{(friction or ['plant.friction'])[0]}: the hub's dry friction is in the "
            "closed-loop replay only (plant/friction.py is not in mujoco.rollout); fit a "
            "recording with its reference (column r) and controller, or set "
            "plant.friction = plant.breakaway = 0"
        )
    bad = [c for c in channels if c not in CHANNELS]
    if bad or not channels or len(set(channels)) != len(channels):
        raise SlfmError(f"--channels must be theta, alpha or both, got {', '.join(channels)}")
    columns = [CHANNELS.index(c) for c in channels]
    fit = recording.window(window)
    if validate is not None:  # a validation sample is never fitted
        fit &= ~recording.window(validate)
    if fit.sum() <= 2 * len(keys) + 2:
        raise SlfmError(
            f"the fit window holds {int(fit.sum())} samples; it needs more than "
            f"{2 * len(keys) + 2} for {len(keys)} keys"
        )
    sigma = reading_noise(scenario)
    x_start, start_warning = replay.start_state(recording, scenario, sigma, START_TOLERANCE)
    problem: Any
    if closed:
        params, scale = parameters(scenario, keys)
        problem = replay.LoopProblem(
            recording, scenario, keys, fit, x_start, sigma, params, scale, columns
        )
    else:
        check_size(recording, scenario, len(keys))
        problem = _Problem(recording, scenario, keys, fit, x_start, columns)
    x0 = problem.params.as_vector()
    options: dict[str, Any] = dict(MINIMIZE_OPTIONS.get(optimizer, {}))
    if closed and optimizer == "scipy":
        options["diff_step"] = CLOSED_LOOP_DIFF_STEP
    with _quiet():
        opt, result = sysid.optimize(
            problem.params,
            problem.residual_fn,
            optimizer=optimizer,
            verbose=False,
            max_iters=max_iters,
            **options,
        )
        x = opt.as_vector()
        residuals, _, _ = problem.residual_fn(x, opt)
        jac = np.asarray(result.jac, dtype=float)
        _, half = sysid.calculate_intervals(residuals, jac, alpha=1.0 - CONFIDENCE)
    inflation = 1.0
    if closed:  # the readings' errors are correlated in time (replay.correlation_factor),
        # and the replayed controller reads other noise than the rig did (seed_spread)
        inflation = replay.correlation_factor(np.concatenate(residuals).reshape(-1, len(columns)))
        spread = problem.seed_spread(x, jac)
        half = np.sqrt((half * inflation) ** 2 + (Z95 * spread) ** 2)
    if not np.all(np.isfinite(x)) or not np.all(np.isfinite(np.concatenate(residuals))):
        raise SlfmError(
            "the fit diverged (non-finite residual); start nearer the rig with "
            "--set, or shorten the window"
        )
    singular = np.linalg.svd(jac, compute_uv=False)
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else math.inf
    value = x * problem.scale
    half_width = np.abs(half) * problem.scale
    with np.errstate(divide="ignore", invalid="ignore"):
        relative = np.where(value != 0, half_width / np.abs(value), np.inf)
    simulated = problem.simulate(x)
    val = recording.window(validate) if validate is not None else None
    why = [
        link_unseen(recording, scenario, problem.values(x), simulated, fit)
        if key in LINK_KEYS
        else ""
        for key in keys
    ]
    why = [
        w
        or (
            f"95 % half-width {rel:.3g} of the value (>= {UNIDENTIFIABLE:g})"
            if not (np.isfinite(rel) and rel < UNIDENTIFIABLE)
            else ""
        )
        for w, rel in zip(why, relative, strict=True)
    ]
    rms_fit = _rms(recording, simulated, fit)
    at_bound = _at_bound(problem.params, x, problem.scale)
    notes = [start_warning] if start_warning else []
    notes += [
        f"{key} ended at its {where} bound: the recording pulls it further than the search "
        "allows (a wrong start, a missing effect, or the bound itself)"
        for key, where in zip(keys, at_bound, strict=True)
        if where
    ]
    ratio = (rms_fit / sigma)[columns]
    if np.any(ratio > RESIDUAL_TRUST):
        notes.append(
            f"the model does not explain the recording (residual {float(np.max(ratio)):.3g} x "
            "the reading noise): the 95 % intervals assume it does and are not to be trusted"
        )
    return FitResult(
        keys=keys,
        start=x0 * problem.scale,
        value=value,
        half_width=half_width,
        identifiable=np.array([not w for w in why]),
        reasons=why,
        condition=condition,
        rms_fit=rms_fit,
        rms_validate=None if val is None else _rms(recording, simulated, val),
        simulated=simulated,
        simulated_start=problem.simulate(x0),
        optimizer=optimizer,
        loop="closed" if closed else "open",
        x0=np.asarray(x_start, dtype=float),
        at_bound=at_bound,
        noise=sigma,
        warnings=notes,
        inflation=inflation,
        channels=tuple(channels),
    )


def _at_bound(params, x: np.ndarray, scale: np.ndarray) -> list[str]:
    """For each key, "lower V" / "upper V" if x ends within 1e-3 of its box's width."""
    lo, hi = params.get_bounds()
    out = []
    for xi, a, b, sc in zip(np.ravel(x), np.ravel(lo), np.ravel(hi), scale, strict=True):
        tol = 1e-3 * (b - a)
        if xi - a <= tol:
            out.append(f"lower ({a * sc:.4g})")
        elif b - xi <= tol:
            out.append(f"upper ({b * sc:.4g})")
        else:
            out.append("")
    return out


def identified_toml(scenario: Scenario, result: FitResult, source: str) -> str:
    """The scenario with the fitted values, as TOML runnable as it is (every default written).

    A ``plant.KEY`` goes into ``[model]`` too: the calibrated plant is the one the
    controllers should be designed on.
    """
    from slfm_mujoco.scenario.scenario_toml import resolved_tables, scenario_toml

    tables = resolved_tables(scenario)
    for key, value in result.values.items():
        table, _, name = key.partition(".")
        for target in ("plant", "model") if table == "plant" else (table,):
            tables.setdefault(target, {})[name] = value
    tables["description"] = f"{scenario.description} (identified from {source} by slfm identify)"
    fitted = ", ".join(f"{k} = {v:.6g}" for k, v in result.values.items())
    return scenario_toml(tables, header=f"slfm identify: {fitted}, fitted to {source}")


def result_json(
    result: FitResult,
    recording: Recording,
    scenario: Scenario,
    window: tuple[float, float] | None,
    validate: tuple[float, float] | None,
) -> dict[str, Any]:
    """``identified.json``: each key's value, 95 % interval and start; the residual RMS."""

    def rms(values: np.ndarray | None) -> dict[str, float] | None:
        return None if values is None else {"theta": float(values[0]), "alpha": float(values[1])}

    def finite(v: float) -> float | None:
        return float(v) if math.isfinite(v) else None

    parameters = {}
    for k, key in enumerate(result.keys):
        value, half = float(result.value[k]), float(result.half_width[k])
        parameters[key] = {
            "value": value,
            "unit": FIT_KEYS[key],
            "interval_95": [finite(value - half), finite(value + half)],
            "half_width_95": finite(half),
            "start": float(result.start[k]),
            "identifiable": bool(result.identifiable[k]),
            "unidentifiable_because": result.reasons[k] or None,
            "at_bound": result.at_bound[k] or None if result.at_bound else None,
        }
    return {
        "recording": recording.source,
        "scenario": scenario.name,
        "samples": len(recording),
        "fit_window": list(window) if window else [0.0, recording.duration],
        "validate_window": list(validate) if validate else None,
        "parameters": parameters,
        "condition_number": finite(result.condition),
        "unidentifiable": [
            k for k, ok in zip(result.keys, result.identifiable, strict=True) if not ok
        ],
        "unidentifiable_rule": f"95 % half-width >= {UNIDENTIFIABLE:g} x |value| or infinite; "
        "for k_s and link_damping also a deflection below the gauge "
        "noise or a link mode above the Nyquist frequency",
        "residual_rms_rad": {"fit": rms(result.rms_fit), "validate": rms(result.rms_validate)},
        "reading_noise_rad": dict(
            zip(("theta", "alpha"), reading_noise(scenario).tolist(), strict=True)
        ),
        "residual_to_noise": rms(result.residual_ratio),
        "explains_recording": result.explains,
        "explains_rule": f"residual RMS <= {RESIDUAL_TRUST:g} x the reading noise on each channel",
        "loop": result.loop,
        "start_state": {
            "x0": [float(v) for v in result.x0],
            "theta_alpha_rates": [float(v) for v in paper_to_joint(result.x0)],
        },
        "warnings": list(result.warnings),
        "interval_inflation": result.inflation,
        "channels": list(result.channels),
        "optimizer": result.optimizer,
    }
