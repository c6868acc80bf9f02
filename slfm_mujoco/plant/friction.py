"""Dry friction of the hub: Coulomb sliding friction with a static breakaway torque.

A real rotary rig's hub does not only damp (B_eq θ̇): its bearings and gear hold it still
against a small torque and brake it by a constant one while it turns. A recording of one
(RIG.md, "A real rig") shows both: with a hub P gain of 6 V/rad the hub stops 0.015 rad
short of its reference (the sliding friction), with tip feedback it is held at rest with
0.4 V applied (the static friction, larger). The law, per physics step of length h, on the
hub rate ω at the step's start (a stick-slip "switch" model, Karnopp 1985, with the rate
set to rest when it sticks so that a stuck hub does not creep):

- **sliding** (ω clear of 0): τ_f = −F_c sign(ω);
- **at rest** (ω = 0, ω changed sign over the last step, or the hub was stuck over the
  last step and |ω| < :data:`REST_RATE`, the drift of a held step): the
  rate is set to 0 and the torque D that would accelerate the hub from rest is found
  (everything else on the hub: actuator, damping, the link's reaction, disturbances,
  divided by the hub's inverse inertia); the hub **sticks**, τ_f = −D, while
  |D| ≤ max(F_c, F_s), and otherwise **breaks away** with τ_f = −F_c sign(D).

τ_f is held over the step (a generalized force on the hub joint: MuJoCo's
``qfrc_applied``, the reduced model's torque input), beside a constant bias torque τ_b
(``plant.hub_bias``: a real hub's stops are asymmetric) that D includes. The joint's own
``frictionloss`` (MuJoCo's dry friction) is not used because it has one level for both
regimes, and the recordings need two. With F_c = F_s = τ_b = 0 (the default) nothing here
runs and every plant steps exactly as it did before.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from slfm_mujoco.jit import njit

REST_RATE = 1e-4
"""|ω| [rad/s] below which a hub that was stuck over the last step is still at rest: the
rate it picks up within one held step (the link's pull changes during the step) is orders
below this. A hub that broke away slides on however slowly it starts."""


@njit
def at_rest(rate: float, previous: float, stuck: bool) -> bool:
    """True when the hub rate ω [rad/s] is at rest (module docstring).

    At rest: 0, crossed 0 since ``previous``, or the drift of a hub ``stuck`` over the last
    step.
    """
    return rate == 0.0 or rate * previous < 0.0 or (stuck and abs(rate) < REST_RATE)


@njit
def sliding_torque(rate: float, f_c: float) -> float:
    """τ_f = −F_c sign(ω) [N·m] of a sliding hub."""
    return -math.copysign(f_c, rate)


@njit
def holds(drive: float, f_c: float, f_s: float) -> bool:
    """True when a hub at rest sticks under the drive D [N·m]: |D| <= max(F_c, F_s)."""
    return abs(drive) <= max(f_c, f_s)


@njit
def resting_torque(drive: float, f_c: float, f_s: float) -> float:
    """τ_f [N·m] of a hub at rest under the drive D [N·m]: −D (it sticks) or −F_c sign(D)."""
    if holds(drive, f_c, f_s):
        return -drive
    return -math.copysign(f_c, drive)


class HubFriction:
    """The law on the hub joint of a MuJoCo model (the lumped plant and the beam).

    :meth:`apply` before each ``mj_step`` writes ``base`` + τ_f into the hub's
    ``qfrc_applied`` (``base``: what the plant's disturbance put there). At rest the drive
    is D = q̈_hub / (M⁻¹)_hub,hub of ``mj_forward`` at ω = 0 without τ_f (M of the current
    configuration, so the beam's changing inertia is right too).

    Args:
        model, data: The plant's MuJoCo model and data.
        dof: The hub joint's dof address.
        f_c, f_s, bias: F_c, F_s and τ_b [N·m]
            (:class:`~slfm_mujoco.plant.params.PlantParams`).
    """

    def __init__(self, model, data, dof: int, f_c: float, f_s: float, bias: float) -> None:
        self.model, self.data, self.dof = model, data, int(dof)
        self.f_c, self.f_s, self.bias = float(f_c), float(f_s), float(bias)
        self.dry = self.f_c > 0.0 or self.f_s > 0.0
        self.base = 0.0
        self.previous = 0.0
        self.stuck = False
        self._unit = np.zeros((1, model.nv))
        self._unit[0, self.dof] = 1.0
        self._column = np.zeros((1, model.nv))

    def reset(self) -> None:
        """Forget the last step: no disturbance, the current rate as the previous one."""
        self.base = 0.0
        self.previous = float(self.data.qvel[self.dof])
        self.stuck = False

    def step(self, n: int) -> None:
        """N physics steps of the plant, the friction torque set before each."""
        for _ in range(n):
            self.apply()
            mujoco.mj_step(self.model, self.data)

    def apply(self) -> float:
        """Set the hub's friction torque for the next step; return it [N·m]."""
        d, dof = self.data, self.dof
        rate = float(d.qvel[dof])
        load = self.base + self.bias
        if not self.dry:
            d.qfrc_applied[dof] = load
            return 0.0
        if at_rest(rate, self.previous, self.stuck):
            d.qvel[dof] = rate = 0.0
            d.qfrc_applied[dof] = load
            mujoco.mj_forward(self.model, d)
            mujoco.mj_solveM(self.model, d, self._column, self._unit)
            drive = d.qacc[dof] / self._column[0, dof]
            tau = resting_torque(drive, self.f_c, self.f_s)
            self.stuck = holds(drive, self.f_c, self.f_s)
        else:
            tau = sliding_torque(rate, self.f_c)
            self.stuck = False
        d.qfrc_applied[dof] = load + tau
        self.previous = rate
        return tau
