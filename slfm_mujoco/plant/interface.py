"""The plant interface every plant of the closed loop offers (dm_control's ``Physics`` habit).

:class:`Plant` declares what ``sim.closed_loop`` and ``sim.engine`` call; the MuJoCo plant,
the reduced models and the beam implement it, and so must a plug-in plant
(``register_plant``). ``tests/sim/test_compiled.py`` checks every registered kind against it.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

INTEGER, FRACTIONAL, MUJOCO, BEAM = range(4)
"""Plant kinds of :class:`PlantArrays`: the compiled loop's branch for each."""


class PlantArrays(NamedTuple):
    """A plant as the compiled loop (:mod:`slfm_mujoco.sim.engine`) steps it: live arrays.

    Every array is the plant's own (a view, not a copy), so a step of the loop is a step
    of the plant. Fields a kind does not use hold a 1-element placeholder.
    """

    kind: int
    """:data:`INTEGER`, :data:`FRACTIONAL`, :data:`MUJOCO` or :data:`BEAM`."""
    dt: float
    """Physics step h [s]."""
    friction: bool
    """The hub's friction or bias torque is on (``plant/friction.py``)."""
    fric: np.ndarray
    """(F_c, F_s, (M⁻¹)_hub,hub, τ_b) [N·m, N·m, 1/(kg·m²), N·m]; (M⁻¹)_hub,hub = 0: the
    beam's, solved at each rest (its inertia changes with the shape)."""
    addr: np.ndarray
    """(2,) int64: the ``MjModel`` and ``MjData`` addresses."""
    ids: np.ndarray
    """(6,) int64: hub qpos, link qpos, hub dof, link dof, motor, torque sensor addresses."""
    seg: np.ndarray
    """(2, N) int64: the beam's hinge qpos and dof addresses."""
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    qfrc: np.ndarray
    """``qfrc_applied``."""
    sensor: np.ndarray
    qacc: np.ndarray
    mass: np.ndarray
    """(2, 2): M of (hub, link) of the lumped plant (constant: one axis)."""
    root: float
    """ℓ/2 [m], the beam's rigid root piece."""
    arms: np.ndarray
    """(N,) [m]: the beam's piece lengths after each hinge."""
    shape: np.ndarray
    """(N,): the beam's unit static shape (its disturbance's hinge accelerations)."""
    work: np.ndarray
    """(3, nv): the beam's scratch (acceleration, force, unit vector)."""
    x: np.ndarray
    """(4,) the reduced plant's state (paper coordinates), stepped in place."""
    mat: np.ndarray
    """(14, 5): c0 (row 0, col 4), B (row 1), Φ or A (rows 2-5), Γ (rows 6-9), A (10-13)."""
    mem_dims: np.ndarray
    mem_weights: np.ndarray
    mem_fold: np.ndarray
    mem_state: np.ndarray
    """The fractional plant's Caputo memory (:mod:`slfm_mujoco.fractional.memory`)."""


def mjdata_arrays(model, data) -> dict[str, np.ndarray]:
    """The :class:`PlantArrays` fields of a MuJoCo plant's model and data (live views)."""
    return {
        "addr": np.array([model._address, data._address], dtype=np.int64),
        "qpos": data.qpos,
        "qvel": data.qvel,
        "ctrl": data.ctrl,
        "qfrc": data.qfrc_applied,
        "sensor": data.sensordata,
        "qacc": data.qacc,
    }


def placeholder_arrays(kind: int, dt: float, friction: bool, fric: np.ndarray, **live):
    """A :class:`PlantArrays` of ``kind`` with ``live`` arrays, placeholders elsewhere."""
    one, ione = np.zeros(1), np.zeros(1, np.int64)
    base = {
        "addr": ione,
        "ids": np.zeros(6, np.int64),
        "seg": np.zeros((2, 1), np.int64),
        "qpos": one,
        "qvel": one,
        "ctrl": one,
        "qfrc": one,
        "sensor": one,
        "qacc": one,
        "mass": np.zeros((2, 2)),
        "root": 0.0,
        "arms": one,
        "shape": one,
        "work": np.zeros((3, 1)),
        "x": np.zeros(4),
        "mat": np.zeros((14, 5)),
        "mem_dims": np.zeros(6, np.int64),
        "mem_weights": np.zeros((1, 1)),
        "mem_fold": np.zeros((1, 1)),
        "mem_state": np.zeros((1, 1)),
    }
    return PlantArrays(kind=kind, dt=dt, friction=friction, fric=fric, **{**base, **live})


@runtime_checkable
class Plant(Protocol):
    """One plant: reset, hold an actuator input, step, and read the state."""

    @property
    def timestep(self) -> float:
        """Physics step [s]."""

    @property
    def time(self) -> float:
        """Simulation time [s]."""

    @property
    def x(self) -> np.ndarray:
        """True state in paper coordinates (x1, x2, x3, x4) [rad, rad/s], a copy (eq. 8)."""

    @property
    def qpos(self) -> np.ndarray:
        """Joint positions for replaying the motion (MuJoCo's qpos, or (θ, α))."""

    def reset(self, x0: np.ndarray) -> None:
        """Back to the paper-coordinate state x0 at t = 0, no input, no disturbance."""

    def set_torque(self, u: float) -> None:
        """Hold the actuator input u: a torque [N·m] (a voltage [V] for a DC motor)."""

    def applied_torque(self) -> float:
        """The torque the actuator applies now [N·m] (after limits and back-EMF)."""

    def set_disturbance(self, d: np.ndarray) -> None:
        """Hold the disturbance d = (d1, d2, d3, d4) of eq. 9."""

    def step(self, n: int = 1) -> None:
        """Advance n physics steps with the held input and disturbance."""

    def warnings(self) -> int:
        """Solver warnings raised so far."""

    def engine_arrays(self) -> PlantArrays:
        """The live arrays the compiled loop steps (call after :meth:`reset`)."""

    def engine_sync(self, steps: int) -> None:
        """Count ``steps`` physics steps the compiled loop made on :meth:`engine_arrays`."""
