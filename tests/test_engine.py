"""The engine: the [model] table, the one loop (replay controller), batched runs."""

from __future__ import annotations

import pytest

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.sim.closed_loop import make_controller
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
