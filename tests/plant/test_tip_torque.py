"""A torque on the link at its tip (``[disturbance] tip_torque``): on MuJoCo it is the
generalized force of a torque on the link's body (MuJoCo's own Jacobian, xfrc_applied), it
acts only while its step or pulse is on, and a batch of plants with different J_l gives
each sample its own run."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.plant.reduced import Disturbance
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import simulate, simulate_batch
from slfm_mujoco.sim.plants import make_plant

TIP = {
    "plant.disturbance": True,
    "disturbance.amplitudes": [0.0, 0.0, 0.0, 0.0],
    "disturbance.tip_torque": 0.4,
    "disturbance.tip_start": 0.0,
}


def test_the_tip_torque_is_a_torque_on_the_link_body():
    scenario = load_scenario("table1", TIP)
    x0 = np.array([0.1, 0.0, 0.02, 0.0])
    mine, theirs = make_plant("mujoco", scenario), make_plant("mujoco", scenario)
    for p in (mine, theirs):
        p.reset(x0)
        p.set_torque(0.0)
    mine.set_disturbance(scenario.d(0.0))
    link = mujoco.mj_name2id(theirs.model, mujoco.mjtObj.mjOBJ_BODY, "link")
    theirs.data.xfrc_applied[link, 5] = 0.4  # about z, the hinges' axis (models/slfm.xml)
    mine.step(4000)
    theirs.step(4000)
    assert abs(mine.x[2] - x0[2]) > 1e-3  # it moved the link
    np.testing.assert_allclose(mine.x, theirs.x, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("shape", ["step", "pulse"])
def test_the_tip_torque_acts_only_while_it_is_on(shape):
    on = {**TIP, "disturbance.tip_start": 0.3, "disturbance.tip_shape": shape}
    on |= {"disturbance.tip_duration": 0.05, "simulation.t_end": 0.6}
    base = {**on, "disturbance.tip_torque": 0.0}
    a = simulate(load_scenario("table1-tuned", on), "mujoco", "lqr").trace
    b = simulate(load_scenario("table1-tuned", base), "mujoco", "lqr").trace
    before = a.t < 0.3
    np.testing.assert_array_equal(a.x[:, before], b.x[:, before])
    assert np.max(np.abs(a.x[2, ~before] - b.x[2, ~before])) > 1e-4
    d = Disturbance(tip_torque=2.0, tip_shape=shape, tip_start=1.0, tip_duration=0.5)
    tau = d.tip(np.array([0.99, 1.0, 1.49, 1.5, 3.0]))
    want = [0, 2, 2, 0, 0] if shape == "pulse" else [0, 2, 2, 2, 2]
    np.testing.assert_array_equal(tau, want)


def test_a_batch_of_plants_with_different_inertia_gives_each_its_own_tip_acceleration():
    tip = {**TIP, "disturbance.tip_start": 0.1, "simulation.t_end": 0.3}
    scenarios = [load_scenario("table1-tuned", {**tip, "plant.j_l": j}) for j in (0.03, 0.04)]
    batch = simulate_batch(scenarios, "mujoco", "lqr")
    for s, run in zip(scenarios, batch, strict=True):
        np.testing.assert_array_equal(run.trace.x, simulate(s, "mujoco", "lqr").trace.x)
    d = [s.d(0.2) for s in scenarios]
    assert d[0][1] == d[0][3] == pytest.approx(0.4 / 0.03)
    assert d[1][1] == pytest.approx(0.4 / 0.04)


def test_a_shape_that_is_not_step_or_pulse_is_one_line():
    message = "disturbance.tip_shape must be one of 'step', 'pulse', got 'ramp'"
    with pytest.raises(SlfmError, match=message):
        load_scenario("table1", {"disturbance.tip_shape": "ramp"})
