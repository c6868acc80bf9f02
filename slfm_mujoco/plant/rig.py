"""The rig between the controller and the physics: actuator, sensors, clocks, link damping.

A scenario's ``[rig]`` table is parsed into :class:`RigParams`; its defaults are the ideal
rig of the paper (any torque, exact states, no delay, no link damping), so a scenario
without ``[rig]`` runs exactly as before. Sources of the SRV02 / Rotary Flexible Link
numbers quoted in the docstrings: ``slfm_mujoco/DESIGN.md`` §7 and ``models/README.md``.

==============  =====================  ===============================================
symbol          field                  meaning [unit]
==============  =====================  ===============================================
τ_max           ``torque_limit``       ±limit of the ``torque`` actuator [N·m]
V_max           ``voltage_limit``      ±limit of the ``dc_motor`` command [V]
C1              ``motor_gain``         η_g K_g η_m k_t/R_m, torque per volt [N·m/V]
C2              ``back_emf``           η_g K_g² η_m k_t k_m/R_m, back-EMF damping [N·m·s/rad]
f_s             ``sample_rate``        sensor sample rate [Hz]; 0: the control rate
d               ``delay``              computation delay [samples], 0 … MAX_DELAY
k               ``command_gain``       factor on the controller's command [–]
n_enc           ``encoder_counts``     hub encoder counts per revolution; 0: exact θ
Δα              ``gauge_resolution``   strain-gauge quantum [rad]; 0: exact α
σ_α             ``gauge_noise``        sd of the gauge's Gaussian noise [rad]
–               ``velocity``           ``exact``, ``hpf`` (high-pass filter) or ``observer``
ω_c, ζ_f        ``filter_omega/zeta``  the filter ω_c² s/(s² + 2ζ_f ω_c s + ω_c²) [rad/s, –]
σ_w             ``observer_torque``    the observer's process noise, a torque [N·m]
σ_a             ``observer_accel``     its process noise on the rates [rad/s²]
–               ``seed``               seed of the noise generator
ζ_l             ``link_damping``       damping ratio of the link's first mode [–]
==============  =====================  ===============================================
"""

from __future__ import annotations

import dataclasses
import math

from slfm_mujoco.checks import check_positive
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.schema import Field

MAX_DELAY = 16
"""Longest computation delay [samples]: 16 ms at the rigs' 1 kHz, past the delay margin of
every controller on ``table2-rig`` but SMC's (``slfm study margins``: the others fail at 4
to 14 extra samples; the default LQR's linear loop is unstable from 9). Each sample is a
slot of the compiled loop's ring (O(1) a sample whatever d) and, per control period, a
state of MPC's model, which 16 keeps small."""
MAX_COMMAND_GAIN = 20.0
"""Largest factor on the controller's command (the margins study's gain search stops at it)."""

ACTUATORS = ("ideal", "torque", "dc_motor")
"""``ideal``: torque u with no limit; ``torque``: a MuJoCo motor limited to ±τ_max;
``dc_motor``: voltage V limited to ±V_max, torque C1·V − C2·θ̇ applied by MuJoCo."""

VELOCITY_SENSORS = ("exact", "hpf", "observer")
"""How θ̇ and α̇ reach the controller: the true rates, the Quanser high-pass filter, or a
steady-state Kalman filter of the controller's model (``plant/sensors.py``)."""

RIG_FIELDS: dict[str, Field] = {
    "actuator": Field(str, "ideal", choices=ACTUATORS, doc="actuator model"),
    "torque_limit": Field(
        float, 5.0, range=(0.0, 1e6), bounds="(]", doc="τ_max of the torque actuator [N·m]"
    ),
    "voltage_limit": Field(
        float, 10.0, range=(0.0, 1e4), bounds="(]", doc="V_max of the dc_motor [V]"
    ),
    "motor_gain": Field(
        float, 0.128, range=(0.0, 1e4), bounds="(]", doc="C1, dc_motor torque per volt [N·m/V]"
    ),
    "back_emf": Field(float, 0.069, range=(0.0, 1e4), doc="C2, back-EMF damping [N·m·s/rad]"),
    "sample_rate": Field(
        float, 0.0, range=(0.0, 1e7), doc="sensor sample rate [Hz]; 0: the control rate"
    ),
    "delay": Field(int, 0, range=(0, MAX_DELAY), doc="computation delay [samples]"),
    "command_gain": Field(
        float,
        1.0,
        range=(0.0, MAX_COMMAND_GAIN),
        bounds="(]",
        doc="k, factor on the controller's command before the actuator input [–]",
    ),
    "encoder_counts": Field(
        int, 0, range=(0, 2**31 - 1), doc="hub encoder counts per revolution; 0: exact θ"
    ),
    "gauge_resolution": Field(
        float, 0.0, range=(0.0, 1.0), doc="strain-gauge quantum [rad]; 0: exact α"
    ),
    "gauge_noise": Field(
        float, 0.0, range=(0.0, 1.0), doc="sd of the gauge's Gaussian noise [rad]"
    ),
    "velocity": Field(str, "exact", choices=VELOCITY_SENSORS, doc="rate sensor"),
    "filter_omega": Field(
        float,
        2.0 * math.pi * 50.0,
        range=(0.0, 1e7),
        bounds="(]",
        doc="ω_c of the velocity filter [rad/s]",
    ),
    "filter_zeta": Field(
        float, 0.9, range=(0.0, 100.0), bounds="(]", doc="ζ_f of the velocity filter"
    ),
    "observer_torque": Field(
        float,
        1.0,
        range=(0.0, 1e3),
        bounds="(]",
        doc="σ_w, the observer's process noise as a torque [N·m]",
    ),
    "observer_accel": Field(
        float, 0.05, range=(0.0, 1e4), doc="σ_a, the observer's process noise on the rates [rad/s²]"
    ),
    "seed": Field(int, 0, range=(0, 2**63 - 1), doc="seed of the sensor noise"),
    "link_damping": Field(
        float, 0.0, range=(0.0, 1.0), bounds="[)", doc="ζ_l, damping ratio of the link's first mode"
    ),
}
"""The ``[rig]`` table's declaration (:mod:`slfm_mujoco.schema`); the ranges are what the
models can mean (ζ_l < 1: an underdamped mode; at most :data:`MAX_DELAY` samples of
delay)."""


@dataclasses.dataclass(frozen=True)
class RigParams:
    """The ``[rig]`` table (defaults: the ideal rig). Validated on construction."""

    actuator: str = "ideal"
    """One of :data:`ACTUATORS`."""
    torque_limit: float = 5.0
    """τ_max [N·m] of the ``torque`` actuator (unused otherwise)."""
    voltage_limit: float = 10.0
    """V_max [V] of the ``dc_motor`` (the Q8-USB DAC's ±10 V)."""
    motor_gain: float = 0.128
    """C1 [N·m/V] of the ``dc_motor`` (SRV02, high gear: 0.9·70·0.69·7.68e-3/2.6)."""
    back_emf: float = 0.069
    """C2 [N·m·s/rad] of the ``dc_motor`` (SRV02, high gear: C1·K_g k_m)."""
    sample_rate: float = 0.0
    """f_s [Hz]: sensors sample (and the command may change) every 1/f_s; 0 means the
    control rate. The physics step must divide 1/f_s, and 1/f_s the control period."""
    delay: int = 0
    """Computation delay d in samples, 0 … :data:`MAX_DELAY`: the input set at sample i acts
    from sample i + d (1: read-compute-write in one tick). With m samples per control
    period, d > m spans several periods."""
    command_gain: float = 1.0
    """k [–]: the rig sends k u for the controller's command u (the margins' gain factor);
    the actuator input, the delay line, the observer and the asked torque all see k u.
    1.0 (the default) is no factor: the results are those of a rig without it."""
    encoder_counts: int = 0
    """Hub encoder counts per revolution (4096 for the SRV02 in quadrature); 0: exact θ."""
    gauge_resolution: float = 0.0
    """Quantum of the strain-gauge reading [rad] (0.0606 rad/V × 20 V/2¹⁶ = 1.85e-5)."""
    gauge_noise: float = 0.0
    """Standard deviation of the gauge's Gaussian noise [rad], added before quantization."""
    velocity: str = "exact"
    """One of :data:`VELOCITY_SENSORS`."""
    filter_omega: float = 2.0 * math.pi * 50.0
    """ω_c of the velocity filter [rad/s] (Quanser: 2π·50)."""
    filter_zeta: float = 0.9
    """ζ_f of the velocity filter [–] (Quanser: 0.9)."""
    observer_torque: float = 1.0
    """σ_w [N·m]: the observer's process noise, a white torque through the input channel
    (model error); larger trusts the readings more."""
    observer_accel: float = 0.05
    """σ_a [rad/s²]: the observer's process noise on θ̇ + α̇ and α̇, where eq. 9's
    disturbances enter; 0.05 is the largest amplitude of Table 1's."""
    seed: int = 0
    """Seed of the ``numpy.random.Generator`` of the sensor noise."""
    link_damping: float = 0.0
    """ζ_l of the link's first (clamped-hub) mode [–]; the measured SRV02 link has 0.034."""

    def __post_init__(self) -> None:
        for name, field in RIG_FIELDS.items():
            object.__setattr__(self, name, field.check(f"rig.{name}", getattr(self, name)))

    @property
    def exact_sensors(self) -> bool:
        """True when the controller reads the true state (no quantization, noise, filter)."""
        return (
            self.encoder_counts == 0
            and self.gauge_resolution == 0.0
            and self.gauge_noise == 0.0
            and self.velocity == "exact"
        )

    @property
    def control_limit(self) -> float:
        """Bound of the actuator's input: τ_max [N·m], V_max [V], or inf (``ideal``)."""
        return {"torque": self.torque_limit, "dc_motor": self.voltage_limit}.get(
            self.actuator, math.inf
        )

    @property
    def encoder_step(self) -> float:
        """Angle of one encoder count 2π/n_enc [rad] (0 for an exact θ)."""
        return 2.0 * math.pi / self.encoder_counts if self.encoder_counts else 0.0

    def sample_period(self, dt: float, control_period: float) -> float:
        """1/f_s [s] (the control period when f_s = 0), checked against the two clocks.

        Raises:
            ParameterError: 1/f_s is not an integer multiple of the physics step ``dt``,
                or the control period is not an integer multiple of 1/f_s.
        """
        check_positive("simulation.dt", dt)
        if self.sample_rate == 0.0:
            return control_period
        period = 1.0 / self.sample_rate
        per_step = period / dt
        if round(per_step) < 1 or abs(per_step - round(per_step)) > 1e-9 * per_step:
            raise ParameterError(
                f"rig.sample_rate ({self.sample_rate:g} Hz) must divide the physics rate "
                f"1/simulation.dt ({1.0 / dt:g} Hz) into an integer ratio"
            )
        per_control = control_period / period
        if round(per_control) < 1 or abs(per_control - round(per_control)) > 1e-9 * per_control:
            raise ParameterError(
                f"simulation.control_period ({control_period:g} s) must be an integer multiple "
                f"of the rig's sample period 1/rig.sample_rate ({period:g} s)"
            )
        return period
