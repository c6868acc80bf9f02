"""The MJCF model: find it, and compile it with any plant parameter overridden.

``models/slfm.xml`` holds the Table 1 values as data; :func:`build_spec` edits a
``mujoco.MjSpec`` of it so that a user can change K_s (or any field of
:class:`~slfm_mujoco.plant.params.PlantParams`) without touching XML.

Compiling costs milliseconds; a study's samples differ in numbers only, so
:func:`lumped_model` compiles one model per geometry (link length, step, integrator, rig)
and gives each sample a copy with its :data:`WRITTEN_PARAMS` written in
(:func:`write_params`), equal to what compiling gives, array for array
(tests/test_model.py).
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
from pathlib import Path

import mujoco
import numpy as np

from slfm_mujoco.checks import check_choice, check_positive
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.plant.params import INTEGRATOR_NAMES, PlantParams
from slfm_mujoco.plant.rig import RigParams

SENSORS = {
    "theta": ("jointpos", "hub"),
    "theta_dot": ("jointvel", "hub"),
    "alpha": ("jointpos", "link"),
    "alpha_dot": ("jointvel", "link"),
    "hub_torque": ("actuatorfrc", "motor"),
}
"""MuJoCo ``<sensor>`` elements added by :func:`apply_rig`: name → (type, object); those
of the joint ``link`` only where it exists (not on the beam)."""

INTEGRATORS = {
    name: getattr(mujoco.mjtIntegrator, f"mjINT_{name.upper()}") for name in INTEGRATOR_NAMES
}
"""Integrator names accepted by :func:`build_model` (lower case) → MuJoCo's enum."""

DEFAULT_TIMESTEP = 1e-4
"""Default physics step [s]; see models/README.md for the choice."""

DEFAULT_INTEGRATOR = "rk4"

MUJOCO_LOG = logging.getLogger("slfm_mujoco.mujoco")
"""Where MuJoCo's warnings go (silent unless the application configures logging)."""
MUJOCO_LOG.addHandler(logging.NullHandler())


def route_mujoco_warnings() -> None:
    """Send MuJoCo's warnings to :data:`MUJOCO_LOG` instead of ``./MUJOCO_LOG.TXT``.

    MuJoCo's default handler appends every warning to ``MUJOCO_LOG.TXT`` in the current
    directory. The package's model builders and
    :class:`~slfm_mujoco.plant.mujoco_plant.MujocoPlant` call this, so a run leaves no such
    file; the count of warnings stays in ``MjData.warning`` (``plant.warnings()``) and the
    loop's monitor reports a divergence.
    """
    mujoco.set_mju_user_warning(MUJOCO_LOG.warning)


def model_path(name: str = "scene.xml") -> Path:
    """Return the path of a packaged model file, or raise if it cannot be found.

    Looks in ``slfm_mujoco/models`` (installed wheel) and then in the source tree's
    top-level ``models/`` (editable install or checkout).
    """
    package = Path(__file__).resolve().parent.parent
    for folder in (package / "models", package.parent / "models"):
        candidate = folder / name
        if candidate.is_file():
            return candidate
    searched = f"{package / 'models'} or {package.parent / 'models'}"
    raise SlfmError(f"model file {name!r} not found in {searched}")


def load_spec(path: str | Path | None = None) -> mujoco.MjSpec:
    """Parse an MJCF file into an MjSpec, with a one-line error for a missing or bad file."""
    path = Path(path) if path is not None else model_path()
    if not path.is_file():
        raise SlfmError(f"model path {str(path)!r} does not exist or is not a file")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # MuJoCo raises ValueError with a multi-line message
        first = " ".join(str(exc).split()) or type(exc).__name__
        raise SlfmError(f"cannot parse MJCF {str(path)!r}: {first}") from None


def apply_params(spec: mujoco.MjSpec, params: PlantParams) -> mujoco.MjSpec:
    """Write the plant parameters into a spec of the lumped model (in place, returned).

    The link is a uniform rod of length L: mass 3 J_l/L², centre of mass at L/2, inertia
    about its centre J_l/4, so that its inertia about the hub axis is exactly J_l.
    """
    hub_joint, link_joint = spec.joint("hub"), spec.joint("link")
    hub, link, tip = spec.body("hub"), spec.body("link"), spec.site("tip")
    if None in (hub_joint, link_joint, hub, link, tip):
        raise SlfmError(
            "MJCF model must name joints 'hub' and 'link', bodies 'hub' and 'link', site 'tip'"
        )
    hub_joint.damping = [params.b_eq, 0.0, 0.0]
    link_joint.stiffness = [params.k_s, 0.0, 0.0]
    link_joint.damping = [0.0, 0.0, 0.0]
    hub.inertia = [params.j_eq / 2, params.j_eq / 2, params.j_eq]
    length = params.link_length
    izz_centre = params.j_l / 4.0
    link.mass = 3.0 * params.j_l / length**2
    link.ipos = [length / 2, 0.0, 0.0]
    link.inertia = [izz_centre / 100.0, izz_centre, izz_centre]
    tip.pos = [length, 0.0, 0.0]
    for name, half, pos in (("link_bar", length / 2, length / 2), ("tip_mass", None, length)):
        geom = spec.geom(name)
        if geom is None:
            continue
        if half is not None:
            geom.size = [half, geom.size[1], geom.size[2]]
        geom.pos = [pos, 0.0, 0.0]
    return spec


def link_damping(params: PlantParams, zeta: float) -> float:
    """B_l = 2 ζ √(K_s J_l) [N·m·s/rad], the link hinge damping of damping ratio ζ.

    ζ is that of the clamped-hub mode J_l α̈ + B_l α̇ + K_s α = 0.
    """
    return 2.0 * zeta * math.sqrt(params.k_s * params.j_l)


def apply_rig(spec: mujoco.MjSpec, rig: RigParams, params: PlantParams) -> mujoco.MjSpec:
    """Write the rig's actuator, link damping and sensors into a spec (in place, returned).

    - ``ideal``: the motor as in the file, τ = u, unlimited.
    - ``torque``: the motor with ``ctrlrange`` and ``forcerange`` ±τ_max.
    - ``dc_motor``: a general actuator, control V [V] clamped to ±V_max, gain C1 and
      affine bias −C2·(actuator velocity), so MuJoCo applies τ = C1 V − C2 θ̇ itself,
      back-EMF included. The joint ``hub`` keeps ``damping`` = B_eq: B_eq is the
      mechanical viscous friction only (Quanser's B_eq = 0.015 N·m·s/rad is, SRV02
      manual), the electrical damping C2 comes from the actuator; nothing is counted twice.
    - the joint ``link`` (lumped model only) gets :func:`link_damping` of ζ_l.
    - :data:`SENSORS`.
    """
    motor = spec.actuator("motor")
    if motor is None or spec.joint("hub") is None:
        raise SlfmError("MJCF model must name a joint 'hub' and an actuator 'motor'")
    if rig.actuator == "torque":
        limit = [-rig.torque_limit, rig.torque_limit]
        motor.ctrllimited = motor.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        motor.ctrlrange, motor.forcerange = limit, limit
    elif rig.actuator == "dc_motor":
        motor.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        motor.gainprm[0] = rig.motor_gain
        motor.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        motor.biasprm[:3] = [0.0, 0.0, -rig.back_emf]
        motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        motor.ctrlrange = [-rig.voltage_limit, rig.voltage_limit]
    link = spec.joint("link")
    if link is not None:
        link.damping = [link_damping(params, rig.link_damping), 0.0, 0.0]
    for name, (kind, target) in SENSORS.items():
        if target == "link" and link is None:
            continue
        objtype = (
            mujoco.mjtObj.mjOBJ_ACTUATOR if kind == "actuatorfrc" else mujoco.mjtObj.mjOBJ_JOINT
        )
        spec.add_sensor(
            name=name,
            type=getattr(mujoco.mjtSensor, f"mjSENS_{kind.upper()}"),
            objtype=objtype,
            objname=target,
        )
    return spec


def build_spec(
    params: PlantParams | None = None,
    timestep: float = DEFAULT_TIMESTEP,
    integrator: str = DEFAULT_INTEGRATOR,
    path: str | Path | None = None,
    rig: RigParams | None = None,
) -> mujoco.MjSpec:
    """The scene's MjSpec with parameters, rig (ideal default), step [s], integrator applied."""
    params = params if params is not None else PlantParams()
    timestep = check_positive("timestep", timestep)
    key = check_choice("integrator", str(integrator).lower(), INTEGRATORS)
    spec = apply_rig(
        apply_params(load_spec(path), params), rig if rig is not None else RigParams(), params
    )
    spec.option.timestep = timestep
    spec.option.integrator = INTEGRATORS[key]
    return spec


def build_model(
    params: PlantParams | None = None,
    timestep: float = DEFAULT_TIMESTEP,
    integrator: str = DEFAULT_INTEGRATOR,
    path: str | Path | None = None,
    rig: RigParams | None = None,
) -> mujoco.MjModel:
    """Compile the scene with parameters, rig, time step [s] and integrator applied."""
    route_mujoco_warnings()
    spec = build_spec(params, timestep, integrator, path, rig)
    try:
        return spec.compile()
    except Exception as exc:
        first = " ".join(str(exc).split()) or type(exc).__name__
        raise SlfmError(f"cannot compile MJCF: {first}") from None


WRITTEN_PARAMS = ("b_eq", "j_eq", "j_l", "k_s")
"""The :class:`PlantParams` fields :func:`write_params` writes into a compiled model (with
the rig's link damping); the others either are not in the model (the hub's friction and
bias, ``plant/friction.py``) or are its geometry (``link_length``: the bodies', geoms' and
site's positions), which takes a compile."""

TEMPLATE_CACHE = 8
"""Compiled models :func:`lumped_model` keeps, one per geometry (oldest dropped first)."""
_TEMPLATES: dict[tuple, mujoco.MjModel] = {}


def write_params(model: mujoco.MjModel, params: PlantParams, rig: RigParams) -> mujoco.MjModel:
    """Write :data:`WRITTEN_PARAMS` and B_l into a compiled lumped model (in place, returned).

    The same numbers :func:`apply_params` and :func:`apply_rig` give the spec (``hub``'s
    damping B_eq and inertia, ``link``'s stiffness K_s, damping B_l, mass 3 J_l/L² and
    inertia), then the constants the compiler derives from them: ``mj_setConst`` (the
    invweights, ``dof_M0``, ``body_subtreemass``, ...) and the two statistics it does not
    set, ``stat.meanmass`` (the mean body mass, world excluded) and ``stat.meaninertia``
    (tr M(qpos0)/nv), as the compiler computes them. ``model`` must have been compiled
    from ``models/slfm.xml`` with ``params.link_length`` and the same rig apart from
    ``link_damping``.
    """
    joint = {n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ("hub", "link")}
    body = {n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in ("hub", "link")}
    if min(*joint.values(), *body.values()) < 0:
        raise SlfmError("model must name joints and bodies 'hub' and 'link'")
    model.dof_damping[model.jnt_dofadr[joint["hub"]]] = params.b_eq
    model.jnt_stiffness[joint["link"]] = params.k_s
    model.dof_damping[model.jnt_dofadr[joint["link"]]] = link_damping(params, rig.link_damping)
    model.body_inertia[body["hub"]] = [params.j_eq / 2, params.j_eq / 2, params.j_eq]
    izz_centre = params.j_l / 4.0
    model.body_mass[body["link"]] = 3.0 * params.j_l / params.link_length**2
    model.body_inertia[body["link"]] = [izz_centre / 100.0, izz_centre, izz_centre]
    data = mujoco.MjData(model)
    mujoco.mj_setConst(model, data)
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    model.stat.meaninertia = sum(full[i, i] for i in range(model.nv)) / model.nv
    model.stat.meanmass = sum(model.body_mass[1:]) / (model.nbody - 1)
    return model


def lumped_model(
    params: PlantParams | None = None,
    timestep: float = DEFAULT_TIMESTEP,
    integrator: str = DEFAULT_INTEGRATOR,
    rig: RigParams | None = None,
) -> mujoco.MjModel:
    """:func:`build_model` of the packaged scene, made by writing into a compiled copy.

    The first call for a geometry (link length, step, integrator, rig less its link
    damping) compiles it (:func:`build_model`, its checks and errors); every call returns
    a new copy of that model with ``params`` written in (:func:`write_params`): about 0.1
    ms instead of a compile's 5 ms or more. A study that varies the geometry compiles per
    sample, as before.
    """
    params = params if params is not None else PlantParams()
    rig = rig if rig is not None else RigParams()
    key = (
        params.link_length,
        timestep,
        str(integrator).lower(),
        dataclasses.replace(rig, link_damping=0.0),
    )
    template = _TEMPLATES.get(key)
    if template is None:
        template = build_model(params, timestep, integrator, rig=rig)
        if len(_TEMPLATES) >= TEMPLATE_CACHE:
            _TEMPLATES.pop(next(iter(_TEMPLATES)))
        _TEMPLATES[key] = template
    return write_params(copy.copy(template), params, rig)


def hub_torque_address(model: mujoco.MjModel) -> int:
    """Address in ``sensordata`` of the ``hub_torque`` sensor (raise if it is missing)."""
    sensor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "hub_torque")
    if sensor < 0:
        raise SlfmError("model must have the actuatorfrc sensor 'hub_torque' (model.apply_rig)")
    return int(model.sensor_adr[sensor])
