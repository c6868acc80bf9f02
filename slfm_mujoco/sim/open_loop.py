"""Open loop: the same torque signal into each plant, from the same initial state.

The model-vs-physics comparison without a controller in the way: whatever differs between
the traces is the plants' doing. The torque u(t_k) is sampled at each control update
t_k = k·T_c and held for the period (zero-order hold, as in the closed loop), so MuJoCo and
the integer-order model (stepped exactly for a held torque) agree to round-off, the
fractional model differs by its order q, and the N-segment beam by its higher modes.

Each result is a :class:`~slfm_mujoco.sim.trace.Trace` like a closed-loop one (no controller
internals, ``y_d`` zero, ``k_c`` from the scenario), so figures and videos take it as is.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from slfm_mujoco.checks import check_positive
from slfm_mujoco.control.replay import ReplayController
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.plant.beam import BeamParams, BeamPlant
from slfm_mujoco.plant.mujoco_plant import MujocoPlant
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.reduced import exact_response
from slfm_mujoco.scenario.scenario import Scenario
from slfm_mujoco.sim.closed_loop import run_meta, run_one, scenario_disturbance
from slfm_mujoco.sim.plants import PLANTS, make_plant
from slfm_mujoco.sim.trace import Trace
from slfm_mujoco.sim.validate import multisine_torque, simulate_open_loop

OPEN_LOOP_PLANTS = ("mujoco", "integer", "fractional", "beam")
"""Default plants of :func:`open_loop_traces`, MuJoCo (the reference) first."""

CONTROLLER_NAME = "open-loop"
"""``meta["controller"]`` of an open-loop trace."""


def _with_duration(scenario: Scenario, duration: float | None) -> Scenario:
    """The scenario with ``simulation.t_end = duration`` (the fractional plant sizes by it)."""
    if duration is None:
        return scenario
    if not (np.isfinite(duration) and duration > 0):
        raise SlfmError(f"duration must be a positive number of seconds, got {duration!r}")
    sim = dataclasses.replace(scenario.simulation, t_end=float(duration))
    return dataclasses.replace(scenario, simulation=sim)


def open_loop_trace(
    scenario: Scenario, plant: str, u: np.ndarray, segments: int = 10, disturbance: bool = False
) -> Trace:
    """Drive one plant with the torques ``u`` [N·m], (n,), each held for a control period.

    Args:
        scenario: Plant parameters, q, x0, k_c(t) and the clocks (``simulation``).
        plant: A kind of :data:`~slfm_mujoco.sim.plants.PLANTS`.
        u: Torque of each control period; ``u[k]`` acts on [k·T_c, (k+1)·T_c).
        segments: Beam segments N (``beam`` only).
        disturbance: Also apply the scenario's d(t) (only if ``scenario.disturbance``).

    Returns:
        The trace, n samples at t_k = k·T_c: the state at t_k and the torque applied after it.
    """
    sim = scenario.simulation
    body = make_plant(plant, scenario, segments if plant == "beam" else None)
    u = np.asarray(u, dtype=float)
    apply_d = disturbance and scenario.disturbance
    n = int(u.size)
    rec = run_one(
        body,
        ReplayController(u),
        np.asarray(scenario.x0, dtype=float),
        n,
        sim.control_period,
        scenario_disturbance(scenario, n) if apply_d else None,
    )
    meta = run_meta(
        scenario,
        plant,
        body,
        segments,
        controller=CONTROLLER_NAME,
        form=None,
        q=scenario.plant_order(plant),
        status=rec.status,
        message=rec.message,
        steps=rec.steps,
        control_period=sim.control_period,
        disturbance=bool(apply_d),
    )
    return Trace(
        t=rec.t,
        x=rec.x,
        y_d=np.zeros(rec.steps),
        u=rec.u,
        kc=scenario.constraints.kc_series(rec.t),
        qpos=rec.qpos,
        internals={},
        meta=meta,
    )


def open_loop_traces(
    scenario: Scenario,
    plants: Sequence[str] = OPEN_LOOP_PLANTS,
    torque: Callable[[np.ndarray], np.ndarray] = multisine_torque,
    duration: float | None = None,
    segments: int = 10,
    disturbance: bool = False,
) -> dict[str, Trace]:
    """The same torque signal, held per control period, into each plant from ``scenario.x0``.

    Args:
        scenario: Plant parameters, the fractional order q, x0, k_c(t) and the clocks.
        plants: Plant kinds to drive, each once (``mujoco``, ``integer``, ``fractional``,
            ``beam``).
        torque: u(t) [N·m] for an array of times [s]; sampled at t_k = k·T_c.
        duration: Length [s] (default ``scenario.simulation.t_end``).
        segments: Beam segments N.
        disturbance: Add the scenario's d(t) as in the closed loop. Off by default: the
            MuJoCo plants apply only d2 and d4 (plants.py), which would mix a modelling
            choice into the comparison of the dynamics.

    Returns:
        Plant name → :class:`~slfm_mujoco.sim.trace.Trace`, in the order of ``plants``.
    """
    plants = tuple(plants)
    if not plants:
        raise SlfmError("open_loop_traces needs at least one plant")
    unknown = [p for p in plants if p not in PLANTS]
    if unknown:
        raise SlfmError(f"unknown plant {unknown[0]!r}; choose from {', '.join(PLANTS)}")
    if len(set(plants)) != len(plants):
        raise SlfmError(f"each plant may appear once, got {', '.join(plants)}")
    scenario = _with_duration(scenario, duration)
    sim = scenario.simulation
    t = np.arange(sim.n_control) * sim.control_period
    u = np.asarray(torque(t), dtype=float)
    if u.shape != t.shape or not np.all(np.isfinite(u)):
        raise SlfmError(
            f"torque(t) must return finite values of shape {t.shape}, got shape {u.shape}"
        )
    return {p: open_loop_trace(scenario, p, u, segments, disturbance) for p in plants}


__all__ = ["OPEN_LOOP_PLANTS", "open_loop_trace", "open_loop_traces"]


def open_loop_beam_vs_lumped(
    params: PlantParams | None = None,
    segments: int = 10,
    duration: float = 5.0,
    x0: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
    beam: BeamParams | None = None,
) -> dict:
    """The same torque into the beam, the lumped MuJoCo plant and the reduced model.

    The torque is :func:`slfm_mujoco.sim.validate.multisine_torque` held over each physics
    step of the beam's default step, which all three use; the two MuJoCo plants run through
    the one loop (:func:`~slfm_mujoco.sim.validate.simulate_open_loop`).

    Returns:
        A dict with ``timestep`` [s], ``duration`` [s], ``segments``, and for each pair
        ``beam_lumped``, ``beam_reduced``, ``lumped_reduced`` the max and RMS differences
        of the tip angle x1 [rad] (``max_x1``, ``rms_x1``) and of the deflection x3
        (``max_x3``, ``rms_x3``); ``tip_angle_peak`` is max |x1| of the beam [rad].
    """
    params = params if params is not None else PlantParams()
    duration = check_positive("duration", duration)
    beam_plant = BeamPlant(params, segments, beam=beam)
    dt = beam_plant.timestep
    n = int(round(duration / dt))
    u = multisine_torque(np.arange(n) * dt)
    x_0 = np.asarray(x0, dtype=float)
    runs = {
        "beam": simulate_open_loop(beam_plant, x_0, u),
        "lumped": simulate_open_loop(MujocoPlant(params, timestep=dt), x_0, u),
        "reduced": exact_response(params, x_0, u, dt),
    }
    out: dict = {
        "timestep": dt,
        "duration": n * dt,
        "segments": beam_plant.segments,
        "tip_angle_peak": float(np.abs(runs["beam"][0]).max()),
    }
    for first, second in (("beam", "lumped"), ("beam", "reduced"), ("lumped", "reduced")):
        diff = runs[first] - runs[second]
        out[f"{first}_{second}"] = {
            "max_x1": float(np.abs(diff[0]).max()),
            "rms_x1": float(np.sqrt(np.mean(diff[0] ** 2))),
            "max_x3": float(np.abs(diff[2]).max()),
            "rms_x3": float(np.sqrt(np.mean(diff[2] ** 2))),
        }
    return out
