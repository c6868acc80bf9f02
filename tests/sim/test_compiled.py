"""The compiled engine: one implementation, the same under NUMBA_DISABLE_JIT, clear failures."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import simulate, simulate_batch

RUN = """
import json, sys
import numpy as np
from slfm_mujoco.sim.closed_loop import simulate
from slfm_mujoco.scenario.scenario import load_scenario
out = {}
for name, plant, ctrl in (("table1-rig", "mujoco", "proposed"),
                          ("quanser-rig", "mujoco", "proposed"),
                          ("table1-fo", "fractional", "proposed"),
                          ("table1-beam-rig", "mujoco", "proposed_y"),
                          ("table1-beam-rig", "mujoco", "dsc_y"),
                          ("table1-beam-rig", "mujoco", "smc_y"),
                          ("table1-beam-rig", "beam", "smc"),
                          ("table1-beam-rig", "beam", "proposed_y")):
    s = load_scenario(name, {"simulation.t_end": 0.02})
    tr = simulate(s, plant, ctrl, 3 if plant == "beam" else None).trace
    out[f"{name}|{plant}|{ctrl}"] = {"x": tr.x.tolist(), "u": tr.u.tolist(),
                             "x_measured": tr.rig["x_measured"].tolist(),
                             **{k: v.tolist() for k, v in tr.internals.items()}}
json.dump(out, sys.stdout)
"""


def _run(env_extra: dict) -> dict:
    env = {**os.environ, **env_extra}
    done = subprocess.run(
        [sys.executable, "-c", RUN],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )
    return json.loads(done.stdout)


def test_numba_disabled_runs_the_same_code_to_1e12():
    # NUMBA_DISABLE_JIT=1 runs the kernels as Python: the debugging path is the same code,
    # rig (noise, observer, DC motor, delay), the fractional plant's PECE steps, the designs
    # on the beam's y (their kernels, every signal) and the beam's kinematics, disturbance
    # (mj_mulM) and hub friction (mj_solveM) included.
    compiled, python = _run({}), _run({"NUMBA_DISABLE_JIT": "1"})
    for name, arrays in compiled.items():
        for key, value in arrays.items():
            a, b = np.asarray(value), np.asarray(python[name][key])
            assert a.shape == b.shape
            assert np.max(np.abs(a - b)) <= 1e-12 * max(np.max(np.abs(b)), 1e-300), (name, key)


@pytest.mark.parametrize("controller", ["proposed", "rl"])
def test_a_sample_in_a_threaded_batch_is_its_single_run(controller):
    scenarios = [
        load_scenario("table1-rig", {"simulation.t_end": 0.05, "plant.k_s": k})
        for k in (7.0, 7.8, 8.5)
    ]
    batch = simulate_batch(scenarios, "mujoco", controller, nthread=2)
    for s, r in zip(scenarios, batch, strict=True):
        alone = simulate(s, "mujoco", controller).trace
        np.testing.assert_array_equal(r.trace.x, alone.x)
        np.testing.assert_array_equal(r.trace.u, alone.u)
        np.testing.assert_array_equal(r.trace.rig["x_measured"], alone.rig["x_measured"])


def test_a_broken_numba_is_one_line_naming_the_fix():
    code = (
        "import sys; sys.modules['numba'] = None\n"
        "from slfm_mujoco.cli import main\n"
        "sys.exit(main(['simulate', '--scenario', 'table1', '--set', "
        "'simulation.t_end=0.01']))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and "numba" in lines[0] and "pip install" in lines[0], lines
    assert "Traceback" not in done.stderr


@pytest.mark.parametrize("controller", ["proposed", "dsc", "smc", "lqr", "rl"])
def test_plug_in_path_and_compiled_path_agree(controller):
    # The Python loop (what a plug-in controller runs through) and the compiled loop are
    # two drivers of the same kernels: a built-in controller wrapped so that the compiled
    # engine does not take it runs the same trajectory.
    from slfm_mujoco.control.base import Sequential
    from slfm_mujoco.sim.closed_loop import make_controller, run_loop, scenario_disturbance
    from slfm_mujoco.sim.plants import make_plant

    s = load_scenario("table1-rig", {"simulation.t_end": 0.05})
    sim = s.simulation
    ctrl = make_controller(controller, s)
    rec = run_loop(
        [make_plant("mujoco", s)],
        Sequential([ctrl]),
        np.array([s.x0]),
        sim.n_control,
        sim.control_period,
        scenario_disturbance(s, sim.n_control),
        rig=s.rig,
    )
    compiled = simulate(s, "mujoco", controller).trace
    np.testing.assert_allclose(rec.x[0], compiled.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.u[0], compiled.u, rtol=0, atol=1e-9 * np.abs(compiled.u).max())


@pytest.mark.parametrize("kind", ["mujoco", "integer", "fractional", "beam"])
def test_every_plant_kind_offers_the_plant_interface(kind):
    from slfm_mujoco.plant.interface import Plant
    from slfm_mujoco.sim.plants import make_plant

    s = load_scenario("table1-tuned", {"simulation.t_end": 0.01})
    assert isinstance(make_plant(kind, s, 5 if kind == "beam" else None), Plant)


REDEFINED = ("proposed_y", "dsc_y", "smc_y", "lqr_y")


@pytest.mark.parametrize(
    ("scenario", "plant"),
    [("table1-beam-rig", "mujoco"), ("table1-beam", "integer"), ("table1-beam", "fractional")],
)  # the reduced plants have no link damping (B_l = 0)
@pytest.mark.parametrize("controller", REDEFINED)
def test_redefined_output_designs_run_compiled_as_the_python_loop(controller, scenario, plant):
    # The designs on y = θ + λ x3 (BEAM.md §11-12) have compiled kernels: the compiled
    # engine takes them, and gives the Python loop's record on every array to 1e-12.
    from slfm_mujoco.control.base import Sequential
    from slfm_mujoco.sim import engine
    from slfm_mujoco.sim.closed_loop import (
        make_controller,
        run_compiled_samples,
        run_loop,
        scenario_disturbance,
    )
    from slfm_mujoco.sim.plants import make_plant

    over = {"simulation.t_end": 0.2, **({} if plant == "mujoco" else {"rig.link_damping": 0.0})}
    s = load_scenario(scenario, over)
    sim = s.simulation
    args = (np.array([s.x0]), sim.n_control, sim.control_period)
    dist = scenario_disturbance(s, sim.n_control)
    body, ctrl = make_plant(plant, s), make_controller(controller, s, plant)
    assert engine.supported(body, ctrl)
    compiled = run_compiled_samples([body], [ctrl], *args, dist, s.rig)
    body, ctrl = make_plant(plant, s), make_controller(controller, s, plant)
    python = run_loop([body], Sequential([ctrl]), *args, dist, rig=s.rig)
    assert compiled.status == python.status and compiled.message == python.message
    np.testing.assert_array_equal(compiled.steps, python.steps)
    pairs = {
        "x": (compiled.x, python.x),
        "u": (compiled.u, python.u),
        "x_end": (compiled.x_end, python.x_end),
        **{f"rig.{k}": (v, python.rig[k]) for k, v in compiled.rig.items()},
        **{f"internals.{k}": (v, python.internals[k]) for k, v in compiled.internals.items()},
    }
    assert set(compiled.internals) == set(python.internals) and compiled.internals
    assert set(compiled.rig) == set(python.rig)
    for name, (a, b) in pairs.items():
        assert a.shape == b.shape, name
        scale = max(np.max(np.abs(b)), 1.0)
        assert np.max(np.abs(a - b)) <= 1e-12 * scale, name
