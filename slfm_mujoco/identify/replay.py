"""A closed-loop recording replayed: the rig's own loop, rolled out by the compiled engine.

A recording that carries its reference r (column ``r``) and names its controller
(``# controller = state_feedback`` and its gains) was made by a loop: the lab's controller
read the encoder and gauge and sent u = k1 (r − θ) + ... every sample. Replaying its u
open loop drifts (the hub sits on a friction-held balance the open-loop model does not
know), so ``slfm identify`` replays the loop instead: the scenario's rig (sampling,
quantization, delay, voltage limit) and the named controller with the recorded r, on the
MuJoCo plant of the candidate parameters, whole in one compiled call
(:func:`slfm_mujoco.sim.engine.run_compiled`). The hub's dry friction
(``plant/friction.py``) is in those rollouts, so it can be fitted.

The model starts at :func:`start_state`: the first readings (rates from the rate columns,
if any), or the scenario's ``[initial]`` where it agrees with them to
:data:`~slfm_mujoco.identify.fit.START_TOLERANCE` reading noises.
"""

from __future__ import annotations

import dataclasses
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from slfm_mujoco.control.state_feedback import StateFeedbackController
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.identify.keys import with_values
from slfm_mujoco.identify.recording import Recording
from slfm_mujoco.plant.coordinates import joint_to_paper
from slfm_mujoco.plant.mujoco_plant import MujocoPlant
from slfm_mujoco.scenario.scenario import Scenario
from slfm_mujoco.sim import engine

REPLAYABLE = {"state_feedback": StateFeedbackController}
"""Controllers a closed-loop recording may name: those that take a recorded reference."""
SEEDS = 8
"""Other noise draws of the replayed controller in :meth:`LoopProblem.seed_spread`."""


def start_state(
    recording: Recording, scenario: Scenario, sigma: np.ndarray, tolerance: float
) -> tuple[np.ndarray, str]:
    """(x0 in paper coordinates (4,), a warning or "") of the experiment's start.

    Positions: the scenario's ``[initial]`` where each is within ``tolerance`` σ (the
    reading noise, (2,)) of the first reading, else the first readings (and a warning
    naming which). Rates: the rate columns' first values if the recording has them, else
    the scenario's.
    """
    from slfm_mujoco.plant.coordinates import paper_to_joint

    scenario_eta = paper_to_joint(np.asarray(scenario.x0, dtype=float))
    reading = recording.first_reading
    eta = scenario_eta.copy()
    names, misses = ("theta", "alpha"), []
    for i in range(2):
        gap = abs(reading[i] - scenario_eta[i])
        if gap > tolerance * sigma[i]:
            eta[i] = reading[i]
            misses.append(
                f"{names[i]} {scenario_eta[i]:.4g} rad against the reading {reading[i]:.4g} "
                f"({gap / sigma[i]:.3g} x the reading noise)"
            )
    if recording.rates is not None:
        eta[2:] = reading[2:]
    warning = ""
    if misses:
        warning = (
            f"the scenario's [initial] disagrees with the first readings of "
            f"{recording.source}: {'; '.join(misses)}; the fit starts from the readings"
        )
    return joint_to_paper(eta), warning


def loop_controller_name(recording: Recording) -> str:
    """The controller of a closed-loop recording, checked (one-line errors)."""
    name = recording.controller
    if name is None:
        raise SlfmError(
            f"recording {recording.source!r} has a reference column r but names no "
            "controller: add a line '# controller = state_feedback' (and its gains, "
            "'# state_feedback.k = [k1, k2, k3, k4]') before the header"
        )
    if name not in REPLAYABLE:
        raise SlfmError(
            f"recording {recording.source!r} names controller {name!r}; a closed-loop "
            f"recording is replayed with one of: {', '.join(REPLAYABLE)}"
        )
    return name


def check_clock(recording: Recording, scenario: Scenario) -> int:
    """The number of updates n; the recording must be sampled at the control period."""
    period = scenario.simulation.control_period
    step = np.diff(recording.t)
    if np.max(np.abs(step - period)) > 1e-6 * period + 1e-9:
        raise SlfmError(
            f"recording {recording.source!r} is sampled every {float(np.median(step)):g} s "
            f"(not uniformly, or not at simulation.control_period = {period:g} s); a "
            "closed-loop replay needs one sample per control update: --set "
            "simulation.control_period to its period"
        )
    return len(recording)


@dataclasses.dataclass
class LoopRun:
    """What one closed-loop rollout gives at the recording's samples.

    Attributes:
        theta, alpha: The true hub angle and deflection [rad], (n,).
        u: The actuator input the controller sent [V or N·m], (n,).
        status: The run's status (``ok``, ``diverged``).
    """

    theta: np.ndarray
    alpha: np.ndarray
    u: np.ndarray
    status: str


def rollout(recording: Recording, scenario: Scenario, x0: np.ndarray, controller: str) -> LoopRun:
    """The scenario's rig in closed loop under ``controller`` and the recorded r."""
    sim = scenario.simulation
    n = check_clock(recording, scenario)
    task = dataclasses.replace(scenario.task("mujoco"), t_end=n * sim.control_period)
    table = scenario.controllers.get(controller, {})
    assert recording.r is not None
    ctrl = REPLAYABLE[controller](task, table, reference=(recording.t, recording.r))
    body = MujocoPlant(scenario.plant, sim.dt, sim.integrator, rig=scenario.rig)
    run = engine.run_compiled(body, ctrl, x0, n, sim.control_period, None, scenario.rig, False)
    x = run["x"]
    steps = int(run["steps"])
    theta, alpha = x[0] - x[2], x[2].copy()
    if steps < n:  # a diverged candidate: held at its last state (a large residual)
        theta[steps:], alpha[steps:] = theta[max(steps - 1, 0)], alpha[max(steps - 1, 0)]
    return LoopRun(theta, alpha, run["u"], str(run["status"]))


class LoopProblem:
    """The residual of a closed-loop recording for ``sysid.optimize`` (module docstring).

    Same interface as the open-loop problem of :mod:`slfm_mujoco.identify.fit`:
    ``params``, ``scale``, ``values(x)``, ``residual_fn(x, params)``, ``simulate(x)``.
    """

    def __init__(
        self,
        recording: Recording,
        scenario: Scenario,
        keys: list[str],
        fit: np.ndarray,
        x0: np.ndarray,
        sigma: np.ndarray,
        params: Any,
        scale: np.ndarray,
        columns: Any = (0, 1),
    ) -> None:
        self.recording, self.scenario, self.keys, self.fit = recording, scenario, keys, fit
        self.x0, self.sigma, self.params, self.scale = x0, sigma, params, scale
        self.columns = list(columns)
        self.controller = loop_controller_name(recording)
        check_clock(recording, scenario)
        self.measured = np.stack([recording.theta, recording.alpha])
        self.threads = max(1, os.cpu_count() or 1)

    def values(self, x: np.ndarray) -> dict[str, float]:
        """{key: absolute value} of the relative vector x."""
        return {k: float(v) for k, v in zip(self.keys, np.ravel(x) * self.scale, strict=True)}

    def scenario_at(self, x: np.ndarray) -> Scenario:
        """The scenario with the keys at the relative values x."""
        plant, rig = with_values(self.scenario, self.values(x))
        return dataclasses.replace(self.scenario, plant=plant, rig=rig)

    def simulate(self, x: np.ndarray) -> np.ndarray:
        """(θ, α) (2, n) of the closed loop at the relative parameters x."""
        run = rollout(self.recording, self.scenario_at(x), self.x0, self.controller)
        return np.stack([run.theta, run.alpha])

    def _weighted(self, x: np.ndarray) -> np.ndarray:
        sim = self.simulate(x)
        res = ((self.measured - sim)[:, self.fit] / self.sigma[:, None]).T  # (m, 2)
        return res[:, self.columns].ravel()

    def seed_spread(self, x: np.ndarray, jac: np.ndarray, seeds: int = SEEDS) -> np.ndarray:
        """Sd (k,) of the relative parameters over the replayed controller's noise.

        The replay reads the rig's noise with the scenario's ``rig.seed``, the recording
        another draw. Each of ``seeds`` other draws moves the residual by Δr; the fit would
        move by −J⁺ Δr (J the Jacobian at x); the spread of those moves is the part of the
        estimate's error that the reading noise's intervals do not hold.
        """
        at = self.scenario_at(x)
        base = self._weighted(x)
        pinv = np.linalg.pinv(np.asarray(jac, dtype=float))
        moves = []
        for k in range(1, seeds + 1):
            rig = dataclasses.replace(at.rig, seed=(at.rig.seed + 7919 * k) % 2**63)
            run = rollout(
                self.recording, dataclasses.replace(at, rig=rig), self.x0, self.controller
            )
            sim = np.stack([run.theta, run.alpha])
            res = ((self.measured - sim)[:, self.fit] / self.sigma[:, None]).T
            moves.append(pinv @ (res[:, self.columns].ravel() - base))
        return np.std(np.array(moves), axis=0, ddof=1)

    def residual_fn(self, x: np.ndarray, params: Any = None, **_: Any):
        """([weighted residual (c m,) or (c m, k) for k columns of x], None, None)."""
        if np.ndim(x) == 1:
            return [self._weighted(np.asarray(x))], None, None
        columns = [np.asarray(x)[:, j] for j in range(np.shape(x)[1])]
        with ThreadPoolExecutor(min(self.threads, len(columns))) as pool:
            out = list(pool.map(self._weighted, columns))
        return [np.stack(out, axis=1)], None, None


BATCHES = (50, 100, 200, 400)
"""Batch lengths [samples] of :func:`correlation_factor`'s batch means."""


def correlation_factor(residual: np.ndarray) -> float:
    """√τ of the weighted residual (m, channels): how much wider its intervals must be.

    ``sysid.calculate_intervals`` takes the m residuals as independent. A closed-loop
    replay's are not: an encoder's quantization error stays while the hub is held, and the
    replayed controller reads other noise than the rig's did, so the replayed trajectory
    wanders from the recorded one by a slow, feedback-driven error. τ, the number of
    samples that carry one independent error, is estimated by batch means (τ = b
    var(means of batches of b samples) / var(residual), the largest over :data:`BATCHES`
    and the channels, at least 1): robust where the autocorrelation oscillates (the link's
    ringing). The interval's half-width grows by √τ; on white noise τ ≈ 1.
    """
    worst = 1.0
    for channel in np.atleast_2d(residual.T):
        c = channel - channel.mean()
        variance = float(c.var())
        if variance <= 0:
            continue
        for b in BATCHES:
            n = c.size // b
            if n < 10:
                continue
            means = c[: n * b].reshape(n, b).mean(axis=1)
            worst = max(worst, b * float(means.var()) / variance)
    return float(np.sqrt(worst))


MODE_BAND = (0.5, 20.0)
"""Band [Hz] in which :func:`mode_frequency` looks for the link's mode."""


def mode_frequency(t: np.ndarray, alpha: np.ndarray) -> float:
    """The FFT peak [Hz] of the deflection α(t) in :data:`MODE_BAND` (mean removed).

    Zero-padded to 2¹⁸ points, so that the peak is read on a grid far finer than 1/T.
    """
    period = float(np.median(np.diff(t)))
    signal = np.asarray(alpha, dtype=float) - float(np.mean(alpha))
    size = max(2**18, signal.size)
    spectrum = np.abs(np.fft.rfft(signal * np.hanning(signal.size), size))
    freq = np.fft.rfftfreq(size, period)
    band = (freq >= MODE_BAND[0]) & (freq <= MODE_BAND[1])
    if not band.any():
        return float("nan")
    return float(freq[band][np.argmax(spectrum[band])])


HELD_BAND = 3e-3
"""|θ − held level| [rad] within which the hub counts as held: two of the lab's 1 mrad print
steps and the ripple the link's ringing puts on a stuck hub's encoder."""


@dataclasses.dataclass(frozen=True)
class Held:
    """Where the hub is held between two steps of the reference (:func:`held_levels`).

    Attributes:
        start, end: The held span [s]: from where both hubs stay within
            :data:`HELD_BAND` of their levels to the next step.
        measured, predicted: The held level [rad]: the median θ over the step's second half.
    """

    start: float
    end: float
    measured: float
    predicted: float


def _settled(x: np.ndarray, level: float, band: float) -> int:
    """The first index from which every later |x − level| <= band (x.size if none)."""
    outside = np.flatnonzero(np.abs(x - level) > band)
    return int(outside[-1]) + 1 if outside.size else 0


def held_levels(
    t: np.ndarray, r: np.ndarray, measured: np.ndarray, predicted: np.ndarray, band=HELD_BAND
):
    """The hub's held levels per step of a piecewise-constant reference r, and their share.

    Each step of r (a run of samples with one value) ends with the hub stopped where dry
    friction held it: its level is the median of θ over the step's second half, and it is
    held from the first sample after which both the measured and the predicted θ stay
    within ``band`` [rad] of their levels. Returns ([:class:`Held`] per step of more than
    2 samples with a held span, the share of the squared error of θ in those spans): a share
    near 1 says that the residual is the difference of the held levels, not the motion.
    """
    t, r = np.asarray(t, dtype=float), np.asarray(r, dtype=float)
    measured, predicted = np.asarray(measured, dtype=float), np.asarray(predicted, dtype=float)
    edges = np.concatenate(([0], np.flatnonzero(np.diff(r) != 0.0) + 1, [r.size]))
    squared = (measured - predicted) ** 2
    held, inside = [], 0.0
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if b - a <= 2:
            continue
        m = (a + b) // 2
        levels = float(np.median(measured[m:b])), float(np.median(predicted[m:b]))
        start = a + max(
            _settled(x[a:b], level, band)
            for x, level in zip((measured, predicted), levels, strict=True)
        )
        if start >= b:
            continue
        held.append(Held(float(t[start]), float(t[b - 1]), *levels))
        inside += float(squared[start:b].sum())
    total = float(squared.sum())
    return held, (inside / total if total > 0 else 0.0)


@dataclasses.dataclass
class Prediction:
    """A held-out recording replayed in closed loop with a fitted model.

    Attributes:
        source: The recording.
        t: Its sample times [s], (n,).
        measured, predicted: (θ, α) [rad], (2, n).
        rmse: RMSE of (θ, α) [rad], (2,).
        nrmse: RMSE over the RMS of the measured signal about its mean, (2,).
        mode_hz, measured_mode_hz: The link's mode (:func:`mode_frequency`) [Hz].
        status: The rollout's status.
        warning: The start state's warning ("" if none).
        held: The hub's held level per step of r, measured and predicted
            (:func:`held_levels`).
        held_share: The share of θ's squared error in the held halves of the steps.
    """

    source: str
    t: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray
    rmse: np.ndarray
    nrmse: np.ndarray
    mode_hz: float
    measured_mode_hz: float
    status: str
    warning: str
    held: list[Held]
    held_share: float

    def as_dict(self) -> dict[str, Any]:
        """The figures of ``identified.json``'s ``predictions``."""
        return {
            "recording": self.source,
            "status": self.status,
            "rmse_rad": {"theta": float(self.rmse[0]), "alpha": float(self.rmse[1])},
            "nrmse": {"theta": float(self.nrmse[0]), "alpha": float(self.nrmse[1])},
            "mode_hz": self.mode_hz,
            "measured_mode_hz": self.measured_mode_hz,
            "start_warning": self.warning or None,
            "held_levels_rad": [dataclasses.asdict(h) for h in self.held],
            "held_share_of_theta_mse": self.held_share,
        }


def predict(
    recording: Recording, scenario: Scenario, sigma: np.ndarray, tolerance: float
) -> Prediction:
    """Replay ``recording`` in closed loop on ``scenario`` (the fitted model, its gains)."""
    if not recording.closed_loop:
        raise SlfmError(
            f"--predict {recording.source!r} has no reference column r: a prediction "
            "replays a closed-loop recording (its gains and reference)"
        )
    controller = loop_controller_name(recording)
    x0, warning = start_state(recording, scenario, sigma, tolerance)
    run = rollout(recording, scenario, x0, controller)
    measured = np.stack([recording.theta, recording.alpha])
    predicted = np.stack([run.theta, run.alpha])
    rmse = np.sqrt(np.mean((predicted - measured) ** 2, axis=1))
    spread = np.std(measured, axis=1)
    nrmse = np.where(spread > 0, rmse / np.where(spread > 0, spread, 1.0), np.inf)
    assert recording.r is not None  # closed_loop
    held, share = held_levels(recording.t, recording.r, measured[0], predicted[0])
    return Prediction(
        source=recording.source,
        t=recording.t,
        measured=measured,
        predicted=predicted,
        rmse=rmse,
        nrmse=nrmse,
        mode_hz=mode_frequency(recording.t, run.alpha),
        measured_mode_hz=mode_frequency(recording.t, recording.alpha),
        status=run.status,
        warning=warning,
        held=held,
        held_share=share,
    )
