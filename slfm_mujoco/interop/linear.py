"""The linearized plant and a linear state-feedback loop as python-control ``StateSpace``.

Needs the optional extra ``control`` (``pip install -e ".[control]"``). Notation as in
eq. 8 (:func:`slfm_mujoco.plant.reduced.state_matrices`)::

    ẋ = A x + B u,   y = C x = x1 (tip angle θ + α),   C = (1, 0, 0, 0)

With a scenario's ``[rig]`` (:func:`~slfm_mujoco.plant.reduced.rig_state_matrices`), the plant
is the rig's: its input the actuator's (the voltage of a ``dc_motor``, whose back-EMF C2 adds
to B_eq), the link damping B_l in A, and a computation delay of d samples, τ = d T_s, as the
first-order Padé element (1 − sτ/2)/(1 + sτ/2) in series with the input. The poles reported
are those of A (the delay's Padé pole 2/τ is reported apart: it is an approximation, not the
rig's). The loop of a controller on the rig: its torque u becomes the input
V = (u + C2 θ̇)/C1 (``sim/engine.py: _input``), which cancels the
back-EMF, so the loop sees the torque plant with B_l, delayed.

A and B (ideal rig) are the linearization of the MuJoCo plant as well (``slfm validate`` checks that
MuJoCo's finite-difference linearization equals them to ~1e-15); the fractional plant
(Caputo order q < 1) has no rational transfer function and is not exported.

A linear state feedback about a constant reference r (the flat reference of a set point,
x_ref = (r, 0, 0, 0), needs no feedforward: the set point is an equilibrium at u = 0)::

    u = −K (x − x_ref)
    loop, broken at the plant input:   L(s) = K (sI − A)⁻¹ B       (``loop_system``)
    closed loop r → y:   ẋ = (A − B K) x + B K₁ r,   y = C x       (``closed_loop_system``)

:func:`lqr_gain` gives the continuous-time LQR gain for Q = diag(``state_weights``) and
R = ``torque_weight``, by default those of :class:`~slfm_mujoco.control.lqr.LqrGains`
(Bryson's rule). The registered ``lqr`` controller is its discrete-time counterpart at the
control period (the same weights; at T_c = 0.5 ms the gains differ by about 3 %); the
analysis here is in continuous time, where the margins have their textbook meaning.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from slfm_mujoco.checks import check_positive
from slfm_mujoco.control.lqr import LqrGains
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.reduced import rig_state_matrices, state_matrices
from slfm_mujoco.plant.rig import RigParams

C_TIP = np.array([[1.0, 0.0, 0.0, 0.0]])
"""Output row of the tip angle y = x1 (1, 4)."""
STATE_NAMES = ["x1", "x2", "x3", "x4"]
LQR_STATE_WEIGHTS = LqrGains().state_weights
"""Default diag Q, the ``lqr`` controller's [1/rad², s²/rad², 1/rad², s²/rad²]."""
LQR_TORQUE_WEIGHT = LqrGains().torque_weight
"""Default R [1/(N·m)²]."""


def _control():
    try:
        import control
    except ImportError:
        raise SlfmError(
            'python-control is not installed; install the extra: pip install -e ".[control]"'
        ) from None
    return control


def _matrices(
    params: PlantParams | None, rig: RigParams | None, torque: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(A, B): eq. 8 without a rig; the rig's plant (its torque plant with ``torque``)."""
    params = params if params is not None else PlantParams()
    if rig is None:
        return state_matrices(params)
    return rig_state_matrices(params, dataclasses.replace(rig, actuator="ideal") if torque else rig)


def plant_system(params: PlantParams | None = None, rig: RigParams | None = None):
    """The plant u → y [rad] as ``control.StateSpace`` (C = C_TIP), without the delay.

    u: the torque [N·m] (A, B of eq. 8 without ``rig``), or the rig's actuator input.
    """
    a, b = _matrices(params, rig)
    return _control().ss(
        a, b[:, None], C_TIP, 0.0, states=STATE_NAMES, inputs=["u"], outputs=["y"], name="slfm"
    )


def delay_time(rig: RigParams | None, sample_period: float | None) -> float:
    """τ = d T_s [s], the rig's computation delay (0 without a rig or a delay)."""
    if rig is None or not rig.delay:
        return 0.0
    return rig.delay * check_positive("sample period", sample_period)


def _delayed(system, tau: float):
    """``system`` with the Padé element (1 − sτ/2)/(1 + sτ/2) at its input (τ = 0: as is)."""
    if tau == 0.0:
        return system
    ct = _control()
    num, den = ct.pade(tau, 1)
    return ct.series(ct.tf2ss(ct.tf(num, den)), system)


def lqr_gain(
    params: PlantParams | None = None,
    state_weights: Sequence[float] = LQR_STATE_WEIGHTS,
    torque_weight: float = LQR_TORQUE_WEIGHT,
) -> np.ndarray:
    """Continuous LQR gain K (4,) minimizing ∫ (eᵀ Q e + R u²) dt for ẋ = A x + B u."""
    weights = np.asarray(state_weights, dtype=float)
    if weights.shape != (4,) or not np.all(np.isfinite(weights)) or np.any(weights <= 0):
        raise SlfmError(f"state_weights must be 4 numbers > 0, got {list(state_weights)!r}")
    r = check_positive("torque_weight", torque_weight)
    a, b = state_matrices(params if params is not None else PlantParams())
    k, _, _ = _control().lqr(a, b[:, None], np.diag(weights), r)
    return np.asarray(k, dtype=float)[0]


def _gain(k: Sequence[float] | np.ndarray | np.ndarray) -> np.ndarray:
    gain = np.asarray(k, dtype=float)
    if gain.shape != (4,) or not np.all(np.isfinite(gain)):
        raise SlfmError(f"state-feedback gain K must be 4 finite numbers, got {gain.tolist()}")
    return gain


def loop_system(
    params: PlantParams | None,
    k: Sequence[float] | np.ndarray,
    rig: RigParams | None = None,
    tau: float = 0.0,
):
    """L(s) = K (sI − A)⁻¹ B, the loop of u = −K x broken at the plant input (SISO).

    With ``rig``: A, B of its torque plant, and the delay τ [s] as a Padé element.
    """
    a, b = _matrices(params, rig, torque=True)
    loop = _control().ss(
        a,
        b[:, None],
        _gain(k)[None, :],
        0.0,
        states=STATE_NAMES,
        inputs=["u"],
        outputs=["Kx"],
        name="loop",
    )
    return _delayed(loop, tau)


def closed_loop_system(
    params: PlantParams | None,
    k: Sequence[float] | np.ndarray,
    rig: RigParams | None = None,
    tau: float = 0.0,
):
    """Set point r [rad] → y [rad] under u = −K (x − (r, 0, 0, 0)): (A − BK, B K₁, C_TIP).

    With ``rig``: its torque plant and the Padé delay of τ [s] on u (one more state).
    """
    a, b = _matrices(params, rig, torque=True)
    gain = _gain(k)
    ct = _control()
    if tau == 0.0:
        return ct.ss(
            a - np.outer(b, gain),
            (b * gain[0])[:, None],
            C_TIP,
            0.0,
            states=STATE_NAMES,
            inputs=["r"],
            outputs=["y"],
            name="closed loop",
        )
    # x' = A x + B w, w the delayed u = K1 r − K x; states (x, Padé state)
    states = _delayed(ct.ss(a, b[:, None], np.eye(4), 0.0), tau)
    closed = ct.feedback(states, gain[None, :], sign=-1)
    return ct.ss(
        closed.A,
        closed.B * gain[0],
        C_TIP @ closed.C,
        0.0,
        inputs=["r"],
        outputs=["y"],
        name="closed loop",
    )


def _finite(value: float) -> float | None:
    """A JSON-safe number: None for inf or NaN."""
    value = float(value)
    return value if math.isfinite(value) else None


def _complex_list(values: np.ndarray) -> list[list[float]]:
    return [
        [float(v.real), float(v.imag)]
        for v in sorted(np.asarray(values, dtype=complex), key=lambda v: (v.real, v.imag))
    ]


@dataclasses.dataclass(frozen=True)
class LinearSummary:
    """What ``slfm linearize`` reports: the plant, and with a gain the loop and closed loop.

    Complex numbers are [real, imag] pairs, sorted; an infinite value is None (JSON null).
    """

    poles: list[list[float]]
    """Plant poles [1/s]: the eigenvalues of A (the rig's, the delay's Padé pole apart)."""
    zeros: list[list[float]]
    """Finite transmission zeros of u → y [1/s] (none: relative degree 4)."""
    dc_gain: float | None
    """u → y at s = 0 [rad/(N·m)]; None (infinite): the hub is a free rotor (a pole at 0)."""
    gain: list[float] | None = None
    """K of the loop (4,)."""
    gain_margin: float | None = None
    """Gain margin of L (ratio; None: infinite, the phase never reaches −180°)."""
    phase_margin_deg: float | None = None
    """Phase margin of L [deg]."""
    gain_crossover: float | None = None
    """Frequency where |L| = 1 [rad/s]."""
    phase_crossover: float | None = None
    """Frequency where ∠L = −180° [rad/s] (None: none)."""
    closed_loop_poles: list[list[float]] | None = None
    """Eigenvalues of A − BK [1/s]."""
    closed_loop_dc_gain: float | None = None
    """r → y at s = 0 (1 for any stabilizing K: the set point is an equilibrium)."""
    input: str = "torque [N·m]"
    """What u is: the torque, or the rig's voltage [V] (``dc_motor``)."""
    delay: float = 0.0
    """The rig's computation delay τ [s] (0: none), in the loop as a Padé element."""
    delay_pade_pole: float | None = None
    """The Padé element's pole −2/τ [1/s] (None without a delay)."""
    notes: list[str] = dataclasses.field(default_factory=list)
    """What the linear model leaves out (the hub's dry friction, a nonlinear law)."""

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict."""
        return dataclasses.asdict(self)


def linear_summary(
    params: PlantParams | None = None,
    k: Sequence[float] | np.ndarray | None = None,
    rig: RigParams | None = None,
    sample_period: float | None = None,
) -> LinearSummary:
    """Poles, zeros and DC gain of the plant; with K, margins and the closed loop too.

    ``rig`` and its ``sample_period`` T_s [s] (needed for a delay): the rig's plant.
    """
    ct = _control()
    plant = plant_system(params, rig)
    tau = delay_time(rig, sample_period)
    fields: dict[str, Any] = {
        "poles": _complex_list(ct.poles(plant)),
        "zeros": _complex_list(ct.zeros(plant)),
        "dc_gain": _finite(np.real(ct.dcgain(plant))),
        "input": "voltage [V]"
        if rig is not None and rig.actuator == "dc_motor"
        else "torque [N·m]",
        "delay": tau,
        "delay_pade_pole": -2.0 / tau if tau else None,
        "notes": [],
    }
    if params is not None and params.has_friction:
        fields["notes"].append(
            f"the hub's dry friction (plant.friction = {params.friction:g}, plant.breakaway = "
            f"{params.breakaway:g} N·m) is not in this linear model: a stick-slip law has no "
            "linearization at rest (plant/friction.py); the model is the sliding hub's, "
            "without the constant friction torque"
        )
    if k is not None:
        gain = _gain(k)
        gm, pm, _, w_pc, w_gc, _ = ct.stability_margins(loop_system(params, gain, rig, tau))
        closed = closed_loop_system(params, gain, rig, tau)
        fields.update(
            gain=gain.tolist(),
            gain_margin=_finite(gm),
            phase_margin_deg=_finite(pm),
            gain_crossover=_finite(w_gc),
            phase_crossover=_finite(w_pc),
            closed_loop_poles=_complex_list(ct.poles(closed)),
            closed_loop_dc_gain=_finite(np.real(ct.dcgain(closed))),
        )
    return LinearSummary(**fields)


def bode_figure(
    params: PlantParams | None = None,
    k: Sequence[float] | np.ndarray | None = None,
    omega: np.ndarray | None = None,
    rig: RigParams | None = None,
    sample_period: float | None = None,
):
    """Bode plot (magnitude [dB], phase [deg]) of the plant u → y and, with K, of L(s).

    With ``rig``: the rig's plant and loop, the delay included (Padé).
    """
    from matplotlib.figure import Figure

    ct = _control()
    omega = np.logspace(-1, 4, 800) if omega is None else np.asarray(omega, dtype=float)
    tau = delay_time(rig, sample_period)
    systems = [("plant u → y", _delayed(plant_system(params, rig), tau))]
    if k is not None:
        systems.append(("loop L = K (sI − A)⁻¹ B", loop_system(params, k, rig, tau)))
    fig = Figure(figsize=(7.0, 5.5))
    ax_mag, ax_phase = fig.subplots(2, 1, sharex=True)
    for label, sys in systems:
        response = ct.frequency_response(sys, omega)
        mag, phase = np.abs(response.complex).ravel(), np.unwrap(np.angle(response.complex).ravel())
        ax_mag.semilogx(omega, 20 * np.log10(mag), label=label)
        ax_phase.semilogx(omega, np.degrees(phase), label=label)
    ax_mag.axhline(0.0, color="grey", linewidth=0.8)
    ax_phase.axhline(-180.0, color="grey", linewidth=0.8)
    ax_mag.set_ylabel("magnitude [dB]")
    ax_phase.set_ylabel("phase [deg]")
    ax_phase.set_xlabel("frequency ω [rad/s]")
    ax_mag.set_title("Linearized SLFM (eq. 8), tip angle y = x1")
    for ax in (ax_mag, ax_phase):
        ax.grid(True, which="both", alpha=0.3)
    ax_mag.legend()
    fig.tight_layout()
    return fig
