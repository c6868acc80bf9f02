"""What the controller measures: quantized, noisy, sampled joint readings and filtered rates.

The arithmetic is in compiled kernels (:func:`read_positions`, :func:`highpass_step`,
:func:`observer_step`), which the compiled loop (:mod:`slfm_mujoco.sim.engine`) calls too;
the classes hold their states and draw the noise. The rig (``slfm_mujoco/DESIGN.md`` §7):

- θ: hub encoder, n_enc counts per revolution → θ_m = Δθ · round(θ/Δθ), Δθ = 2π/n_enc;
- α: strain gauge read by an ADC → α_m = Δα · round((α + σ_α ε)/Δα), ε ~ N(0, 1) from a
  seeded ``numpy.random.Generator`` (noise before quantization, as Modelica's
  ``SampleWithADeffects``);
- θ̇, α̇: not measured; either the true rates (``exact``), the Quanser high-pass filter
  H(s) = ω_c² s/(s² + 2ζ_f ω_c s + ω_c²) of θ_m and α_m, discretized by Tustin's rule at
  the sample period, or (``observer``) a steady-state Kalman filter of the controller's
  linear model (eq. 8) fed with the readings and the torque the software sent, whose
  estimate replaces the readings too (:class:`Observer`);
- every reading is taken at the sample instants and held until the next one.

The computation delay (d samples, ``rig.delay``) is the compiled loop's ring of d slots
(``sim/engine.py: period``); the observer is fed, sample by sample, with the input that
leaves the line, the one the actuator applies then, not the one just computed.
"""

from __future__ import annotations

import numpy as np

from slfm_mujoco.checks import check_positive
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.jit import njit
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.reduced import zoh_matrices
from slfm_mujoco.plant.rig import RigParams


def solve_discrete_are(a, b, q, r):
    """Riccati solution by scipy's ``solve_discrete_are`` (scipy loads at the first observer)."""
    from scipy.linalg import solve_discrete_are as solve

    return solve(a, b, q, r)


READOUT = np.array([[1.0, 0.0, -1.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
"""(θ, α) = READOUT @ x in paper coordinates x = (θ + α, θ̇ + α̇, α, α̇)."""


@njit
def quantize_value(value: float, step: float) -> float:
    """``step``·round(value/step), half to even (``value`` itself for step 0)."""
    return value if step == 0.0 else step * np.rint(value / step)


def quantize(value: np.ndarray, step: float) -> np.ndarray:
    """:func:`quantize_value` of every element [same unit as value]."""
    value = np.asarray(value, dtype=float)
    return value if step == 0.0 else np.vectorize(quantize_value)(value, step)


@njit
def read_positions(
    eta, encoder_step: float, gauge_resolution: float, gauge_noise: float, eps: float, out
) -> None:
    """(θ_m, α_m) of the true η (4,) into out (2,): encoder, and gauge with noise σ_α ε."""
    alpha = eta[1]
    if gauge_noise > 0.0:
        alpha = alpha + gauge_noise * eps
    out[0] = quantize_value(eta[0], encoder_step)
    out[1] = quantize_value(alpha, gauge_resolution)


@njit
def highpass_step(b, a, state, y, out) -> None:
    """One sample of the filter of :func:`tustin_highpass` per channel (DF II transposed).

    b, a (3,); state (channels, 2), updated; y, out (channels,).
    """
    for ch in range(y.size):
        o = b[0] * y[ch] + state[ch, 0]
        state[ch, 0] = b[1] * y[ch] - a[1] * o + state[ch, 1]
        state[ch, 1] = b[2] * y[ch] - a[2] * o
        out[ch] = o


@njit
def observer_step(phi, gamma, gain, x, positions, torque: float, out) -> None:
    """One sample of :class:`Observer`: predict with ``torque``, correct with the readings.

    phi (4, 4), gamma (4,), gain (4, 2); x (4,) the estimate in paper coordinates, updated;
    positions (θ_m, α_m); out (4,) the estimate as η̂ = (θ, α, θ̇, α̇).
    """
    prior = np.empty(4)
    for i in range(4):
        acc = 0.0
        for j in range(4):
            acc += phi[i, j] * x[j]
        prior[i] = acc + gamma[i] * torque
    e0, e1 = positions[0] - (prior[0] - prior[2]), positions[1] - prior[2]
    for i in range(4):
        x[i] = prior[i] + (gain[i, 0] * e0 + gain[i, 1] * e1)
    out[0], out[1], out[2], out[3] = x[0] - x[2], x[2], x[1] - x[3], x[3]


def tustin_highpass(omega: float, zeta: float, period: float) -> tuple[np.ndarray, np.ndarray]:
    """(b, a), each (3,), a[0] = 1: H(s) = ω² s/(s² + 2ζωs + ω²) under s = (2/T)(z−1)/(z+1).

    With K = 2/T, H(z) = ω² K (z² − 1) / (D0 z² + D1 z + D2), D0 = K² + 2ζωK + ω²,
    D1 = 2(ω² − K²), D2 = K² − 2ζωK + ω² [ω rad/s, T s].
    """
    omega, zeta = check_positive("filter_omega", omega), check_positive("filter_zeta", zeta)
    k = 2.0 / check_positive("sample period", period)
    d0 = k * k + 2.0 * zeta * omega * k + omega * omega
    b = np.array([omega**2 * k, 0.0, -(omega**2) * k]) / d0
    a = np.array([d0, 2.0 * (omega**2 - k * k), k * k - 2.0 * zeta * omega * k + omega**2]) / d0
    return b, a


class VelocityFilter:
    """The discrete high-pass filter of :func:`tustin_highpass`, one per input channel.

    Direct form II transposed; the state ``s`` has shape (..., channels, 2).
    """

    def __init__(self, omega: float, zeta: float, period: float) -> None:
        self.b, self.a = tustin_highpass(omega, zeta, period)
        self.s: np.ndarray = np.zeros(2)

    def reset(self, y0: np.ndarray) -> None:
        """Rest at the constant input y0 (..., channels): zero output, s1 = −b0 y0, s2 = b2 y0."""
        y0 = np.asarray(y0, dtype=float)
        self.s = np.stack([-self.b[0] * y0, self.b[2] * y0], axis=-1)

    def step(self, y: np.ndarray) -> np.ndarray:
        """Filter one sample y (..., channels); return the rate estimate [unit of y per s]."""
        y = np.asarray(y, dtype=float)
        state = np.ascontiguousarray(self.s.reshape(-1, 2))
        flat, out = np.ascontiguousarray(y.ravel()), np.empty(y.size)
        highpass_step(self.b, self.a, state, flat, out)
        self.s = state.reshape(y.shape + (2,))
        return out.reshape(y.shape)


class Observer:
    """Steady-state Kalman filter of ẋ = A x + B u (eq. 8, the controller's model) at T_s.

    x⁺ = Φ x + Γ u (torque held over the sample), readings y = (θ_m, α_m) = C x + v.
    Process noise: a white torque of σ_w through Γ (model error) and, on the two rate
    states that eq. 9's disturbances d2, d4 enter, white accelerations σ_a held over the
    sample: Q = σ_w² Γ Γᵀ + (σ_a T)² (e2 e2ᵀ + e4 e4ᵀ). Reading noise
    R = diag(Δθ²/12, Δα²/12 + σ_α²): quantization as uniform noise, and the gauge's own.
    Per sample: predict with the torque of the interval that just ended, then correct
    with the new readings, x̂ ← x̂⁻ + L (y − C x̂⁻) (:func:`observer_step`), L the
    stationary gain of the discrete Riccati equation (scipy ``solve_discrete_are``). The
    controller gets the whole
    estimate η̂, positions included (the raw encoder steps and gauge noise would otherwise
    pass the gain chain to u). Starts at rest on the first readings, as the high-pass
    filter does.
    """

    def __init__(self, model: PlantParams, rig: RigParams, period: float) -> None:
        self.phi, self.gamma = zoh_matrices(model, period)
        floor = 1e-12  # (1 µrad)²: keeps R and Q definite when a reading is exact
        r = np.diag(
            [
                rig.encoder_step**2 / 12.0 + floor,
                rig.gauge_resolution**2 / 12.0 + rig.gauge_noise**2 + floor,
            ]
        )
        accel = np.diag([0.0, 1.0, 0.0, 1.0]) * (rig.observer_accel * period) ** 2
        q = rig.observer_torque**2 * np.outer(self.gamma, self.gamma) + accel + floor * np.eye(4)
        try:
            p = solve_discrete_are(self.phi.T, READOUT.T, q, r)
            self.gain = p @ READOUT.T @ np.linalg.inv(READOUT @ p @ READOUT.T + r)  # (4, 2)
            error = (np.eye(4) - self.gain @ READOUT) @ self.phi  # estimate error dynamics
            stable = bool(
                np.all(np.isfinite(error)) and np.abs(np.linalg.eigvals(error)).max() < 1.0 + 1e-9
            )
        except (np.linalg.LinAlgError, ValueError):
            stable = False
        if not stable:
            raise ParameterError(
                "the observer's Riccati equation has no stabilizing solution for "
                f"rig.observer_torque = {rig.observer_torque:g} N·m, rig.observer_accel = "
                f"{rig.observer_accel:g} rad/s² at {period:g} s; lower observer_torque or "
                "raise observer_accel"
            )


EXACT, HPF, OBSERVER = range(3)
"""Velocity sensor codes (``RigParams.velocity``) of :func:`measure`."""
IDEAL, TORQUE, DC_MOTOR = range(3)
"""Actuator codes (``RigParams.actuator``) of :func:`measure`."""
CODES = {"exact": EXACT, "hpf": HPF, "observer": OBSERVER}
CODES.update(ideal=IDEAL, torque=TORQUE, dc_motor=DC_MOTOR)


def rig_vector(rig: RigParams) -> np.ndarray:
    """(Δθ, Δα, σ_α, τ_max, V_max, C1, C2) of the rig [rad, rad, rad, N·m, V, N·m/V, N·m·s/rad]."""
    return np.array(
        [
            rig.encoder_step,
            rig.gauge_resolution,
            rig.gauge_noise,
            rig.torque_limit,
            rig.voltage_limit,
            rig.motor_gain,
            rig.back_emf,
        ]
    )


@njit
def torque_estimate(actuator: int, rigp, command: float, theta_dot: float) -> float:
    """The torque [N·m] the software expects from the actuator input it sent.

    ``torque``: the command clamped to ±τ_max (exactly what MuJoCo applies); ``dc_motor``:
    C1·clamp(V, ±V_max) − C2·θ̇ with the estimated hub rate θ̇; ``ideal``: the command.
    ``rigp``: :func:`rig_vector`.
    """
    if actuator == TORQUE:
        return min(max(command, -rigp[3]), rigp[3])
    if actuator == DC_MOTOR:
        return rigp[5] * min(max(command, -rigp[4]), rigp[4]) - rigp[6] * theta_dot
    return command


@njit
def measure(
    velocity: int,
    actuator: int,
    rigp,
    hpf,
    obs,
    obs_x,
    hpf_s,
    eps: float,
    eta,
    command: float,
    start: bool,
    out,
) -> None:
    """One reading out (4,) = η_m of the true η = (θ, α, θ̇, α̇) (4,) at a sample instant.

    The encoder and the gauge with noise σ_α ε (:func:`read_positions`); the rates: the
    true ones (``EXACT``), the filter (``HPF``, b, a in ``hpf`` (6,), state ``hpf_s``
    (2, 2)), or the observer's estimate (``OBSERVER``, Φ, Γ, L in ``obs`` (4, 7), estimate
    ``obs_x`` (4,), fed with the torque :func:`torque_estimate` of ``command``, the input
    held since the last sample). ``start``: the first reading, filter or observer put at
    rest on it (rates 0). ``rigp``: :func:`rig_vector`.
    """
    positions = np.empty(2)
    read_positions(eta, rigp[0], rigp[1], rigp[2], eps, positions)
    out[0], out[1] = positions[0], positions[1]
    if velocity == OBSERVER:
        if start:
            obs_x[0], obs_x[1] = positions[0] + positions[1], 0.0
            obs_x[2], obs_x[3] = positions[1], 0.0
            out[2] = out[3] = 0.0
        else:
            torque = torque_estimate(actuator, rigp, command, obs_x[1] - obs_x[3])
            observer_step(obs[:, :4], obs[:, 4], obs[:, 5:7], obs_x, positions, torque, out)
    elif velocity == HPF:
        if start:
            for ch in range(2):
                hpf_s[ch, 0], hpf_s[ch, 1] = -hpf[0] * positions[ch], hpf[2] * positions[ch]
            out[2] = out[3] = 0.0
        else:
            rates = np.empty(2)
            highpass_step(hpf[:3], hpf[3:], hpf_s, positions, rates)
            out[2], out[3] = rates[0], rates[1]
    else:
        out[2], out[3] = eta[2], eta[3]


class Sensors:
    """Sampled measurement of the joint state η = (θ, α, θ̇, α̇) (..., 4) for the controller.

    Each reading is :func:`measure` (the compiled loop's own) on each row; the class holds
    the filter's and observer's states per row and draws the noise.

    Args:
        rig: Resolutions, noise, velocity sensor and seed.
        period: Sample period [s] (the filter's discretization step).
        model: The controller's plant model, for the ``observer`` (required by it).
    """

    def __init__(self, rig: RigParams, period: float, model: PlantParams | None = None) -> None:
        self.rig = rig
        self.period = check_positive("sample period", period)
        self.hpf, self.obs = np.zeros(6), np.zeros((4, 7))
        self.observer = None
        if rig.velocity == "hpf":
            self.hpf = np.concatenate(tustin_highpass(rig.filter_omega, rig.filter_zeta, period))
        elif rig.velocity == "observer":
            if model is None:
                raise ParameterError("rig.velocity = 'observer' needs the controller's model")
            self.observer = Observer(model, rig, period)
            o = self.observer
            self.obs = np.hstack((o.phi, o.gamma[:, None], o.gain))
        self.rigp = rig_vector(rig)
        self.rng = np.random.default_rng(rig.seed)
        self._obs_x, self._hpf_s = np.zeros((1, 4)), np.zeros((1, 2, 2))

    def _read(self, eta: np.ndarray, command: float, start: bool) -> np.ndarray:
        """:func:`measure` of every row of η (..., 4)."""
        eta = np.asarray(eta, dtype=float)
        rows = np.ascontiguousarray(np.reshape(eta, (-1, 4)))
        eps = np.zeros(rows.shape[0])
        if self.rig.gauge_noise > 0.0:
            eps = np.asarray(self.rng.standard_normal(rows.shape[0]))
        if start or self._obs_x.shape[0] != rows.shape[0]:  # at rest (zero) before a reset
            self._obs_x, self._hpf_s = np.zeros((rows.shape[0], 4)), np.zeros((rows.shape[0], 2, 2))
        out = np.empty(rows.shape)
        velocity, actuator = CODES[self.rig.velocity], CODES[self.rig.actuator]
        for i in range(rows.shape[0]):
            measure(
                velocity,
                actuator,
                self.rigp,
                self.hpf,
                self.obs,
                self._obs_x[i],
                self._hpf_s[i],
                float(eps[i]),
                rows[i],
                float(command),
                start,
                out[i],
            )
        return out.reshape(eta.shape)

    def reset(self, eta: np.ndarray) -> np.ndarray:
        """Restart the noise and the filter at the true η; return the first measurement.

        The filter starts at rest on the first readings (a rig switched on at rest), so
        its first rate estimates are 0 whatever the true initial rates.
        """
        self.rng = np.random.default_rng(self.rig.seed)
        return self._read(eta, 0.0, True)

    def sample(self, eta: np.ndarray, command: float = 0.0) -> np.ndarray:
        """The measured η at a sample instant from the true η (..., 4).

        ``command``: the actuator input held since the last sample (the observer's input,
        through :func:`torque_estimate`).
        """
        return self._read(eta, command, False)
