"""The N-segment beam plant: convergence to Euler–Bernoulli, stability, coordinates."""

import importlib.util
import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.outputs.comparisons import beam_frequency_figure
from slfm_mujoco.plant.beam import (
    CONTROL_PERIOD,
    TIMESTEP_SAFETY,
    BeamParams,
    BeamPlant,
    build_beam_model,
    default_timestep,
    frequency_table,
    hinge_positions,
    natural_frequencies,
    stable_timestep,
)
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.sim.open_loop import open_loop_beam_vs_lumped

BEAM = BeamParams.from_plant()  # Table 1: ρA = 3 J_l/L³, EI = K_s L/3
X0 = np.array([0.2, 0.1, 0.15, 0.05])  # Table 1 initial state


def clamped(segments: int) -> mujoco.MjModel:
    return build_beam_model(BEAM, segments=segments, clamp_hub=True)


def frequency_errors(segments: int) -> np.ndarray:
    """Relative errors (3,) of the first three clamped frequencies against Euler–Bernoulli."""
    exact = np.array([BEAM.clamped_frequency(n) for n in (1, 2, 3)])
    return natural_frequencies(clamped(segments))[:3] / exact - 1.0


def test_static_calibration_keeps_lumped_inertia_and_stiffness():
    p = PlantParams()
    assert BEAM.j_l == pytest.approx(p.j_l, rel=1e-14)
    assert BEAM.k_s == pytest.approx(p.k_s, rel=1e-14)
    assert BEAM.mass == pytest.approx(3 * p.j_l / p.link_length**2)
    assert BEAM.to_plant(p) == p.replace(j_l=BEAM.j_l, k_s=BEAM.k_s)
    # What the static match leaves unmatched: the first clamped mode is 17 % above √(K_s/J_l).
    ratio = BEAM.clamped_frequency(1) / math.sqrt(p.k_s / p.j_l)
    assert ratio == pytest.approx(1.8751041**2 / 3.0, rel=1e-7)


def test_first_mode_calibration_matches_lumped_frequency():
    p = PlantParams()
    beam = BeamParams.from_plant(p, match="first_mode")
    assert beam.clamped_frequency(1) == pytest.approx(math.sqrt(p.k_s / p.j_l), rel=1e-12)
    assert beam.j_l == pytest.approx(p.j_l)
    with pytest.raises(ParameterError, match="^match must be one of 'static', 'first_mode'"):
        BeamParams.from_plant(p, match="dynamic")


def test_model_structure_and_mass_distribution():
    n = 7
    plant = BeamPlant(segments=n)
    m, d = plant.model, plant.data
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)]
    assert names == ["hub"] + [f"seg_{i}" for i in range(1, n + 1)]
    assert m.nu == 1 and mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tip") >= 0
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    cameras = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_CAMERA, c) for c in range(m.ncam)}
    assert cameras == {"top", "perspective"}
    body = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"seg_{i}") for i in range(1, n + 1)]
    np.testing.assert_allclose(d.xpos[body, 0], hinge_positions(BEAM, n), atol=1e-15)
    np.testing.assert_allclose(plant.tip_position, [BEAM.length, 0, 0], atol=1e-15)
    hub_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "hub")
    beam_mass = m.body_subtreemass[hub_body] - m.body_mass[hub_body]
    assert beam_mass == pytest.approx(BEAM.mass, rel=1e-12)
    mass = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, mass)
    # Rigid pieces with their own rotary inertia give exactly ∫ ρA x² dx = ρA L³/3 = J_l.
    assert mass[0, 0] == pytest.approx(PlantParams().j_eq + BEAM.j_l, rel=1e-12)
    assert m.dof_damping[0] == pytest.approx(PlantParams().b_eq)
    np.testing.assert_allclose(m.jnt_stiffness[1:], BEAM.ei / (BEAM.length / n), rtol=1e-14)


def test_clamped_frequencies_converge_at_second_order():
    """Modes 1-3 against β_nL = 1.8751, 4.6941, 7.8548; observed order in [1.9, 2.1]."""
    errors = {n: frequency_errors(n) for n in (10, 20, 40)}
    assert abs(errors[10][0]) < 5e-3  # 0.23 % measured
    for coarse, fine in ((10, 20), (20, 40)):
        order = np.log2(np.abs(errors[coarse]) / np.abs(errors[fine]))
        assert np.all((order > 1.9) & (order < 2.1)), order


def static_tip_deflection(segments: int, load: float) -> float:
    """Linear static tip deflection [m] under a lateral tip force: J K⁻¹ Jᵀ P at q = 0."""
    m = clamped(segments)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jac, None, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tip"))
    stiff = np.zeros((m.nv, m.nv))
    eps = 1e-6
    for i in range(m.nv):
        for sign in (1.0, -1.0):
            d.qpos[:] = 0.0
            d.qpos[i] = sign * eps
            mujoco.mj_forward(m, d)
            stiff[:, i] -= sign * d.qfrc_passive / (2 * eps)
    return float(jac[1] @ np.linalg.solve(stiff, jac[1] * load))


@pytest.mark.parametrize("segments", [5, 20])
def test_static_tip_deflection_matches_cantilever(segments):
    """Midpoint hinges give P L³/(3EI) (1 − 1/(4N²)): tolerance 0.3/N² (1.2 %, 0.075 %)."""
    load = 0.1
    exact = load * BEAM.length**3 / (3 * BEAM.ei)
    rel = static_tip_deflection(segments, load) / exact - 1.0
    assert abs(rel) <= 0.3 / segments**2
    assert rel == pytest.approx(-0.25 / segments**2, rel=1e-5)


def test_stable_timestep_is_rk4_limit_of_fastest_mode_and_scales_as_one_over_n2():
    limits = {}
    for n in (10, 20):
        m = clamped(n)
        limits[n] = stable_timestep(m)
        assert limits[n] == pytest.approx(2 * math.sqrt(2) / natural_frequencies(m)[-1], rel=3e-3)
    assert limits[10] / limits[20] == pytest.approx(4.0, rel=0.01)


def test_simulation_blows_up_just_above_the_limit():
    m = clamped(10)
    limit = stable_timestep(m)
    growth = {}
    for factor in (0.98, 1.02):
        m.opt.timestep = factor * limit
        d = mujoco.MjData(m)
        d.qpos[:] = 1e-6 * np.cos(np.arange(m.nq))
        mujoco.mj_step(m, d, nstep=20000)
        growth[factor] = np.abs(d.qpos).max() / 1e-6
    assert growth[0.98] < 10.0
    assert growth[1.02] > 1e3


@pytest.mark.parametrize("segments", [1, 5, 10, 20, 40])
def test_default_timestep_is_stable_and_divides_control_period(segments):
    dt = default_timestep(segments)
    model = build_beam_model(segments=segments)
    assert model.opt.timestep == dt
    ratio = CONTROL_PERIOD / dt
    assert ratio == pytest.approx(round(ratio), abs=1e-9)
    assert dt * TIMESTEP_SAFETY <= stable_timestep(model)


def test_no_warning_under_random_torques():
    plant = BeamPlant(segments=10)
    rng = np.random.default_rng(6)
    per_control = round(CONTROL_PERIOD / plant.timestep)
    plant.reset(X0)
    for u in rng.uniform(-2.0, 2.0, size=2000):  # 2 s, one torque per 1 ms
        plant.set_torque(u)
        plant.step(per_control)
    assert plant.time == pytest.approx(2.0)
    assert plant.warnings() == 0
    assert np.all(np.isfinite(plant.x)) and abs(plant.x[2]) < 0.5


@pytest.mark.parametrize("x0", [X0, (0.3, -1.0, 0.8, 2.0), (7.0, 0.0, -1.2, -3.0), (0, 0, 0, 0)])
def test_reset_reads_back_paper_state(x0):
    plant = BeamPlant(segments=10)
    plant.reset(np.asarray(x0, dtype=float))
    np.testing.assert_allclose(plant.x, x0, rtol=0, atol=1e-12)
    theta, x3, theta_dot, x4 = plant.joint_state
    assert theta == pytest.approx(x0[0] - x0[2]) and theta_dot == pytest.approx(x0[1] - x0[3])
    # The shape is the static tip-load shape: hinge rotations ∝ L − x_i.
    arm = BEAM.length - hinge_positions(BEAM, 10)
    phi = plant.segment_angles
    np.testing.assert_allclose(phi * arm[0], arm * phi[0], rtol=0, atol=1e-15)


def test_x_agrees_with_mujoco_kinematics_after_steps():
    plant = BeamPlant(segments=8)
    plant.reset(X0)
    plant.set_torque(0.3)
    plant.step(3000)
    m, d = plant.model, plant.data
    x = plant.x
    mujoco.mj_forward(m, d)  # refresh site_xpos, which lags qpos after mj_step
    tip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tip")
    pos = d.site_xpos[tip]
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jac, None, tip)
    vel = jac @ d.qvel
    np.testing.assert_allclose(plant.tip_position, pos, atol=1e-14)
    angle = math.atan2(pos[1], pos[0])
    assert math.remainder(x[0] - angle, 2 * math.pi) == pytest.approx(0.0, abs=1e-13)
    assert x[1] == pytest.approx(
        (pos[0] * vel[1] - pos[1] * vel[0]) / (pos[:2] @ pos[:2]), rel=1e-12
    )
    assert x[0] - x[2] == pytest.approx(d.qpos[0], abs=1e-15)  # x3 = x1 − θ
    assert x[1] - x[3] == pytest.approx(d.qvel[0], abs=1e-14)


def test_acceleration_disturbance_is_mass_matrix_times_shape_acceleration():
    plant = BeamPlant(segments=10)
    plant.reset()
    plant.set_acceleration_disturbance(0.3, 0.1)
    mujoco.mj_forward(plant.model, plant.data)  # at rest: qacc = M⁻¹ M q̈_d
    np.testing.assert_allclose(plant.data.qacc[0], 0.2, rtol=1e-12)
    np.testing.assert_allclose(plant.data.qacc[1:], 0.1 * plant.shape, rtol=1e-9)
    plant.step(1)
    x = plant.x
    assert x[1] / plant.timestep == pytest.approx(0.3, rel=1e-3)
    assert x[3] / plant.timestep == pytest.approx(0.1, rel=1e-2)


def test_open_loop_beam_is_close_to_but_not_the_lumped_plant():
    report = open_loop_beam_vs_lumped(segments=10, duration=2.0)
    assert report["lumped_reduced"]["max_x1"] < 1e-9
    assert 1e-4 < report["beam_lumped"]["max_x1"] < 0.02
    assert report["beam_lumped"]["rms_x1"] < report["beam_lumped"]["max_x1"]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"ei": -1.0}, "ei must be > 0, got -1"),
        ({"rho_a": 0.0}, "rho_a must be > 0, got 0"),
        ({"length": float("nan")}, "length must be a finite number, got nan"),
        ({"length": "long"}, "length must be a finite number, got 'long'"),
    ],
)
def test_bad_beam_parameters(kwargs, message):
    with pytest.raises(ParameterError) as err:
        BeamParams(**kwargs)
    assert str(err.value) == message


@pytest.mark.parametrize("segments", [0, -3, 2.5, True, "10", 65, 100_000])
def test_bad_segment_count(segments):
    with pytest.raises(ParameterError, match=r"^segments must be an integer in \[1, 64\], got "):
        BeamPlant(segments=segments)


def test_bad_timestep_and_integrator():
    with pytest.raises(ParameterError, match=r"^timestep must be > 0, got -0.0001$"):
        BeamPlant(segments=3, timestep=-1e-4)
    with pytest.raises(SlfmError, match=r"^integrator must be one of 'euler', 'rk4'"):
        BeamPlant(segments=3, integrator="leapfrog")


def test_timestep_above_stable_limit_is_refused_with_the_limit():
    with pytest.raises(ParameterError) as err:
        BeamPlant(segments=20, timestep=2e-4)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(
        "timestep 0.0002 s is above the stable limit 0.000151 s of the 20-segment beam with rk4"
    )
    BeamPlant(segments=20, timestep=1.5e-4)  # just below: accepted


def test_bad_reset_state():
    plant = BeamPlant(segments=4)
    with pytest.raises(SlfmError, match=r"^x0 must be 4 finite numbers"):
        plant.reset(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(SlfmError, match=r"^\|x3\| = 3.5 rad is beyond the largest tip deflection"):
        plant.reset(np.array([0.0, 0.0, 3.5, 0.0]))


def test_cli_beam_frequencies(capsys):
    assert main(["beam-frequencies", "--segments", "5", "10", "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert table["segments"] == [5, 10] and table["default_timestep"] == [1e-4, 1e-4]
    assert abs(table["errors"][1][0]) < 5e-3
    for argv, message in (
        (["--segments", "0"], "segments must be an integer in [1, 64], got 0"),
        (["--modes", "5"], "modes must be an integer in 1..4, got 5"),
        (["--set", "plant.k_s=-1"], "k_s must be a number in [1e-06, 1e+06], got -1.0"),
    ):
        assert main(["beam-frequencies", *argv]) == 2
        err = capsys.readouterr().err
        assert err == f"slfm beam-frequencies: error: {message}\n"


def test_frequency_script_writes_figure(tmp_path, capsys):
    path = Path(__file__).resolve().parents[2] / "scripts" / "beam_frequencies.py"
    spec = importlib.util.spec_from_file_location("beam_frequencies", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out = tmp_path / "freq.png"
    assert script.main([str(out), "--segments", "2", "5", "10"]) == 0
    assert out.stat().st_size > 10_000
    assert "wrote" in capsys.readouterr().out
    table = frequency_table(BEAM, (2, 5, 10))
    fig = beam_frequency_figure(table)
    ax_w, ax_e = fig.axes
    assert ax_e.get_xscale() == ax_e.get_yscale() == "log"
    assert "[rad/s]" in ax_w.get_ylabel() and "[–]" in ax_e.get_xlabel()
    assert len(ax_e.get_lines()) == 4  # three modes and the slope −2 guide
    assert script.main([str(out), "--segments", "0"]) == 2
