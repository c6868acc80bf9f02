"""The rig: actuator limits and back-EMF in MuJoCo, sensors, delay, seeds, link damping."""

import math

import mujoco
import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.control.dsc import DscController
from slfm_mujoco.control.smc import SmcController
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.plant.beam import BeamPlant, build_beam_model, stable_timestep
from slfm_mujoco.plant.coordinates import joint_to_paper
from slfm_mujoco.plant.model import build_model, link_damping
from slfm_mujoco.plant.mujoco_plant import MujocoPlant
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.rig import RigParams
from slfm_mujoco.plant.sensors import Sensors, VelocityFilter, quantize
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import run_loop, simulate
from slfm_mujoco.sim.plants import make_plant

SENSED = {
    "rig.encoder_counts": 4096,
    "rig.gauge_resolution": 1.85e-5,
    "rig.gauge_noise": 5.5e-5,
    "rig.velocity": "hpf",
}


def _hub_force(plant: MujocoPlant) -> float:
    """qfrc_actuator of the hub after a forward pass (independent of the torque sensor)."""
    mujoco.mj_forward(plant.model, plant.data)
    return float(plant.data.qfrc_actuator[plant._dof[0]])


@pytest.mark.parametrize("u", [-40.0, -5.0, 3.0, 5.0, 12.5])
def test_torque_actuator_applies_at_most_its_limit(u):
    plant = MujocoPlant(rig=RigParams(actuator="torque", torque_limit=5.0))
    plant.set_torque(u)
    assert plant.applied_torque() == pytest.approx(float(np.clip(u, -5.0, 5.0)), abs=1e-12)
    assert _hub_force(plant) == pytest.approx(float(np.clip(u, -5.0, 5.0)), abs=1e-12)


def test_closed_loop_applied_torque_never_exceeds_the_limit_but_the_command_does():
    s = load_scenario(
        "table1-tuned", {"simulation.t_end": 0.3, "rig.actuator": "torque", "rig.torque_limit": 5.0}
    )
    r = simulate(s, "mujoco", "dsc")
    applied, commanded = r.trace.rig["u_applied"], r.trace.u
    assert np.max(np.abs(commanded)) > 5.0  # the limit is active, so the test can fail
    assert np.max(np.abs(applied)) <= 5.0 + 1e-12
    assert r.metrics["peak_applied_torque"] <= 5.0 + 1e-12
    assert 0.0 < r.metrics["saturation_fraction"] < 1.0


@pytest.mark.parametrize(
    "volts,speed", [(6.0, 0.0), (-4.0, 0.0), (6.0, 5.0), (2.0, -12.0), (25.0, 3.0)]
)
def test_dc_motor_torque_is_c1_v_minus_c2_speed(volts, speed):
    rig = RigParams(actuator="dc_motor", voltage_limit=10.0, motor_gain=0.128, back_emf=0.069)
    plant = MujocoPlant(PlantParams(b_eq=0.015, j_eq=2.28e-3, j_l=3.8e-3, k_s=1.3), rig=rig)
    plant.reset(np.array([0.0, speed, 0.0, 0.0]))  # θ̇ = x2 − x4 = speed
    plant.set_torque(volts)
    expected = 0.128 * min(volts, 10.0) - 0.069 * speed  # the DAC clamps to ±10 V
    assert plant.applied_torque() == pytest.approx(expected, abs=1e-12)
    assert _hub_force(plant) == pytest.approx(expected, abs=1e-12)


def test_dc_motor_stall_torque_at_10_volts_is_the_srv02_figure():
    rig = RigParams(actuator="dc_motor")
    assert rig.motor_gain * rig.voltage_limit == pytest.approx(1.28, abs=0.01)
    # C1 and C2 from the SRV02 data (η_g K_g η_m k_t / R_m and C1 K_g k_m).
    c1 = 0.9 * 70 * 0.69 * 7.68e-3 / 2.6
    assert rig.motor_gain == pytest.approx(c1, rel=0.01)
    assert rig.back_emf == pytest.approx(c1 * 70 * 7.68e-3, rel=0.01)


def test_encoder_readings_are_integer_multiples_of_one_count():
    rig = RigParams(encoder_counts=4096)
    step = 2 * math.pi / 4096
    theta = np.random.default_rng(3).uniform(-7.0, 7.0, 1000)
    eta = np.stack([theta, np.zeros_like(theta), np.zeros_like(theta), np.zeros_like(theta)], -1)
    measured = Sensors(rig, 1e-3).sample(eta)[:, 0]
    counts = measured / step
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-9)
    assert np.max(np.abs(measured - theta)) <= step / 2 + 1e-15


def test_encoder_readings_in_a_closed_loop_trace_are_whole_counts():
    s = load_scenario("table1-tuned", {"simulation.t_end": 0.05, "rig.encoder_counts": 4096})
    x_m = simulate(s, "mujoco", "smc").trace.rig["x_measured"]
    theta_m = x_m[0] - x_m[2]  # x1 − x3 = θ (α is exact here)
    counts = theta_m / (2 * math.pi / 4096)
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)


@pytest.mark.parametrize("resolution", [0.0, 1.85e-5])
def test_gauge_noise_at_rest_has_the_set_standard_deviation(resolution):
    sd = 5.5e-5
    sensors = Sensors(RigParams(gauge_noise=sd, gauge_resolution=resolution, seed=7), 1e-3)
    readings = np.array([sensors.sample(np.zeros(4))[1] for _ in range(10_000)])
    assert np.std(readings) == pytest.approx(sd, rel=0.10)
    if resolution:
        np.testing.assert_allclose(
            readings / resolution, np.round(readings / resolution), atol=1e-9
        )


@pytest.mark.parametrize("hz", [2.0, 10.0, 25.0])
def test_velocity_filter_gain_and_phase_match_its_transfer_function(hz):
    period, wc, zeta = 1e-3, 2 * math.pi * 50, 0.9
    filt = VelocityFilter(wc, zeta, period)
    w = 2 * math.pi * hz
    t = np.arange(int(3.0 / period)) * period
    u = np.sin(w * t)
    filt.reset(np.zeros(1))
    y = np.array([filt.step(np.array([v]))[0] for v in u])
    keep = t >= 1.0  # transients of the poles at -ζω_c decay in a few ms
    basis = np.stack([np.sin(w * t[keep]), np.cos(w * t[keep])], axis=1)
    a, b = np.linalg.lstsq(basis, y[keep], rcond=None)[0]
    measured = complex(a, b)  # y = Re(H e^{jωt}) with H = a + j b for a unit sine
    s = 1j * w
    exact = wc**2 * s / (s**2 + 2 * zeta * wc * s + wc**2)
    assert abs(measured) == pytest.approx(abs(exact), rel=0.01)
    assert np.angle(measured) == pytest.approx(np.angle(exact), rel=0.01)


def test_velocity_filter_estimates_a_ramp_rate_and_starts_at_rest():
    filt = VelocityFilter(2 * math.pi * 50, 0.9, 1e-3)
    filt.reset(np.array([0.3]))
    assert filt.step(np.array([0.3]))[0] == pytest.approx(0.0, abs=1e-15)
    out = [filt.step(np.array([0.3 + 2.0 * k * 1e-3]))[0] for k in range(1, 200)]
    assert out[-1] == pytest.approx(2.0, rel=1e-6)


def test_quantize_rounds_to_the_nearest_step_and_zero_step_is_exact():
    assert quantize(np.array([0.26, -0.26]), 0.5).tolist() == [0.5, -0.5]
    x = np.array([0.1234567])
    assert quantize(x, 0.0) is not None and quantize(x, 0.0)[0] == x[0]


def test_one_sample_delay_shifts_the_applied_torque_by_one_period():
    s = load_scenario(
        "table1-tuned",
        {
            "simulation.t_end": 0.2,
            "rig.actuator": "torque",
            "rig.torque_limit": 1e3,
            "rig.delay": 1,
        },
    )
    r = simulate(s, "mujoco", "smc")
    applied, commanded = r.trace.rig["u_applied"], r.trace.u
    assert applied[0] == 0.0
    np.testing.assert_array_equal(applied[1:], commanded[:-1])
    assert np.max(np.abs(np.diff(commanded))) > 0  # a moving command, so a shift shows


def test_ideal_rig_passes_the_true_state_and_torque_through():
    s = load_scenario("table1-tuned", {"simulation.t_end": 0.1})
    r = simulate(s, "mujoco", "proposed")
    np.testing.assert_array_equal(r.trace.rig["x_measured"], r.trace.x)
    np.testing.assert_array_equal(r.trace.rig["u_applied"], r.trace.u)
    assert r.metrics["saturation_fraction"] == 0.0


def test_same_seed_same_trace_other_seed_different():
    base = {"simulation.t_end": 0.1, **SENSED}
    a = simulate(load_scenario("table1-tuned", {**base, "rig.seed": 1}), "mujoco", "dsc").trace
    b = simulate(load_scenario("table1-tuned", {**base, "rig.seed": 1}), "mujoco", "dsc").trace
    c = simulate(load_scenario("table1-tuned", {**base, "rig.seed": 2}), "mujoco", "dsc").trace
    for field in ("x", "u"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    np.testing.assert_array_equal(a.rig["x_measured"], b.rig["x_measured"])
    assert not np.array_equal(a.rig["x_measured"], c.rig["x_measured"])
    assert not np.array_equal(a.u, c.u)


def _damping_ratio(t: np.ndarray, y: np.ndarray) -> float:
    """ζ from the logarithmic decrement of the successive positive peaks of y."""
    peaks = [k for k in range(1, y.size - 1) if y[k - 1] < y[k] >= y[k + 1] and y[k] > 0]
    amp = y[peaks]
    delta = np.log(amp[0] / amp[-1]) / (len(amp) - 1)
    return delta / math.sqrt(4 * math.pi**2 + delta**2)


def test_damped_lumped_link_free_decay_gives_the_set_damping_ratio():
    zeta = 0.034
    params = PlantParams(j_eq=1e3)  # J_eq/J_l = 3e4: the clamped-hub mode to 2e-5
    model = build_model(params, rig=RigParams(link_damping=zeta))
    assert model.dof_damping[1] == pytest.approx(link_damping(params, zeta))
    plant = MujocoPlant(params, model=model)
    plant.reset(np.array([0.1, 0.0, 0.1, 0.0]))
    n, every = 30_000, 5  # 3 s
    alpha = np.empty(n // every)
    for k in range(alpha.size):
        plant.step(every)
        alpha[k] = plant.joint_state[1]
    t = np.arange(1, alpha.size + 1) * every * plant.timestep
    assert _damping_ratio(t, alpha) == pytest.approx(zeta, rel=0.02)


def test_damped_beam_is_stable_at_its_step_and_decays_with_the_set_ratio():
    zeta, params = 0.034, PlantParams(j_eq=1e3)
    rig = RigParams(link_damping=zeta)
    # Explicit RK4 cannot take the stiff high-mode damping at the undamped beam's step ...
    rk4 = build_beam_model(plant_params=params, segments=10, timestep=1e-5, rig=rig)
    assert stable_timestep(rk4) < 1e-4
    # ... implicitfast can: the chosen default step is inside its stable limit.
    plant = BeamPlant(params, segments=10, integrator="implicitfast", rig=rig)
    assert stable_timestep(plant.model) >= plant.timestep
    plant.reset(np.array([0.05, 0.0, 0.05, 0.0]))
    every = int(round(1e-3 / plant.timestep))
    x3 = np.empty(3000)
    for k in range(x3.size):
        plant.step(every)
        x3[k] = plant.x[2]
    assert np.all(np.isfinite(x3)) and np.max(np.abs(x3[1000:])) < 0.05
    t = np.arange(1, x3.size + 1) * 1e-3
    late = t > 0.3  # the higher, more damped modes have died out
    assert _damping_ratio(t[late], x3[late]) == pytest.approx(zeta, rel=0.02)


@pytest.mark.parametrize(
    "argv,fragment",
    [
        (
            ["--set", "rig.torque_limit=-5"],
            "rig.torque_limit must be a number in (0, 1e+06], got -5.0",
        ),
        (
            ["--set", "rig.gauge_noise=-1e-5"],
            "rig.gauge_noise must be a number in [0, 1], got -1e-05",
        ),
        (["--set", "rig.sample_rate=3000"], "must divide the physics rate"),
        (["--set", "rig.sample_rate=400"], "integer multiple of the rig's sample period"),
        (
            ["--set", "rig.actuator=servo"],
            "rig.actuator must be one of 'ideal', 'torque', 'dc_motor', got 'servo'",
        ),
        (
            ["--set", "rig.velocity=tach"],
            "rig.velocity must be one of 'exact', 'hpf', 'observer', got 'tach'",
        ),
        (["--set", "rig.bogus=1"], "unknown key rig.bogus"),
        (["--set", "rig.delay=17"], "rig.delay must be an integer in [0, 16], got 17"),
        (["--plant", "integer", "--set", "rig.actuator=torque"], "need a MuJoCo plant"),
    ],
)
def test_bad_rig_input_exits_2_with_one_line(argv, fragment, capsys, tmp_path):
    code = main(["simulate", "--quiet", "--out", str(tmp_path / "run"), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and fragment in err[0]
    assert not (tmp_path / "run").exists()


def test_rig_params_reject_what_the_table_cannot_mean():
    with pytest.raises(ParameterError, match=r"link_damping must be a number in \[0, 1\)"):
        RigParams(link_damping=1.0)
    with pytest.raises(ParameterError, match="encoder_counts must be an integer"):
        RigParams(encoder_counts=4096.5)


class _Recorder(SmcController):
    """SMC that records what the loop tells it through ``applied``."""

    def reset(self, t0, x0):
        super().reset(t0, x0)
        self.heard = []

    def applied(self, u_applied, u_asked):
        self.heard.append((u_applied, u_asked))


def test_loop_reports_the_applied_torque_and_the_delayed_request():
    s = load_scenario(
        "table1-tuned",
        {
            "simulation.t_end": 0.2,
            "rig.actuator": "torque",
            "rig.torque_limit": 2.0,
            "rig.delay": 1,
        },
    )
    ctrl = _Recorder.stack([_Recorder(s.task(), s.controllers["smc"])])  # a batch of one
    rec = run_loop(
        [make_plant("mujoco", s)],
        ctrl,
        np.asarray(s.x0)[None],
        s.simulation.n_control,
        s.simulation.control_period,
        rig=s.rig,
    ).sample(0)
    applied, asked = np.array(ctrl.heard)[..., 0].T  # each (B,) = (1,)
    np.testing.assert_array_equal(asked[1:], rec.u[:-1])  # one sample late
    assert asked[0] == 0.0
    np.testing.assert_allclose(applied, np.clip(asked, -2.0, 2.0), atol=1e-12)
    assert np.any(np.abs(asked) > 2.0)  # the limit acts, so the clip is tested


def test_dsc_compensating_signal_integrates_the_saturation_error():
    """r4 solves ṙ4 = −c4 r4 + b4 (u_a − u_asked) (Farrell et al. 2009), its input held.

    The error reported after update k drives the step of update k + 1. The controller's
    explicit step is second order, the reference here the exact hold solution; they agree
    to a few per cent of r4's range.
    """
    s = load_scenario(
        "table1-tuned", {"simulation.t_end": 0.3, "rig.actuator": "torque", "rig.torque_limit": 5.0}
    )
    r = simulate(s, "mujoco", "dsc")
    tr, tc = r.trace, s.simulation.control_period
    dsc = DscController(s.task(), s.controllers["dsc"])
    c4, b4 = dsc.gains.c[3], dsc.b[3]
    du = np.concatenate(([0.0], (tr.rig["u_applied"] - tr.u)[:-1]))
    exact = np.zeros_like(du)
    decay = math.exp(-c4 * tc)
    for k in range(du.size - 1):
        exact[k + 1] = decay * exact[k] + (1 - decay) / c4 * b4 * du[k]
    r4 = tr.internals["r4"][0]
    assert np.max(np.abs(r4)) > 0.1  # the limit acts
    assert np.max(np.abs(r4 - exact)) < 0.05 * np.max(np.abs(r4))


def test_compensation_is_idle_on_an_ideal_rig():
    s = load_scenario("table1-tuned", {"simulation.t_end": 0.1})
    assert not np.any(simulate(s, "mujoco", "dsc").trace.internals["r4"])


def test_quanser_rig_keeps_the_voltage_and_torque_within_the_motor():
    s = load_scenario("quanser-rig", {"simulation.t_end": 0.5})
    r = simulate(s, "mujoco", "lqr")
    rig, tr = s.rig, r.trace
    theta_dot = tr.x[1] - tr.x[3]
    volts = np.clip(tr.rig["control"], -rig.voltage_limit, rig.voltage_limit)
    # MuJoCo's applied torque is C1·clip(V) − C2·θ̇ at each update, nothing more.
    np.testing.assert_allclose(
        tr.rig["u_applied"], rig.motor_gain * volts - rig.back_emf * theta_dot, atol=1e-9
    )
    assert np.max(np.abs(tr.rig["control"])) > rig.voltage_limit  # the DAC clamp acts


def test_mujoco_sensors_read_the_joint_state_the_rig_samples():
    """The <sensor> elements apply_rig adds measure what the loop's sensors sample."""
    plant = MujocoPlant(rig=RigParams(actuator="torque"))
    plant.reset(np.array([0.3, -0.2, 0.05, 0.4]))
    plant.set_torque(2.0)
    plant.step(37)
    mujoco.mj_forward(plant.model, plant.data)
    read = [
        float(plant.data.sensor(name).data[0])
        for name in ("theta", "alpha", "theta_dot", "alpha_dot")
    ]
    np.testing.assert_allclose(read, plant.joint_state, rtol=0, atol=1e-12)
    assert float(plant.data.sensor("hub_torque").data[0]) == pytest.approx(2.0, abs=1e-12)


def _observer_run(rig, t_end=1.0, period=1e-3):
    """MuJoCo lumped plant under a rich torque at the rig's limit; the sensors' readings."""
    plant = MujocoPlant(timestep=1e-4, rig=rig)
    eta0 = np.array([0.1, -0.02, 1.5, -0.8])  # moving: the observer starts at rest
    plant.reset(joint_to_paper(eta0))
    sensors = Sensors(rig, period, PlantParams())
    sensors.reset(plant.joint_state)
    true, est = [], []
    for k in range(int(round(t_end / period))):
        command = 8.0 * math.sin(7.0 * k * period) + (3.0 if (k // 150) % 2 else -3.0)
        plant.set_torque(command)
        plant.step(int(round(period / 1e-4)))
        true.append(plant.joint_state[2:])
        est.append(sensors.sample(plant.joint_state, command)[2:])
    return np.array(true), np.array(est)


def test_observer_with_exact_readings_converges_to_the_true_rates():
    """Exact model (MuJoCo's lumped plant is eq. 8 to 1e-9), exact readings: the Kalman
    filter's error decays to MuJoCo's own step error, from rest, through the 5 N·m clamp."""
    rig = RigParams(actuator="torque", torque_limit=5.0, velocity="observer")
    true, est = _observer_run(rig, t_end=2.0)
    assert np.abs(est[0] - true[0]).max() > 0.1  # it starts at rest, the arm does not
    assert np.abs(est[-500:] - true[-500:]).max() < 1e-5


def test_observer_beats_the_high_pass_filter_on_quantized_noisy_readings():
    """The rig's encoder, gauge quantum and noise: the observer's rate error is a fraction
    of the high-pass filter's (its lag and its differentiated quantization)."""
    errors = {}
    for velocity in ("hpf", "observer"):
        rig = RigParams(
            actuator="torque",
            torque_limit=5.0,
            velocity=velocity,
            encoder_counts=4096,
            gauge_resolution=1.85e-5,
            gauge_noise=5.5e-5,
        )
        true, est = _observer_run(rig)
        errors[velocity] = np.sqrt(np.mean((est[300:] - true[300:]) ** 2, axis=0))
    assert (errors["observer"] < 0.5 * errors["hpf"]).all(), errors


def test_the_observer_needs_the_model():
    with pytest.raises(ParameterError, match="needs the controller's model"):
        Sensors(RigParams(velocity="observer"), 1e-3)


@pytest.mark.parametrize("failure", ["raises", "not finite"])
def test_an_observer_without_a_stabilizing_gain_is_a_one_line_parameter_error(monkeypatch, failure):
    # Whether scipy's solver fails on extreme noise settings depends on the machine's
    # rounding (the Riccati equation is solvable in exact arithmetic whenever the readings
    # make the model detectable), so its two ways of failing are made to happen here.
    from slfm_mujoco.plant import sensors

    def solver(*args):
        if failure == "raises":
            raise np.linalg.LinAlgError("failed to find a finite solution")
        return np.full((4, 4), np.nan)

    monkeypatch.setattr(sensors, "solve_discrete_are", solver)
    rig = RigParams(velocity="observer", observer_torque=1e3, observer_accel=0.0)
    with pytest.raises(ParameterError, match="no stabilizing solution .* raise observer_accel"):
        Sensors(rig, 0.1, PlantParams())
