"""The MJCF file, the parameter defaults and the compiled model agree."""

import copy
import dataclasses
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.plant.model import build_model, model_path
from slfm_mujoco.plant.mujoco_plant import MujocoPlant
from slfm_mujoco.plant.params import PlantParams


def _mass_matrix(model, data):
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass)
    return mass


def test_every_element_named():
    root = ET.parse(model_path("slfm.xml")).getroot()
    for section in ("worldbody", "actuator", "asset"):  # not <default>, whose geoms are classes
        for el in root.find(section).iter():
            if el.tag in ("body", "joint", "geom", "site", "motor", "material"):
                assert el.get("name"), f"unnamed <{el.tag}> in slfm.xml"
    scene = ET.parse(model_path("scene.xml")).getroot()
    cameras = [c.get("name") for c in scene.iter("camera")]
    assert len(cameras) >= 2 and all(cameras)


def test_file_values_equal_parameter_defaults():
    """The XML as written (not rewritten by build_model) holds the Table 1 defaults."""
    p = PlantParams()
    model = mujoco.MjModel.from_xml_path(str(model_path("scene.xml")))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    hub = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "hub")
    link = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "link")
    assert model.dof_damping[model.jnt_dofadr[hub]] == pytest.approx(p.b_eq, rel=1e-12)
    assert model.dof_damping[model.jnt_dofadr[link]] == 0.0
    assert model.jnt_stiffness[link] == pytest.approx(p.k_s, rel=1e-12)
    # T = ½J_eq θ̇² + ½J_l(θ̇+α̇)²  ⇒  M = [[J_eq + J_l, J_l], [J_l, J_l]].
    expected = np.array([[p.j_eq + p.j_l, p.j_l], [p.j_l, p.j_l]])
    np.testing.assert_allclose(_mass_matrix(model, data), expected, rtol=1e-12)
    tip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip")
    assert np.linalg.norm(data.site_xpos[tip][:2]) == pytest.approx(p.link_length)
    # The compiled file and the model built from the defaults are the same plant.
    built = build_model(p, timestep=model.opt.timestep)
    built_data = mujoco.MjData(built)
    mujoco.mj_forward(built, built_data)
    np.testing.assert_allclose(_mass_matrix(built, built_data), expected, rtol=1e-12)


def test_visual_geoms_carry_no_mass():
    model = build_model()
    assert np.all(model.geom_contype == 0) and np.all(model.geom_conaffinity == 0)
    body_mass_from_geoms = mujoco.MjSpec.from_file(str(model_path("slfm.xml")))
    assert body_mass_from_geoms.compiler.inertiafromgeom == 0  # explicit <inertial> only


@pytest.mark.parametrize(
    "field,value",
    [("k_s", 3.0), ("j_l", 0.05), ("j_eq", 0.02), ("b_eq", 0.0), ("link_length", 0.8)],
)
def test_any_parameter_can_be_overridden(field, value):
    p = PlantParams().replace(**{field: value})
    model = build_model(p)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    expected = np.array([[p.j_eq + p.j_l, p.j_l], [p.j_l, p.j_l]])
    np.testing.assert_allclose(_mass_matrix(model, data), expected, rtol=1e-12)
    assert model.jnt_stiffness[1] == pytest.approx(p.k_s)
    assert model.dof_damping[0] == pytest.approx(p.b_eq)


def test_gravity_does_no_work():
    """Horizontal plane (Assumption 4): the bias force is zero at any pose at rest."""
    plant = MujocoPlant()
    for x0 in ([0.7, 0.0, 0.3, 0.0], [-2.0, 0.0, -0.2, 0.0]):
        plant.reset(np.array(x0))
        mujoco.mj_forward(plant.model, plant.data)
        np.testing.assert_allclose(plant.data.qfrc_bias, 0.0, atol=1e-14)


def test_no_warnings_under_random_torques():
    plant = MujocoPlant()
    rng = np.random.default_rng(0)
    steps_per_hold = 10
    for _ in range(int(2.0 / plant.timestep) // steps_per_hold):
        plant.set_torque(rng.uniform(-2.0, 2.0))
        plant.step(steps_per_hold)
    assert plant.time == pytest.approx(2.0)
    assert plant.warnings() == 0
    assert np.all(np.isfinite(plant.x))


def test_missing_and_malformed_model(tmp_path):
    with pytest.raises(SlfmError, match="does not exist"):
        build_model(path=tmp_path / "nope.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody>")
    with pytest.raises(SlfmError, match="cannot parse MJCF"):
        build_model(path=bad)
    other = tmp_path / "other.xml"
    other.write_text(
        "<mujoco><worldbody><body><joint/><geom size='1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(SlfmError, match="must name joints"):
        build_model(path=other)


def test_params_are_one_source_of_truth():
    names = [f.name for f in dataclasses.fields(PlantParams)]
    assert names == [
        "b_eq",
        "j_eq",
        "j_l",
        "k_s",
        "link_length",
        "friction",
        "breakaway",
        "hub_bias",
    ]


def _model_arrays(model) -> dict:
    """Every array of an MjModel, ``opt`` and ``stat`` included, by name."""
    out = {n: getattr(model, n) for n in dir(model) if not n.startswith("_")}
    out = {n: v for n, v in out.items() if isinstance(v, np.ndarray)}
    for sub in ("opt", "stat"):
        obj = getattr(model, sub)
        for n in dir(obj):
            v = getattr(obj, n)
            if not n.startswith("_") and isinstance(v, float | int | np.ndarray):
                out[f"{sub}.{n}"] = np.asarray(v)
    return out


RIGS = [
    {},
    {"link_damping": 0.03},
    {"actuator": "torque", "torque_limit": 5.0, "link_damping": 0.01},
    {"actuator": "dc_motor"},
]


@pytest.mark.parametrize("rig", RIGS, ids=["ideal", "damped", "torque", "dc_motor"])
@pytest.mark.parametrize("integrator", ["rk4", "implicitfast"])
def test_written_model_equals_compiled(rig, integrator):
    """A compiled copy with K_s, J_l, J_eq, B_eq, B_l written is the compiled MJCF, exactly.

    Every array of the model (body_mass, body_inertia, jnt_stiffness, dof_damping,
    dof_armature, the invweights, dof_M0, stat.meaninertia, ...) for random draws, one
    template reused across them, and a simulation of a second from both bit-identical.
    """
    from slfm_mujoco.plant.model import lumped_model
    from slfm_mujoco.plant.rig import RigParams

    rig = RigParams(**rig)
    rng = np.random.default_rng(7)
    for _ in range(4):
        f = rng.uniform(0.5, 1.5, 4)
        p = PlantParams(
            b_eq=0.6153 * f[0], j_eq=0.0156 * f[1], j_l=0.0312 * f[2], k_s=7.7886 * f[3]
        )
        compiled = build_model(p, 2e-4, integrator, rig=rig)
        written = lumped_model(p, 2e-4, integrator, rig=rig)
        want, got = _model_arrays(compiled), _model_arrays(written)
        assert want.keys() == got.keys()
        for name in want:
            np.testing.assert_array_equal(got[name], want[name], err_msg=name)
        a = MujocoPlant(p, model=compiled, rig=rig)
        b = MujocoPlant(p, model=written, rig=rig)
        for plant in (a, b):
            plant.reset(np.array([0.1, 0.0, 0.02, -0.1]))
            for k in range(50):
                plant.set_torque(np.sin(0.1 * k))
                plant.step(100)
        np.testing.assert_array_equal(b.x, a.x)
        assert b.applied_torque() == a.applied_torque()


def test_written_model_of_another_geometry_compiles():
    """A new link length is a new template: the geometry (positions, sizes) is the compiled one."""
    from slfm_mujoco.plant.model import lumped_model

    for length in (0.5, 0.8, 0.5):
        p = PlantParams(link_length=length, j_l=0.04)
        want, got = _model_arrays(build_model(p)), _model_arrays(lumped_model(p))
        for name in ("site_pos", "geom_size", "geom_pos", "body_ipos", "body_mass"):
            np.testing.assert_array_equal(got[name], want[name], err_msg=name)


OFF = mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT


def _stepped(model: mujoco.MjModel, steps: int = 3000) -> np.ndarray:
    """qpos, qvel after ``steps`` steps from a deflected state under a varying torque."""
    data = mujoco.MjData(model)
    data.qpos[:] = 0.3 * np.linspace(1.0, -0.5, model.nq)
    out = []
    for i in range(steps):
        data.ctrl[0] = 2.0 * np.sin(0.01 * i)
        mujoco.mj_step(model, data)
        out.append(np.concatenate([data.qpos, data.qvel, data.sensordata]))
    return np.array(out)


@pytest.mark.parametrize("kind", ["lumped", "beam"])
def test_contact_and_constraint_stages_off_change_no_state(kind):
    """models/README.md, "Solver flags": the file switches both stages off, and a model
    with them on again steps to the very same states (nothing in it collides or is
    constrained), for the lumped model and for the beam built on the same file."""
    from slfm_mujoco.plant.beam import BeamParams, build_beam_model

    model = build_model() if kind == "lumped" else build_beam_model(BeamParams(), segments=4)
    assert model.opt.disableflags & OFF == OFF
    on = copy.deepcopy(model)
    on.opt.disableflags &= ~OFF
    with_stages = _stepped(on)
    assert np.array_equal(_stepped(model), with_stages)
    assert np.ptp(with_stages[:, 0]) > 0.1  # the hub moved
