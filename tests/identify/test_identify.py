"""Calibrating to a rig (issue 22): excitation, recordings, slfm identify through mujoco.sysid.

The recordings are made on the simulated rig with the plant set 5-15 % away from the
scenario, and the fit, started at the scenario, must find the plant the recording was made
on (not a number of the code's own). Default tests use 2 s recordings at a 0.5 ms physics
step; the acceptance runs of the closing note (10 s, the scenarios' own step) are slow.
"""

import json
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.control import CONTROLLERS
from slfm_mujoco.control.excitation import EXCITATIONS, PRBS_BITS
from slfm_mujoco.identify.recording import Recording, read_recording, write_recording
from slfm_mujoco.outputs.identify import fit_figure
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import make_controller, simulate
from slfm_mujoco.sim.run_dir import write_run

sys.path.insert(0, str(Path(__file__).parents[1]))
from test_hostile import BAD_RECORDINGS, good_recording  # noqa: E402

pytest.importorskip("absl", reason="mujoco.sysid needs the extra mujoco[sysid]")
from slfm_mujoco.identify import fit as ident  # noqa: E402

OFF = {"plant.k_s": 1.10, "plant.b_eq": 0.92, "plant.j_l": 1.07}
"""The recorded plant relative to the scenario's: 5-15 % away (issue 22)."""
FAST = {"simulation.dt": 5e-4}


def _record(
    tmp: Path, name: str, t_end: float, extra: dict, off: dict = OFF, controller: str = "prbs"
):
    """A recording of ``controller`` on the rig with the plant moved by ``off``; truth."""
    base = {"simulation.t_end": t_end, **extra}
    start = load_scenario(name, base)
    truth = {k: f * getattr(start.plant, k.partition(".")[2]) for k, f in off.items()}
    run = tmp / f"rec-{name}"
    write_run(run, simulate(load_scenario(name, {**base, **truth}), controller=controller))
    return run, truth, base


# -- excitation ---------------------------------------------------------------------------


def test_excitations_are_registered_controllers():
    for name, cls in EXCITATIONS.items():
        assert CONTROLLERS[name] is cls and cls.actuator_input


def test_prbs_is_a_maximum_length_sequence_held_per_bit():
    scenario = load_scenario("quanser-rig", {"simulation.t_end": 30.0})
    ctrl = make_controller("prbs", scenario)
    bits = int(round(ctrl.gains.bit_time / scenario.simulation.control_period))
    u = ctrl.signal
    assert set(np.unique(u)) == {-ctrl.gains.amplitude, ctrl.gains.amplitude}
    per_bit = u[: bits * (u.size // bits)].reshape(-1, bits)
    assert np.all(per_bit == per_bit[:, :1])  # held over each bit
    period = 2**PRBS_BITS - 1
    one_period = per_bit[:period, 0] > 0
    assert one_period.sum() == 2 ** (PRBS_BITS - 1)  # an m-sequence: 512 ones, 511 zeros
    again = per_bit[period:, 0] > 0  # it repeats after 1023 bits
    np.testing.assert_array_equal(again, one_period[: again.size])


def test_chirp_sweeps_and_bump_is_a_pulse():
    scenario = load_scenario("quanser-rig", {"simulation.t_end": 10.0})
    chirp = make_controller("chirp", scenario)
    t = scenario.simulation.control_period * np.arange(chirp.signal.size)
    crossings = t[1:][np.diff(np.sign(chirp.signal)) != 0]
    # a logarithmic sweep: f(t) = f0 (f1/f0)^(t/T); zero crossings half a period apart
    g = chirp.gains
    mid = 0.5 * (crossings[1:] + crossings[:-1])
    f = g.f0 * (g.f1 / g.f0) ** (mid / t[-1])
    np.testing.assert_allclose(2.0 * f * np.diff(crossings), 1.0, atol=0.05)
    assert f[0] < 0.8 and f[-1] > 9.0  # it covers the band
    bump = make_controller("bump", scenario)
    dt = scenario.simulation.control_period
    area = bump.signal.sum() * dt
    assert area == pytest.approx(bump.gains.amplitude * bump.gains.width, rel=1e-9)
    assert bump.signal[0] == 0.0 and bump.signal[-1] == 0.0


def test_prbs_on_the_dc_motor_rig_sends_its_voltage_unchanged_one_sample_late():
    scenario = load_scenario("quanser-rig", {"simulation.t_end": 0.2, **FAST})
    trace = simulate(scenario, controller="prbs").trace
    assert np.abs(trace.u).max() == pytest.approx(2.0)  # volts, not a torque turned into volts
    np.testing.assert_array_equal(trace.rig["control"][1:], trace.u[:-1])  # rig.delay = 1
    assert trace.rig["control"][0] == 0.0


# -- recordings -----------------------------------------------------------------------------


@pytest.mark.parametrize("delay, shift", [(1, 1), (2, 1), (3, 2), (4, 2)])
def test_run_directory_recording_undoes_a_delay_of_several_samples(delay, shift, tmp_path):
    """Two samples a period (1 kHz, 2 ms): the input sent at update k acts from sample
    2k + d, so the trace's actuator input is the sent one ⌈d/2⌉ updates late."""
    scenario = load_scenario(
        "quanser-rig",
        {"simulation.t_end": 0.2, **FAST, "rig.sample_rate": 1000.0, "rig.delay": delay},
    )
    result = simulate(scenario, controller="prbs")
    write_run(tmp_path / "run", result)
    rec = read_recording(tmp_path / "run")
    assert len(rec) == len(result.trace) - shift
    np.testing.assert_array_equal(rec.u, result.trace.u[:-shift])


def test_run_directory_recording_is_the_sent_input_and_the_readings(tmp_path):
    scenario = load_scenario("quanser-rig", {"simulation.t_end": 0.2, **FAST})
    result = simulate(scenario, controller="prbs")
    write_run(tmp_path / "run", result)
    rec = read_recording(tmp_path / "run")
    trace = result.trace
    assert len(rec) == len(trace) - 1  # the last command was never applied (delay 1)
    np.testing.assert_array_equal(rec.u, trace.u[:-1])
    theta = trace.rig["x_measured"][0] - trace.rig["x_measured"][2]
    np.testing.assert_array_equal(rec.theta, theta[:-1])
    step = 2 * np.pi / 4096
    np.testing.assert_allclose(rec.theta / step, np.round(rec.theta / step), atol=1e-9)
    write_recording(tmp_path / "rec.csv", rec)
    back = read_recording(tmp_path / "rec.csv")
    for name in ("t", "u", "theta", "alpha"):
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name))


def test_csv_recording_ignores_extra_columns_and_any_order(tmp_path):
    text = good_recording().replace("t,u,theta,alpha", "alpha,theta,u,t").replace("\n", ",x\n")
    text = text.replace("alpha,theta,u,t,x", "t,u,theta,alpha,note", 1)
    (tmp_path / "r.csv").write_text(text)
    rec = read_recording(tmp_path / "r.csv")
    assert isinstance(rec, Recording) and len(rec) == 40 and rec.t[1] == pytest.approx(0.002)


@pytest.mark.parametrize("kind", sorted(BAD_RECORDINGS))
def test_bad_recording_is_one_line_exit_2(kind, tmp_path, capsys, monkeypatch):
    content = BAD_RECORDINGS[kind]
    path = tmp_path / "rec.csv"
    path.write_bytes(content) if isinstance(content, bytes) else path.write_text(content)
    monkeypatch.chdir(tmp_path)
    assert main(["identify", "rec.csv", "--fit", "plant.k_s", "--out", "out"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("slfm identify: error: ")
    row_kinds = {
        "ragged row",
        "not a number",
        "NaN",
        "inf",
        "time backwards",
        "repeated time",
        "alpha in degrees",
        "theta in counts",
        "u in millivolts",
    }
    if kind in row_kinds:
        assert "line " in err[0]
    assert not (tmp_path / "out").exists()


def test_observer_run_is_refused_as_a_recording(tmp_path):
    scenario = load_scenario("table1-rig", {"simulation.t_end": 0.05, "plant.disturbance": False})
    write_run(tmp_path / "run", simulate(scenario, controller="prbs"))
    with pytest.raises(Exception, match="observer"):
        read_recording(tmp_path / "run")


# -- identification ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def quanser_fit(tmp_path_factory):
    """slfm identify of a 2 s PRBS recording of quanser-rig, K_s, B_eq, J_l off 7-10 %."""
    tmp = tmp_path_factory.mktemp("quanser")
    run, truth, base = _record(tmp, "quanser-rig", 2.0, FAST)
    out = tmp / "fit"
    argv = [
        "identify",
        str(run),
        "--scenario",
        "quanser-rig",
        "--set",
        "simulation.dt=5e-4",
        *sum((["--fit", k] for k in OFF), []),
        "--validate",
        "1.4:",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    return out, truth


def test_identify_recovers_the_recorded_plant_within_2_percent_and_its_interval(quanser_fit):
    out, truth = quanser_fit
    found = json.loads((out / "identified.json").read_text())
    for key, true in truth.items():
        p = found["parameters"][key]
        assert p["identifiable"]
        assert abs(p["value"] / true - 1) < 0.02
        assert p["interval_95"][0] <= true <= p["interval_95"][1]
        assert abs(p["start"] / true - 1) > 0.05  # it did move from the start
    # white reading noise is all that is left: the residual RMS is the encoder's Δθ/√12
    noise = found["reading_noise_rad"]
    for window in ("fit", "validate"):
        rms = found["residual_rms_rad"][window]
        assert rms["theta"] == pytest.approx(noise["theta"], rel=0.1)
        assert rms["alpha"] == pytest.approx(noise["alpha"], rel=0.1)


def test_identified_scenario_runs_and_holds_the_fitted_values(quanser_fit):
    out, _ = quanser_fit
    found = json.loads((out / "identified.json").read_text())
    scenario = load_scenario(str(out / "scenario.toml"))
    for key, p in found["parameters"].items():
        name = key.partition(".")[2]
        assert getattr(scenario.plant, name) == p["value"]
        assert getattr(scenario.model, name) == p["value"]  # the controllers' model too
    raw = tomllib.loads((out / "scenario.toml").read_text())
    assert raw["rig"]["actuator"] == "dc_motor"
    assert (out / "fit.png").read_bytes()[:4] == b"\x89PNG"
    assert not list(out.parent.glob(".*.part"))


def test_fit_figure_has_measured_start_and_fitted_lines():
    rec = Recording(
        t=np.linspace(0, 1, 50), u=np.zeros(50), theta=np.zeros(50), alpha=np.zeros(50), source="x"
    )
    sim = np.zeros((2, 50))
    result = ident.FitResult(
        keys=["plant.k_s"],
        start=np.ones(1),
        value=np.ones(1),
        half_width=np.ones(1),
        identifiable=np.ones(1, bool),
        reasons=[""],
        condition=1.0,
        rms_fit=np.zeros(2),
        rms_validate=None,
        simulated=sim,
        simulated_start=sim,
        optimizer="mujoco",
    )
    fig = fit_figure(result, rec, None, (0.5, 1.0))
    axes = fig.get_axes()
    assert len(axes) == 2 and all(len(ax.get_lines()) == 3 for ax in axes)
    assert [ax.get_ylabel() for ax in axes] == ["θ hub [rad]", "α deflection [rad]"]


def test_hub_only_recording_reports_k_s_unidentifiable(tmp_path):
    # K_s = 1e5 N m/rad: the link moves with the hub, alpha ~ J_l theta''/K_s ~ 1e-6 rad is
    # below the gauge's noise (5.5e-5 rad) and quantum (1.85e-5 rad).
    extra = {"simulation.dt": 2e-4, "plant.k_s": 1e5}
    run, _, base = _record(tmp_path, "quanser-rig", 0.6, extra, off={"plant.b_eq": 0.92})
    rec = read_recording(run)
    result = ident.identify(
        rec, load_scenario("quanser-rig", base), ["plant.k_s", "plant.b_eq"], max_iters=10
    )
    k_s, b_eq = result.identifiable
    assert not k_s and b_eq
    assert "below the gauge's noise" in result.reasons[0]
    assert result.condition > 100.0


@pytest.mark.slow
def test_b_eq_and_back_emf_together_are_unidentifiable(tmp_path):
    # The hub's damping is B_eq + C2 (rig_state_matrices): only the sum is seen.
    run, _, base = _record(tmp_path, "quanser-rig", 2.0, FAST, off={"plant.b_eq": 0.92})
    result = ident.identify(
        read_recording(run),
        load_scenario("quanser-rig", base),
        ["plant.b_eq", "rig.back_emf"],
        max_iters=10,
    )
    assert not result.identifiable.any()


@pytest.mark.slow
@pytest.mark.parametrize(
    "name, extra",
    [
        ("quanser-rig", {}),
        # the torque rig: no Table 1 disturbances, the readings kept (not the observer's estimate)
        ("table1-rig", {"plant.disturbance": False, "rig.velocity": "hpf"}),
    ],
)
def test_acceptance_10_s_prbs_recovers_k_s_b_eq_j_l(name, extra, tmp_path):
    run, truth, base = _record(tmp_path, name, 10.0, extra)
    result = ident.identify(read_recording(run), load_scenario(name, base), list(OFF))
    for key, value, half in zip(result.keys, result.value, result.half_width, strict=True):
        assert abs(value / truth[key] - 1) < 0.02, key
        assert abs(value - truth[key]) <= half, key
