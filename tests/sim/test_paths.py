"""The two drivers of the one rig sequence agree: compiled runs against the Python path.

A built-in controller's run is one compiled call (``engine.run_compiled``); a Python
controller's is ``run_loop``: ``update`` in Python, then the same compiled
``engine.period`` per update. Every built-in scenario x plant x controller that the engine
runs is run both ways, the Python way behind ``Sequential`` (what a plug-in controller
gets: its Python ``update`` on the kernel, its own Python steppers), and every record array,
the status and the stop message must agree to 1e-12 (relative to the array's largest
magnitude, at least 1). The default run takes a diagonal of the grid (each scenario with
each controller, on one plant in turn); ``-m slow`` runs all of it.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from slfm_mujoco.control import controllers
from slfm_mujoco.control.base import Sequential
from slfm_mujoco.control.kernel import KernelController
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.scenario.scenario import builtin_scenarios, load_scenario
from slfm_mujoco.sim import engine
from slfm_mujoco.sim.closed_loop import (
    make_controller,
    run_compiled_samples,
    run_loop,
    scenario_disturbance,
)
from slfm_mujoco.sim.plants import make_plant

TOL = 1e-12
T_END = 0.05
SEGMENTS = 3
SCENARIOS = builtin_scenarios()
PLANTS = ("mujoco", "integer", "fractional", "beam")
COMPILED = [
    name
    for name, cls in controllers().items()
    if issubclass(cls, KernelController) and cls.compiled()
]
"""The registered controllers with a compiled kernel (``kernel_code``)."""
GRID = [(s, p, c) for s in SCENARIOS for p in PLANTS for c in COMPILED]
DIAGONAL = [
    (s, PLANTS[(i + j) % len(PLANTS)], c)
    for i, s in enumerate(SCENARIOS)
    for j, c in enumerate(COMPILED)
]
CASES = [
    pytest.param(*case, marks=() if case in DIAGONAL else pytest.mark.slow, id="|".join(case))
    for case in GRID
]


def _build(scenario, plant: str, controller: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the beam's step below the scenario's dt
        body = make_plant(plant, scenario, SEGMENTS if plant == "beam" else None)
    return body, make_controller(controller, scenario, plant)


def _close(got: np.ndarray, want: np.ndarray) -> bool:
    scale = max(1.0, float(np.max(np.abs(want)))) if want.size else 1.0
    return got.shape == want.shape and bool(np.all(np.abs(got - want) <= TOL * scale))


@pytest.mark.parametrize("name, plant, controller", CASES)
def test_compiled_and_python_paths_agree(name, plant, controller):
    s = load_scenario(name, {"simulation.t_end": T_END})
    sim = s.simulation
    try:
        body, ctrl = _build(s, plant, controller)
    except SlfmError as exc:
        pytest.skip(f"not a run of this scenario: {exc}")
    if not engine.supported(body, ctrl):
        pytest.skip("the engine does not run this controller whole")
    x0, n, d = np.array([s.x0]), sim.n_control, scenario_disturbance(s, sim.n_control)
    compiled = run_compiled_samples([body], [ctrl], x0, n, sim.control_period, d, s.rig)
    body, ctrl = _build(s, plant, controller)
    python = run_loop([body], Sequential([ctrl]), x0, n, sim.control_period, d, rig=s.rig)
    assert python.status == compiled.status
    assert python.message == compiled.message
    np.testing.assert_array_equal(python.steps, compiled.steps)
    k = int(compiled.steps[0])
    arrays = {
        "x": (python.x, compiled.x),
        "u": (python.u, compiled.u),
        "qpos": (python.qpos, compiled.qpos),
        **{f"rig/{key}": (python.rig[key], v) for key, v in compiled.rig.items()},
        **{f"ctrl/{key}": (python.internals[key], v) for key, v in compiled.internals.items()},
    }
    assert python.internals.keys() == compiled.internals.keys()
    bad = [key for key, (got, want) in arrays.items() if not _close(got[..., :k], want[..., :k])]
    assert not bad, f"differ: {bad}"
    assert _close(python.x_end, compiled.x_end)


@pytest.mark.parametrize("plant", PLANTS)
def test_the_engine_steps_each_plant_as_its_own_step_does(plant):
    # The compiled loop steps a plant through its engine_arrays(); the plant's own Python
    # methods (set_torque, set_disturbance, step: HubFriction, mj_mulM, CaputoStepper) are
    # the reference. Hub friction with breakaway (none of the built-in scenarios has it on
    # the beam) and the disturbance act; the hub starts at rest and sticks until the torque
    # breaks it away.
    friction = {} if plant == "fractional" else {"plant.friction": 0.05, "plant.breakaway": 0.25}
    s = load_scenario("table1", {"simulation.t_end": 0.1, "initial.x0": [0.0] * 4, **friction})
    sim = s.simulation
    n, d = sim.n_control, 0.5 * np.ones((4, sim.n_control))
    body, ref = (_build(s, plant, "smc")[0] for _ in range(2))
    loop = engine.Loop(body, s.x0, s.rig, sim.control_period, n, d)
    ref.reset(np.asarray(s.x0, dtype=float))
    substeps = int(round(sim.control_period / ref.timestep))
    u = 0.3 * np.sin(40.0 * sim.control_period * np.arange(n))
    for k in range(n):
        assert loop.period(k, u[k], np.zeros(0)) == engine.OK
        ref.set_torque(u[k])
        ref.applied_torque()  # as the loop: M of this state for the beam's disturbance
        ref.set_disturbance(d[:, k])
        ref.step(substeps)
        assert _close(body.x, ref.x), k
    assert _close(body.qpos, ref.qpos)
    assert body.time == pytest.approx(ref.time, rel=1e-12)
