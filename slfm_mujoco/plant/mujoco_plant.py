"""The MuJoCo plant: reset, apply torque, step, read the state in the paper's coordinates."""

from __future__ import annotations

import mujoco
import numpy as np

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.plant.coordinates import paper_to_joint
from slfm_mujoco.plant.friction import HubFriction
from slfm_mujoco.plant.interface import MUJOCO, PlantArrays, mjdata_arrays, placeholder_arrays
from slfm_mujoco.plant.model import (
    DEFAULT_INTEGRATOR,
    DEFAULT_TIMESTEP,
    hub_torque_address,
    lumped_model,
    route_mujoco_warnings,
)
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.rig import RigParams


class MujocoPlant:
    """The lumped SLFM stepped by MuJoCo.

    Every plant of the package (this one, the reduced models' wrappers, the beam) offers
    the same interface to the closed loop: ``timestep``, ``time``, ``reset(x0)``,
    ``set_torque(u)``, ``applied_torque()``, ``set_disturbance(d)``, ``step(n)``, ``x``,
    ``qpos`` and ``warnings()``.

    Args:
        params: Plant parameters (Table 1 defaults).
        timestep: Physics step in [s].
        integrator: One of :data:`slfm_mujoco.plant.model.INTEGRATORS`.
        model: A compiled model to use instead of building one from ``params`` (by
            :func:`~slfm_mujoco.plant.model.lumped_model`: a compiled copy written).
        rig: Actuator and link damping (:func:`slfm_mujoco.plant.model.apply_rig`; ideal
            by default).

    Ids of the joints, actuator and tip site are resolved once here.
    """

    def __init__(
        self,
        params: PlantParams | None = None,
        timestep: float = DEFAULT_TIMESTEP,
        integrator: str = DEFAULT_INTEGRATOR,
        model: mujoco.MjModel | None = None,
        rig: RigParams | None = None,
    ) -> None:
        self.params = params if params is not None else PlantParams()
        self.rig = rig if rig is not None else RigParams()
        route_mujoco_warnings()
        self.model = (
            model
            if model is not None
            else lumped_model(self.params, timestep, integrator, rig=self.rig)
        )
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._qpos = [
            m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)]
            for n in ("hub", "link")
        ]
        self._dof = [
            m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)]
            for n in ("hub", "link")
        ]
        self._motor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "motor")
        self._tip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tip")
        if min(self._qpos + self._dof + [self._motor, self._tip]) < 0:
            raise SlfmError("model must have joints 'hub', 'link', actuator 'motor', site 'tip'")
        self._torque_sensor = hub_torque_address(m)
        self._mass: np.ndarray | None = None
        p = self.params
        self._friction = (
            HubFriction(m, self.data, self._dof[0], p.friction, p.breakaway, p.hub_bias)
            if p.hub_load
            else None
        )
        self.reset()

    @property
    def timestep(self) -> float:
        """Physics step [s]."""
        return float(self.model.opt.timestep)

    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return float(self.data.time)

    def reset(self, x0: np.ndarray | None = None, time: float = 0.0) -> None:
        """Reset to the paper-coordinate state x0 = (x1, x2, x3, x4) (zeros by default)."""
        mujoco.mj_resetData(self.model, self.data)
        x0 = np.zeros(4) if x0 is None else np.asarray(x0, dtype=float)
        if x0.shape != (4,) or not np.all(np.isfinite(x0)):
            raise SlfmError(f"x0 must be 4 finite numbers (x1, x2, x3, x4), got {x0.tolist()}")
        theta, alpha, theta_dot, alpha_dot = paper_to_joint(x0)
        self.data.qpos[self._qpos] = (theta, alpha)
        self.data.qvel[self._dof] = (theta_dot, alpha_dot)
        self.data.time = time
        mujoco.mj_forward(self.model, self.data)
        if self._friction is not None:
            self._friction.reset()

    def set_torque(self, u: float) -> None:
        """Set the actuator's control u, held: torque [N·m] (voltage [V] for a ``dc_motor``)."""
        self.data.ctrl[self._motor] = u

    def applied_torque(self) -> float:
        """The torque the actuator applies now [N·m], after MuJoCo's limits and back-EMF.

        Runs ``mj_forward`` (the state after ``mj_step`` has stale derived quantities) and
        reads the ``actuatorfrc`` sensor ``hub_torque`` (equal to ``qfrc_actuator`` of the
        hub for gear 1).
        """
        mujoco.mj_forward(self.model, self.data)
        return float(self.data.sensordata[self._torque_sensor])

    def set_acceleration_disturbance(self, d2: float, d4: float) -> None:
        """Add d2 to ẋ2 = θ̈ + α̈ and d4 to ẋ4 = α̈ [rad/s²] (eq. 9), as joint forces M·q̈_d."""
        # Both hinges share one axis, so M is constant (models/README.md): read it once.
        if self._mass is None:
            mass = np.zeros((self.model.nv, self.model.nv))
            mujoco.mj_fullM(self.model, self.data, mass)
            self._mass = mass[np.ix_(self._dof, self._dof)]
        # Columns times components, not a matrix product: the compiled loop does the same
        # (sim/engine.py: _disturb), and one rounding keeps both on one trajectory.
        self.data.qfrc_applied[self._dof] = self._mass[:, 0] * (d2 - d4) + self._mass[:, 1] * d4
        if self._friction is not None:
            self._friction.base = float(self.data.qfrc_applied[self._dof[0]])

    def set_disturbance(self, d: np.ndarray) -> None:
        """Apply the eq. 9 disturbances d = (d1, d2, d3, d4): only d2 and d4 (accelerations).

        d1 and d3 would add to the kinematic identities ẋ1 = x2, ẋ3 = x4, which a physical
        plant cannot do; they are ignored here (DESIGN.md).
        """
        self.set_acceleration_disturbance(d[1], d[3])

    def step(self, n: int = 1) -> None:
        """Advance n physics steps with the current torque (and the hub's friction)."""
        if self._friction is None:
            mujoco.mj_step(self.model, self.data, nstep=n)
        else:
            self._friction.step(n)

    @property
    def joint_state(self) -> np.ndarray:
        """(θ, α, θ̇, α̇) [rad, rad/s], a copy."""
        d = self.data
        return np.array(
            [
                d.qpos[self._qpos[0]],
                d.qpos[self._qpos[1]],
                d.qvel[self._dof[0]],
                d.qvel[self._dof[1]],
            ]
        )

    @property
    def x(self) -> np.ndarray:
        """Paper-coordinate state (x1, x2, x3, x4) = (θ+α, θ̇+α̇, α, α̇), a copy (eq. 8)."""
        qpos, qvel = self.data.qpos, self.data.qvel
        theta, alpha = qpos[self._qpos[0]], qpos[self._qpos[1]]
        theta_dot, alpha_dot = qvel[self._dof[0]], qvel[self._dof[1]]
        return np.array([theta + alpha, theta_dot + alpha_dot, alpha, alpha_dot])

    @property
    def qpos(self) -> np.ndarray:
        """MuJoCo joint positions (nq,), a copy, for replaying the motion in a video."""
        return self.data.qpos.copy()

    @property
    def tip_position(self) -> np.ndarray:
        """Cartesian position of the tip site [m], a copy."""
        return self.data.site_xpos[self._tip].copy()

    def energy(self) -> float:
        """T + V = ½J_eq θ̇² + ½J_l(θ̇+α̇)² + ½K_s α² [J] from the state (Section 2.1)."""
        _, alpha, theta_dot, alpha_dot = self.joint_state
        p = self.params
        return 0.5 * (
            p.j_eq * theta_dot**2 + p.j_l * (theta_dot + alpha_dot) ** 2 + p.k_s * alpha**2
        )

    def warnings(self) -> int:
        """Total count of MuJoCo warnings raised so far."""
        return int(sum(w.number for w in self.data.warning))

    def engine_arrays(self) -> PlantArrays:
        """The live ``MjData`` arrays, ids, M of (hub, link) and (M⁻¹)_hub,hub at this state."""
        m, d, p = self.model, self.data, self.params
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        fric = np.array([p.friction, p.breakaway, 1.0, p.hub_bias])
        if p.has_friction:  # (M⁻¹)_hub,hub (constant: both hinges share one axis)
            unit, column = np.zeros((1, m.nv)), np.zeros((1, m.nv))
            unit[0, self._dof[0]] = 1.0
            mujoco.mj_solveM(m, d, column, unit)
            fric[2] = column[0, self._dof[0]]
        return placeholder_arrays(
            MUJOCO,
            self.timestep,
            p.hub_load,
            fric,
            ids=np.array(
                [*self._qpos, *self._dof, self._motor, max(self._torque_sensor, 0)], np.int64
            ),
            **mjdata_arrays(m, d),
            mass=full[np.ix_(self._dof, self._dof)],
        )

    def engine_sync(self, steps: int) -> None:
        """Nothing to count: ``MjData`` holds the time."""
