"""The engine: the [model] table, the one loop (replay controller), batched runs."""

from __future__ import annotations

import numpy as np
import pytest

from slfm_mujoco.control.replay import ReplayController
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import make_controller, simulate, simulate_batch
from slfm_mujoco.sim.open_loop import open_loop_trace
from slfm_mujoco.sim.plants import make_plant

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


# Five parameter sets: physics, the controllers' model, gains and the initial state differ.
FIVE = [
    {
        "plant.k_s": 7.7886 * (1 + 0.1 * i),
        "plant.j_l": 0.0312 * (1 - 0.05 * i),
        "model.b_eq": 0.6153 * (1 + 0.03 * i),
        "dsc.c": [15.0, 60.0, 60.0, 60.0 + 5 * i],
        "proposed.c": [15.0 + i, 60.0, 60.0, 60.0],
        "smc.pole": 20.0 + i,
        "initial.x0": [0.2, 0.1, 0.15 - 0.01 * i, 0.05],
    }
    for i in range(5)
]
TRACE_ARRAYS = ("t", "x", "y_d", "u", "kc", "qpos")


@pytest.mark.parametrize(
    "scenario, controller, plant",
    [
        ("table1-tuned", "proposed", "mujoco"),
        ("table1-tuned", "dsc", "mujoco"),
        ("table1-tuned", "smc", "mujoco"),
        ("table1-tuned", "lqr", "mujoco"),
        ("table1-fo", "proposed", "mujoco"),
        ("table1-rig", "dsc", "mujoco"),
        ("table1-tuned", "proposed", "integer"),
        ("table1-tuned", "proposed", "fractional"),
    ],
)
def test_a_batch_of_five_equals_five_single_runs(scenario, controller, plant):
    # The batch steps MuJoCo with mujoco.rollout over five models, a single run with
    # mj_step on one: each sample must follow its own trajectory, untouched by the others.
    # table1-fo mixes orders 1, 0.9 and 0.8 (three Caputo memories); the fractional plant
    # has its own memory per sample. table1-rig (torque limit, encoder, noisy gauge, filter,
    # delay) runs sample by sample with one sensor set, and noise stream, per sample.
    scenarios = [load_scenario(scenario, {**SHORT, **o}) for o in FIVE]
    batch = simulate_batch(scenarios, plant, controller, nthread=2)
    for scenario, got in zip(scenarios, batch, strict=True):
        alone = simulate(scenario, plant, controller)
        assert got.metrics["status"] == alone.metrics["status"]
        assert got.metrics["message"] == alone.metrics["message"]
        for name in TRACE_ARRAYS:
            np.testing.assert_allclose(
                getattr(got.trace, name),
                getattr(alone.trace, name),
                rtol=0,
                atol=1e-12,
                err_msg=name,
            )
        assert got.trace.internals.keys() == alone.trace.internals.keys()
        for name, value in alone.trace.internals.items():
            np.testing.assert_allclose(
                got.trace.internals[name], value, rtol=0, atol=1e-12, err_msg=name
            )
    # the samples really differ (the proposed design breaches a barrier on the last one)
    assert np.ptp([r.metrics["rmse"] for r in batch[:4]]) > 1e-5
    assert sum(r.metrics["status"] == "ok" for r in batch) >= 4


def test_a_diverging_sample_stops_alone():
    # dsc c4 = 1e5 at a 0.5 ms period: c4 h = 50, the discrete loop is unstable.
    changes = [{}, {"dsc.c": [15.0, 60.0, 60.0, 1e5]}, {"plant.k_s": 7.0}]
    scenarios = [load_scenario("table1-tuned", {**SHORT, **c}) for c in changes]
    batch = simulate_batch(scenarios, "mujoco", "dsc")
    bad = batch[1]
    assert bad.metrics["status"] == "diverged"
    assert "|u| exceeded" in bad.metrics["message"] and "t = " in bad.metrics["message"]
    assert 0 < len(bad.trace) < 10 and np.all(np.isfinite(bad.trace.x))
    assert bad.metrics["t_end"] == bad.trace.t[-1]
    for i in (0, 2):
        assert batch[i].metrics["status"] == "ok"
        assert len(batch[i].trace) == scenarios[i].simulation.n_control
        alone = simulate(scenarios[i], "mujoco", "dsc")
        np.testing.assert_allclose(batch[i].trace.x, alone.trace.x, rtol=0, atol=1e-12)


def test_scenarios_that_cannot_share_a_batch_are_refused():
    a = load_scenario("table1-tuned", SHORT)
    b = load_scenario("table1-tuned", {**SHORT, "simulation.control_period": 1e-3})
    with pytest.raises(SlfmError, match="one batch"):
        simulate_batch([a, b], "mujoco", "proposed")
