"""B plants stepped side by side: the two batch plants of the closed loop.

Both implement :class:`~slfm_mujoco.plant.interface.BatchPlant`.

- :class:`PlantStack` runs any B plants of :mod:`slfm_mujoco.sim.plants` one after the
  other (the reduced models, the beam, and a MuJoCo batch of one, for which a thread pool
  gains nothing and ``mj_step`` is the cheapest call).
- :class:`MujocoBatch` steps B MuJoCo models (one per sample, parameters varied) with
  ``mujoco.rollout`` on a persistent thread pool, one call per control period, and keeps
  each sample's full physics state between calls. The physics is that of ``mj_step``:
  a sample in a batch follows the trajectory it follows alone (tests/sim/test_engine.py).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from mujoco import rollout

from slfm_mujoco.plant.interface import Plant
from slfm_mujoco.plant.mujoco_plant import MujocoPlant

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
_CONTROL = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED


class PlantStack:
    """B single plants behind the batch interface, stepped one after the other."""

    def __init__(self, plants: Sequence[Plant]) -> None:
        self.plants = list(plants)
        self.batch = len(self.plants)

    @property
    def timestep(self) -> float:
        """Physics step [s]."""
        return self.plants[0].timestep

    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return self.plants[0].time

    @property
    def x(self) -> np.ndarray:
        """State (B, 4)."""
        return np.stack([p.x for p in self.plants])

    @property
    def qpos(self) -> np.ndarray:
        """Joint positions (B, nq)."""
        return np.stack([p.qpos for p in self.plants])

    def reset(self, x0: np.ndarray) -> None:
        """Reset sample b to x0[b]."""
        for p, x in zip(self.plants, x0, strict=True):
            p.reset(x)

    def set_torque(self, u: np.ndarray) -> None:
        """Hold u[b] [N·m] on sample b."""
        for p, ub in zip(self.plants, u, strict=True):
            p.set_torque(float(ub))

    def set_disturbance(self, d: np.ndarray) -> None:
        """Hold the eq. 9 disturbance d (4,) on every sample."""
        for p in self.plants:
            p.set_disturbance(d)

    def applied_torque(self) -> np.ndarray:
        """The torque each actuator applies now [N·m], (B,)."""
        return np.array([p.applied_torque() for p in self.plants])

    def step(self, n: int = 1) -> None:
        """Advance every sample n physics steps."""
        for p in self.plants:
            p.step(n)

    def warnings(self) -> int:
        """Total solver warnings of the samples."""
        return sum(p.warnings() for p in self.plants)


class MujocoBatch:
    """B MuJoCo plants stepped by ``mujoco.rollout`` (see the module docstring).

    Args:
        plants: One :class:`MujocoPlant` per sample (their models; same structure and step).
        nthread: Threads of the rollout pool; 0 or 1: the calling thread (a pool of one
            thread only adds the hand-over).
    """

    def __init__(self, plants: Sequence[MujocoPlant], nthread: int = 2) -> None:
        self.plants = list(plants)
        self.batch = len(self.plants)
        first = self.plants[0]
        if any(p.rig.actuator != "ideal" for p in self.plants):
            raise ValueError("MujocoBatch steps ideal actuators only (PlantStack the others)")
        self.models = [p.model for p in self.plants]
        if len({m.opt.timestep for m in self.models}) != 1:
            raise ValueError("the models of a batch must share one physics step")
        m = first.model
        self._pool = rollout.Rollout(nthread=nthread if nthread > 1 else 0)
        self._datas = [mujoco.MjData(m) for _ in range(max(nthread, 1))]
        self._nstate = mujoco.mj_stateSize(m, _STATE)
        self._state = np.zeros((self.batch, self._nstate))
        self._control = np.zeros((self.batch, m.nu + m.nv))
        self._qpos_cols = 1 + np.asarray(first._qpos)  # state = (time, qpos, qvel, ...)
        self._qvel_cols = 1 + m.nq + np.asarray(first._dof)
        self._nq = m.nq
        self._motor = first._motor
        self._dof_cols = m.nu + np.asarray(first._dof)
        self._mass = np.zeros((self.batch, 2, 2))
        self._out: np.ndarray | None = None

    @property
    def timestep(self) -> float:
        """Physics step [s]."""
        return float(self.models[0].opt.timestep)

    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return float(self._state[0, 0])

    def reset(self, x0: np.ndarray) -> None:
        """Reset sample b to x0[b] (validated by its plant), zero torque and disturbance."""
        full = np.zeros((self.models[0].nv,) * 2)
        dof = self.plants[0]._dof
        for b, (p, x) in enumerate(zip(self.plants, x0, strict=True)):
            p.reset(x)
            mujoco.mj_getState(p.model, p.data, self._state[b], _STATE)
            # M is constant (both hinges share one axis, models/README.md) up to rounding:
            # read at x0, where MujocoPlant reads it, so both round alike
            mujoco.mj_fullM(p.model, p.data, full)
            self._mass[b] = full[np.ix_(dof, dof)]
        self._control[:] = 0.0

    def set_torque(self, u: np.ndarray) -> None:
        """Hold u[b] [N·m] on sample b."""
        self._control[:, self._motor] = u

    def applied_torque(self) -> np.ndarray:
        """The torque applied now [N·m], (B,): the held torque (ideal actuators only)."""
        return self._control[:, self._motor].copy()

    def set_disturbance(self, d: np.ndarray) -> None:
        """d2, d4 of eq. 9 as joint forces M_b (d2 − d4, d4) on every sample (as MujocoPlant)."""
        d2, d4 = d[1], d[3]
        self._control[:, self._dof_cols] = (
            self._mass[:, :, 0] * (d2 - d4) + self._mass[:, :, 1] * d4
        )

    def step(self, n: int = 1) -> None:
        """Advance every sample n physics steps with the held torque and disturbance."""
        if self._out is None or self._out.shape[1] != n:
            self._out = np.empty((self.batch, n, self._nstate))
        control = np.ascontiguousarray(
            np.broadcast_to(self._control[:, None, :], (self.batch, n, self._control.shape[1]))
        )
        self._pool.rollout(
            self.models,
            self._datas,
            self._state,
            control,
            control_spec=_CONTROL,
            nstep=n,
            skip_checks=True,
            state=self._out,
        )
        self._state = self._out[:, -1].copy()

    @property
    def x(self) -> np.ndarray:
        """(x1, x2, x3, x4) = (θ+α, θ̇+α̇, α, α̇) of every sample, (B, 4) (eq. 8)."""
        qpos, qvel = self._state[:, self._qpos_cols], self._state[:, self._qvel_cols]
        return np.stack(
            [qpos[:, 0] + qpos[:, 1], qvel[:, 0] + qvel[:, 1], qpos[:, 1], qvel[:, 1]], axis=1
        )

    @property
    def qpos(self) -> np.ndarray:
        """Joint positions of every sample, (B, nq)."""
        return self._state[:, 1 : 1 + self._nq].copy()

    def warnings(self) -> int:
        """MuJoCo warnings raised in the pool's data (all samples together)."""
        return int(sum(w.number for d in self._datas for w in d.warning))
