"""The rig wrapped around a batch plant: what a controller sees and drives, per control period.

:class:`RigPlant` is the one object between a controller and the physics, used by the
Python loop (:func:`slfm_mujoco.sim.closed_loop.run_loop`) and by the Gymnasium environment
(:mod:`slfm_mujoco.interop.gym_env`), so that both run the rig's sequence in the same
order. One control period T_c = m T_s is :meth:`RigPlant.actuate` then
:meth:`RigPlant.advance`:

1. the actuator input asks for the torque u at the measured hub rate θ̇_m = x2 − x4
   (``RigParams.control``; u itself for an excitation signal, which gives the actuator's
   input), the delay line carries it with the torque it asks for, and the input leaving
   the line is set: the applied torque is read back;
2. each of the m samples: the input leaving the delay line is set (the period's command,
   delayed), the plant steps T_s, and the sensors sample the true joint state.

The caller's monitor may stop samples between the two (their torque is then zero for the
rest of the period), which is why they are two calls. The compiled engine
(:mod:`slfm_mujoco.sim.engine`) runs the same sequence inside its loop.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from slfm_mujoco.plant.coordinates import joint_to_paper, paper_to_joint
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.rig import RigParams
from slfm_mujoco.plant.sensors import Delay, Sensors


class RigPlant:
    """A batch plant (:mod:`slfm_mujoco.plant.batch`) behind the rig's sensors, delay and actuator.

    Args:
        body: The batch plant (B samples).
        rig: Sensors, delay and actuator input, the same for every sample.
        control_period: T_c [s], an integer multiple of the rig's sample period T_s, itself
            an integer multiple of ``body.timestep``.
        models: The observer's model of each sample (the controllers' own), or None.
        actuator_input: The controller gives the actuator's input itself (an excitation
            signal): it is not converted from a torque.
    """

    def __init__(self, body, rig: RigParams, control_period: float,
                 models: Sequence[PlantParams | None] | None = None,
                 actuator_input: bool = False) -> None:
        self.body, self.rig = body, rig
        self.sample_period = rig.sample_period(body.timestep, control_period)
        self.samples = int(round(control_period / self.sample_period))
        self.substeps = int(round(self.sample_period / body.timestep))
        self._models = list(models) if models is not None else [None] * body.batch
        self._to_input = (lambda u, rate: u) if actuator_input else rig.control
        self._sensors: list[Sensors] = []
        self._delay = Delay(rig.delay, np.zeros((2, body.batch)))
        self._rate = np.zeros(body.batch)

    @property
    def x(self) -> np.ndarray:
        """The plant's true state (B, 4), paper coordinates."""
        return self.body.x

    def reset(self, x0: np.ndarray, seed: int | None = None) -> np.ndarray:
        """The plant at x0 (B, 4), the sensors and the delay line at rest; the readings (B, 4).

        ``seed`` replaces ``rig.seed`` (the gauge noise's stream) for this episode.
        """
        rig = self.rig if seed is None else dataclasses.replace(self.rig, seed=seed)
        self.body.reset(x0)
        self._delay.reset(np.zeros((2, self.body.batch)))
        if self.rig.exact_sensors:
            return self.body.x
        self._sensors = [Sensors(rig, self.sample_period, m) for m in self._models]
        return np.stack([joint_to_paper(s.reset(paper_to_joint(xb)))
                         for s, xb in zip(self._sensors, self.body.x, strict=True)])

    def actuate(self, u: np.ndarray, x_m: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                               np.ndarray]:
        """Step 1 for the torques u (B,) [N·m] on the readings x_m (B, 4).

        Returns the actuator input set now (the delay line's output), the torque it asks
        for, and the torque the plant applies [N·m], each (B,).
        """
        self._rate = x_m[:, 1] - x_m[:, 3]
        command, u_asked = self._delay.push(np.stack((self._to_input(u, self._rate), u)))
        self.body.set_torque(command)
        return command, u_asked, self.body.applied_torque()

    def advance(self, u: np.ndarray, command: np.ndarray,
                disturbance: np.ndarray | None = None) -> np.ndarray:
        """Step 2: the period's m samples for the torques u (B,); the new readings (B, 4).

        ``command`` is the input :meth:`actuate` set; ``disturbance`` d(t_k) (4,) of eq. 9
        acts over the period.
        """
        body, exact = self.body, self.rig.exact_sensors
        if disturbance is not None:
            body.set_disturbance(disturbance)
        held, x_m = command, None
        for j in range(self.samples):
            if j:  # later samples of this period: the command of this update, delayed
                held = self._delay.push(np.stack((self._to_input(u, self._rate), u)))[0]
                body.set_torque(held)
            body.step(self.substeps)
            if not exact:
                x_m = np.stack([joint_to_paper(s.sample(paper_to_joint(xb), c))
                                for s, xb, c in zip(self._sensors, body.x, held, strict=True)])
        return body.x if exact else x_m
