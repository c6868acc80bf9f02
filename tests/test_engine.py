"""The engine: the [model] table, the one loop (replay controller), batched runs."""

from __future__ import annotations

import numpy as np
import pytest

from slfm_mujoco.control.replay import ReplayController
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.sim.closed_loop import make_controller, simulate
from slfm_mujoco.sim.open_loop import open_loop_trace
from slfm_mujoco.sim.plants import make_plant
from slfm_mujoco.sim.scenario import load_scenario

NOMINAL = PlantParams()


def test_plant_override_changes_the_physics_only():
    s = load_scenario("table1-tuned", {"plant.k_s": 5.0})
    assert s.plant.k_s == 5.0
    assert s.model == NOMINAL
    assert s.task().plant == NOMINAL
    assert make_plant("mujoco", s).params.k_s == 5.0
    ctrl = make_controller("proposed", s)
    assert ctrl.b[1] == pytest.approx(-NOMINAL.k_s / NOMINAL.j_l)


def test_model_override_changes_the_controller_only():
    s = load_scenario("table1-tuned", {"model.k_s": 5.0, "model.j_l": 0.05})
    assert s.plant == NOMINAL
    assert (s.model.k_s, s.model.j_l) == (5.0, 0.05)
    ctrl = make_controller("proposed", s)
    assert ctrl.b[1] == pytest.approx(-5.0 / 0.05)
    assert make_plant("mujoco", s).params == NOMINAL


def test_model_table_in_a_file_changes_single_entries(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('extends = "table1-tuned"\n[plant]\nk_s = 6.0\n[model]\nj_eq = 0.02\n')
    s = load_scenario(path)
    # [model] starts from the file's own [plant] (k_s = 6), then its own entries.
    assert (s.plant.k_s, s.plant.j_eq) == (6.0, NOMINAL.j_eq)
    assert (s.model.k_s, s.model.j_eq) == (6.0, 0.02)


def test_model_rejects_plant_only_and_unknown_keys():
    with pytest.raises(SlfmError, match="model.q"):
        load_scenario("table1-tuned", {"model.q": 0.8})
    with pytest.raises(SlfmError, match="k_z"):
        load_scenario("table1-tuned", {"model.k_z": 1.0})


SHORT = {"simulation.t_end": 0.5}


@pytest.mark.parametrize("plant", ["mujoco", "fractional"])
def test_replaying_the_closed_loop_torque_reproduces_its_states(plant):
    # One loop: open loop is the closed loop with a controller that replays a signal, so
    # feeding back the torques of a closed-loop run gives the same states bit for bit.
    s = load_scenario("table1-tuned", SHORT)
    closed = simulate(s, plant, "proposed")
    opened = open_loop_trace(s, plant, closed.trace.u, disturbance=True)
    assert opened.meta["status"] == "ok"
    np.testing.assert_array_equal(opened.x, closed.trace.x)
    np.testing.assert_array_equal(opened.qpos, closed.trace.qpos)


def test_replay_controller_rejects_a_bad_signal():
    with pytest.raises(SlfmError, match="finite 1-D"):
        ReplayController(np.array([0.0, np.nan]))
