"""The compiled engine: one implementation, the same under NUMBA_DISABLE_JIT, clear failures."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from slfm_mujoco.sim.closed_loop import simulate, simulate_batch
from slfm_mujoco.sim.scenario import load_scenario

RUN = """
import json, sys
import numpy as np
from slfm_mujoco.sim.closed_loop import simulate
from slfm_mujoco.sim.scenario import load_scenario
out = {}
for name, plant, ctrl, sig in (("table1-rig", "mujoco", "proposed", "z"),
                               ("quanser-rig", "mujoco", "proposed", "z"),
                               ("table1-fo", "fractional", "proposed", "z"),
                               ("table1-beam-rig", "beam", "smc", "s")):
    s = load_scenario(name, {"simulation.t_end": 0.02})
    tr = simulate(s, plant, ctrl, 3 if plant == "beam" else None).trace
    out[name] = {"x": tr.x.tolist(), "u": tr.u.tolist(),
                 "x_measured": tr.rig["x_measured"].tolist(), sig: tr.internals[sig].tolist()}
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
    # rig (noise, observer, DC motor, delay), the fractional plant's PECE steps and the
    # beam's kinematics, disturbance (mj_mulM) and hub friction (mj_solveM) included.
    compiled, python = _run({}), _run({"NUMBA_DISABLE_JIT": "1"})
    for name, arrays in compiled.items():
        for key, value in arrays.items():
            a, b = np.asarray(value), np.asarray(python[name][key])
            assert a.shape == b.shape
            assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b)), (name, key)


def test_a_sample_in_a_threaded_batch_is_its_single_run():
    scenarios = [
        load_scenario("table1-rig", {"simulation.t_end": 0.05, "plant.k_s": k})
        for k in (7.0, 7.8, 8.5)
    ]
    batch = simulate_batch(scenarios, "mujoco", "proposed", nthread=2)
    for s, r in zip(scenarios, batch, strict=True):
        alone = simulate(s, "mujoco", "proposed").trace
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


@pytest.mark.parametrize("controller", ["proposed", "dsc", "smc", "lqr"])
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
