"""Meeting a real rig (issue 30): dry friction, state feedback, closed-loop identification.

The truths here are physics (the angular momentum a sliding friction takes out, a hub that
stays put under a torque below its breakaway), the law itself (state feedback by hand),
the Python loop against the compiled engine, and recordings made on the simulated rig with
known parameters that the closed-loop fit must find, each inside its interval.
"""

import dataclasses
import json

import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.control.state_feedback import StateFeedbackController
from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.identify import replay
from slfm_mujoco.identify.recording import Recording, read_recording, write_recording
from slfm_mujoco.plant.beam import BeamPlant
from slfm_mujoco.plant.mujoco_plant import MujocoPlant
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.reduced_plants import FractionalPlant, IntegerPlant
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim import engine
from slfm_mujoco.sim.closed_loop import make_controller, run_one, simulate

pytest.importorskip("absl", reason="mujoco.sysid needs the extra mujoco[sysid]")
from slfm_mujoco.identify import fit as ident  # noqa: E402

LAB = PlantParams(j_eq=0.002, j_l=0.014175, k_s=1.8132, b_eq=0.0, link_length=0.45)
"""The ASEN 2003 data sheet's plant."""


def _momentum(plant) -> float:
    """(J_eq + J_l) θ̇ + J_l α̇ of the lumped plants [kg·m²/s] (x2 = θ̇ + α̇)."""
    p = plant.params
    x = plant.x
    return p.j_eq * (x[1] - x[3]) + p.j_l * x[1]


@pytest.mark.parametrize("kind", ["mujoco", "integer"])
def test_sliding_friction_takes_out_angular_momentum_at_f_c(kind):
    # No torque, no damping: the only external torque on hub + link is −F_c sign(θ̇), so
    # the total angular momentum falls by F_c t exactly while the hub slides forward.
    p = dataclasses.replace(LAB, friction=0.01)
    plant = MujocoPlant(p, 1e-4) if kind == "mujoco" else IntegerPlant(p, 1e-4)
    plant.reset(np.array([0.0, 2.0, 0.0, 0.0]))  # θ̇ = 2 rad/s
    h0 = _momentum(plant)
    plant.step(5000)  # 0.5 s; the hub is still well above rest (2 rad/s against ~0.3 rad/s²)
    assert plant.x[1] - plant.x[3] > 0.5
    np.testing.assert_allclose(_momentum(plant), h0 - 0.01 * 0.5, rtol=0, atol=1e-9)


@pytest.mark.parametrize("kind", ["mujoco", "integer"])
def test_a_bias_torque_adds_angular_momentum_at_its_rate(kind):
    p = dataclasses.replace(LAB, hub_bias=-0.004, friction=0.001)
    plant = MujocoPlant(p, 1e-4) if kind == "mujoco" else IntegerPlant(p, 1e-4)
    plant.reset(np.array([0.0, -1.0, 0.0, 0.0]))  # sliding backwards: bias and friction add
    h0 = _momentum(plant)
    plant.step(2000)
    assert plant.x[1] - plant.x[3] < -0.5
    np.testing.assert_allclose(_momentum(plant), h0 + (-0.004 + 0.001) * 0.2, rtol=0, atol=1e-9)


@pytest.mark.parametrize("kind", ["mujoco", "integer", "beam"])
def test_a_hub_below_breakaway_stays_put_and_above_it_moves(kind):
    def hub_angle(torque: float, breakaway: float) -> float:
        p = dataclasses.replace(LAB, friction=0.02, breakaway=breakaway)
        if kind == "mujoco":
            plant = MujocoPlant(p, 1e-4)
        elif kind == "integer":
            plant = IntegerPlant(p, 1e-4)
        else:
            plant = BeamPlant(p, segments=3, timestep=1e-4)
        plant.reset(np.array([0.003, 0.0, 0.003, 0.0]))  # θ = 0, the link bent: it rings
        plant.set_torque(torque)
        plant.step(3000)
        return float(plant.x[0] - plant.x[2])

    # The ringing link pulls on the hub with up to K_s α = 5.4e-3 N·m on top of the torque.
    # Stuck, the hub's rate is reset each step; within a step the link's pull changes, so
    # the hub creeps by O(dt³) a step: under a micro-radian in 0.3 s.
    assert abs(hub_angle(0.05, breakaway=0.06)) < 1e-6  # 0.055 N·m < F_s: it stays put
    assert hub_angle(0.05, breakaway=0.0) > 1e-3  # F_s = F_c = 0.02 < 0.05: it turns


def test_the_fractional_plant_refuses_friction():
    with pytest.raises(ParameterError, match="integer-order plant"):
        FractionalPlant(dataclasses.replace(LAB, friction=0.01), 0.9, 1e-4, 1.0)


def test_zero_friction_steps_as_before():
    p = LAB
    a, b = MujocoPlant(p, 1e-4), MujocoPlant(dataclasses.replace(p, friction=0.0), 1e-4)
    for plant in (a, b):
        plant.reset(np.array([0.1, 0.5, 0.01, 0.0]))
        plant.set_torque(0.02)
        plant.step(500)
    np.testing.assert_array_equal(a.x, b.x)


# -- state feedback -----------------------------------------------------------------------


def _lab_scenario(**sets):
    return load_scenario("asen2003-rig", {"simulation.t_end": 1.0, **sets})


def test_state_feedback_is_the_law_by_hand():
    s = _lab_scenario()
    ctrl = make_controller("state_feedback", s, k=(6.0, 2.25, 0.5, -0.1))
    ctrl.reset(0.0, np.zeros(4))
    x = np.array([0.3, 0.7, 0.05, 0.2])  # θ = 0.25, α = 0.05, θ̇ = 0.5, α̇ = 0.2
    r = s.reference.value(0.0)
    expected = 6.0 * (r - 0.25) + 2.25 * 0.05 + 0.5 * 0.5 - 0.1 * 0.2
    assert ctrl.update(0.0, x) == pytest.approx(expected, abs=1e-15)


def test_state_feedback_gains_of_the_wrong_length_are_one_line():
    with pytest.raises(ParameterError, match=r"state_feedback.k must be"):
        make_controller("state_feedback", _lab_scenario(), k=(6.0, 2.25, 0.0))


def test_a_recorded_reference_is_held_between_its_samples():
    s = _lab_scenario()
    t = np.array([0.0, 0.25, 0.5])
    ctrl = StateFeedbackController(s.task(), {}, reference=(t, np.array([0.1, -0.1, 0.2])))
    np.testing.assert_array_equal(
        ctrl.reference_at(np.array([0.0, 0.2, 0.25, 0.49, 0.6])), [0.1, 0.1, -0.1, -0.1, 0.2]
    )


@pytest.mark.parametrize("friction", [0.0, 0.02])
def test_the_engine_runs_what_the_python_loop_runs(friction):
    s = _lab_scenario(
        **{"plant.friction": friction, "plant.breakaway": 2 * friction, "plant.hub_bias": -0.003}
    )
    compiled = simulate(s, "mujoco", "state_feedback").trace
    body = MujocoPlant(s.plant, s.simulation.dt, s.simulation.integrator, rig=s.rig)
    ctrl = make_controller("state_feedback", s)
    assert engine.supported(body, ctrl)
    n = s.simulation.n_control
    python = run_one(body, ctrl, np.array(s.x0), n, s.simulation.control_period, rig=s.rig)
    np.testing.assert_allclose(python.x, compiled.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(python.u, compiled.u, rtol=0, atol=1e-9)


# -- closed-loop recordings ------------------------------------------------------------------

TRUTH = {
    "plant.friction": 0.012,
    "plant.k_s": 1.9,
    "plant.b_eq": 0.015,
    "plant.j_l": 0.0135,
}
"""The rig a synthetic recording is made on: friction, link, damping (the SRV02's B_eq),
inertia. (Its breakaway is F_c: a square reference restarts the hub with a step far above
any breakaway, so a recording of it holds nothing of F_s.)"""
FINE = {"rig.gauge_resolution": 1.85e-5, "rig.gauge_noise": 5.5e-5, "simulation.dt": 2e-4}
"""A gauge with noise (the lab's prints 1 mm), and a step the tests can afford."""


def _square(t: np.ndarray, period: float = 2.0) -> np.ndarray:
    return np.where((t % period) < period / 2, 0.1, -0.1)


def synthetic_recording(t_end: float, truth: dict = TRUTH, seed: int = 7) -> Recording:
    """A closed-loop recording of the lab's loop on the rig ``truth``, square reference."""
    s = load_scenario(
        "asen2003-rig", {"simulation.t_end": t_end, **FINE, **truth, "rig.seed": seed}
    )
    n = s.simulation.n_control
    t = s.simulation.control_period * np.arange(n)
    r = _square(t)
    task = dataclasses.replace(s.task(), t_end=n * s.simulation.control_period)
    k = s.controllers["state_feedback"]["k"]
    ctrl = StateFeedbackController(task, {"k": k}, reference=(t, r))
    body = MujocoPlant(s.plant, s.simulation.dt, s.simulation.integrator, rig=s.rig)
    run = engine.run_compiled(
        body, ctrl, np.zeros(4), n, s.simulation.control_period, None, s.rig, False
    )
    xm = run["rig"]["x_measured"]
    return Recording(
        t=t,
        u=run["rig"]["control"],
        theta=xm[0] - xm[2],
        alpha=xm[2],
        source="synthetic",
        r=r,
        settings=("controller = state_feedback", f"state_feedback.k = {list(k)!r}"),
    )


def _fit_scenario(t_end: float, **sets):
    return load_scenario(
        "asen2003-rig",
        {
            "simulation.t_end": t_end,
            **FINE,
            "plant.friction": 0.0105,
            "plant.b_eq": 0.0135,
            "rig.seed": 1,
            **sets,
        },
    )


@pytest.fixture(scope="module")
def synthetic_fit():
    """The closed-loop fit of a 4 s synthetic recording, started 4-12 % from the truth.

    With scipy's least squares (``--optimizer scipy``, as ``scripts/real_rig.py``): on the
    stick-slip residual ``mujoco.minimize`` stops short of the minimum (DESIGN §7).
    """
    rec = synthetic_recording(4.0)
    return ident.identify(rec, _fit_scenario(4.0), list(TRUTH), max_iters=60, optimizer="scipy")


def test_closed_loop_fit_finds_the_rig_it_was_recorded_on(synthetic_fit):
    result = synthetic_fit
    assert result.loop == "closed"
    for key, truth in TRUTH.items():
        value = result.value[result.keys.index(key)]
        tolerance = 0.05 if key in ident.FRICTION_KEYS else 0.02
        assert abs(value / truth - 1) < tolerance, (key, value, truth)
    assert result.explains, result.residual_ratio
    assert result.inflation > 1.0  # the replay's errors are correlated in time


def test_closed_loop_intervals_hold_the_truth(synthetic_fit):
    result = synthetic_fit
    for key, truth in TRUTH.items():
        k = result.keys.index(key)
        assert abs(result.value[k] - truth) <= result.half_width[k], key


def test_held_levels_are_the_stops_and_their_share_of_the_error():
    t = np.arange(1000) * 1e-3
    r = np.where(t < 0.4, -0.1, 0.1)
    measured = np.where(t < 0.4, -0.1, np.minimum(0.08, -0.1 + 2.0 * (t - 0.4)))
    # the prediction moves as the hub does and stops 0.03 rad short of the second level
    predicted = np.where(t < 0.7, measured, 0.05)
    held, share = replay.held_levels(t, r, measured, predicted)
    # held from the start (first step), from the prediction's jump (second)
    assert [x for h in held for x in (h.start, h.end)] == pytest.approx([0.0, 0.399, 0.7, 0.999])
    assert [h.measured for h in held] == pytest.approx([-0.1, 0.08], abs=1e-15)
    assert [h.predicted for h in held] == pytest.approx([-0.1, 0.05], abs=1e-15)
    assert share == pytest.approx(1.0, abs=1e-15)  # every error sample in a held span
    moving = predicted.copy()
    moving[420:470] += 0.03  # 50 samples off while the hub moves
    _, share = replay.held_levels(t, r, measured, moving)
    assert share == pytest.approx(300 / 350, rel=1e-12)
    early = np.where(t < 0.4, measured, np.minimum(measured, 0.05))  # stops where it gets to
    held, share = replay.held_levels(t, r, measured, early)
    assert held[1].start == pytest.approx(0.489)  # where the measured hub is within 3 mrad
    error = (measured - early) ** 2
    assert 0.0 < error[475:489].sum() and share == pytest.approx(error[489:].sum() / error.sum())


def test_a_start_state_that_disagrees_with_the_readings_is_said():
    rec = synthetic_recording(1.0)
    scenario = _fit_scenario(1.0, **{"initial.x0": [0.2, 0.0, 0.0, 0.0]})
    x0, warning = replay.start_state(rec, scenario, ident.reading_noise(scenario), 10.0)
    assert "theta 0.2 rad against the reading 0" in warning
    np.testing.assert_allclose(x0, [rec.theta[0] + rec.alpha[0], 0, rec.alpha[0], 0], atol=0)
    agreeing = _fit_scenario(1.0)
    assert replay.start_state(rec, agreeing, ident.reading_noise(agreeing), 10.0)[1] == ""


def test_the_open_loop_fit_of_a_closed_loop_recording_says_it_does_not_explain_it():
    rec = synthetic_recording(3.0)
    scenario = _fit_scenario(3.0, **{"plant.friction": 0.0, "plant.breakaway": 0.0})
    result = ident.identify(rec, scenario, ["plant.k_s", "plant.j_l"], max_iters=10, open_loop=True)
    assert result.loop == "open" and not result.explains
    assert any("does not explain the recording" in w for w in result.warnings)


def test_a_key_at_its_bound_is_said():
    rec = synthetic_recording(2.0)
    scenario = _fit_scenario(2.0, **{"plant.k_s": 0.2})  # truth 1.9 is above 5 x 0.2
    result = ident.identify(rec, scenario, ["plant.k_s"], max_iters=15)
    assert result.at_bound == ["upper (1)"]
    assert any("plant.k_s ended at its upper (1) bound" in w for w in result.warnings)


# -- the command line ----------------------------------------------------------------------


def _write(tmp_path, rec: Recording, name: str = "rec.csv"):
    path = tmp_path / name
    write_recording(path, rec)
    return path


def test_recording_round_trips_reference_rates_and_settings(tmp_path):
    rec = dataclasses.replace(synthetic_recording(0.5), rates=np.zeros((2, 500)) + [[0.5], [-0.25]])
    back = read_recording(_write(tmp_path, rec))
    np.testing.assert_array_equal(back.r, rec.r)
    np.testing.assert_array_equal(back.rates, rec.rates)
    assert back.controller == "state_feedback" and back.assignments == rec.settings[1:]
    np.testing.assert_array_equal(back.first_reading, [rec.theta[0], rec.alpha[0], 0.5, -0.25])


def test_identify_and_predict_from_the_command_line(tmp_path, capsys):
    fit, held = synthetic_recording(2.0), synthetic_recording(2.0, seed=9)
    args = ["identify", str(_write(tmp_path, fit)), "--scenario", "asen2003-rig"]
    for key, value in {
        **FINE,
        "simulation.t_end": 2.0,
        "plant.friction": 0.01,
        "plant.breakaway": 0.02,
    }.items():
        args += ["--set", f"{key}={value}"]
    args += ["--fit", "plant.friction", "--fit", "plant.k_s", "--max-iters", "15"]
    args += ["--predict", str(_write(tmp_path, held, "held.csv")), "--out", str(tmp_path / "o")]
    assert main(args) == 0
    summary = json.loads((tmp_path / "o" / "identified.json").read_text())
    assert summary["loop"] == "closed" and len(summary["predictions"]) == 1
    pred = summary["predictions"][0]
    assert pred["nrmse"]["theta"] < 0.1  # the same rig, another noise draw
    assert (tmp_path / "o" / "predict-1.png").is_file()
    assert "predicted" in capsys.readouterr().out


def _one_line_exit_2(capsys, args) -> str:
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    return err


def _identify_k_s(tmp_path, rec: Recording) -> list[str]:
    """``slfm identify REC --fit plant.k_s`` on the lab's scenario."""
    out = str(tmp_path / "o")
    return ["identify", str(_write(tmp_path, rec)), "--scenario", "asen2003-rig"] + [
        "--fit",
        "plant.k_s",
        "--out",
        out,
    ]


def test_a_recording_with_r_but_no_controller_is_one_line(tmp_path, capsys):
    rec = dataclasses.replace(synthetic_recording(0.5), settings=())
    err = _one_line_exit_2(
        capsys,
        _identify_k_s(tmp_path, rec),
    )
    assert "names no controller" in err


def test_recorded_gains_of_the_wrong_length_are_one_line(tmp_path, capsys):
    rec = dataclasses.replace(
        synthetic_recording(0.5),
        settings=("controller = state_feedback", "state_feedback.k = [6.0, 2.25]"),
    )
    err = _one_line_exit_2(
        capsys,
        _identify_k_s(tmp_path, rec),
    )
    assert "state_feedback.k" in err


def test_a_predict_file_of_another_format_is_one_line(tmp_path, capsys):
    lab = tmp_path / "flexarm_K1_6"  # the lab's own format: tab-separated, % header
    lab.write_text("%Time (ms)\tHubangle\n4746315.000\t-0.094\n")
    rec = _write(tmp_path, synthetic_recording(0.5))
    err = _one_line_exit_2(
        capsys,
        [
            "identify",
            str(rec),
            "--scenario",
            "asen2003-rig",
            "--fit",
            "plant.k_s",
            "--predict",
            str(lab),
            "--out",
            str(tmp_path / "o"),
        ],
    )
    assert str(lab) in err


def test_friction_in_an_open_loop_fit_is_refused():
    rec = dataclasses.replace(synthetic_recording(0.5), r=None, settings=())
    with pytest.raises(SlfmError, match="closed-loop replay only"):
        ident.identify(rec, _fit_scenario(0.5), ["plant.friction"])
