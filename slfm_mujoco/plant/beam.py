"""A distributed flexible link: an N-segment Euler–Bernoulli beam on the motor hub.

The lumped plant (``models/slfm.xml``) has one flexible mode by construction. Here the link
is a uniform beam (length L, flexural rigidity EI, mass per length ρA) cut into N rigid
pieces joined by hinges of stiffness EI/ℓ, ℓ = L/N, with the hinges at the midpoints of
the N equal segments (the "rigid finite element" layout: a rigid root piece of length ℓ/2
welded to the hub, N − 1 pieces of length ℓ, a tip piece of length ℓ/2). This layout is
the midpoint rule for the strain energy ∫ ½ EI w″² dx, so static deflections and natural
frequencies converge at second order in 1/N (derivation and measurements in
``slfm_mujoco/BEAM.md``; tests in ``tests/plant/test_beam.py``).

Notation (paper symbols as in :mod:`slfm_mujoco.plant.params`):

=========  ============  =============================================  ========
symbol     name          meaning                                        unit
=========  ============  =============================================  ========
L          ``length``    beam length                                    m
EI         ``ei``        flexural rigidity (in the plane of motion)     N·m²
ρA         ``rho_a``     mass per unit length                           kg/m
N          ``segments``  number of elastic hinges ``seg_1`` … ``seg_N``  –
ℓ          –             L/N, hinge spacing; hinge i at (i − ½) ℓ        m
θ          –             hub angle, joint ``hub``                       rad
φ_i        –             relative rotation of hinge ``seg_i``           rad
=========  ============  =============================================  ========

Paper coordinates for the beam (eq. 8 reinterpreted): with p = (p_x, p_y) the tip site
position in the hub's frame (origin on the hub axis, x along the undeformed beam),

    x3 = atan2(p_y, p_x)        tip deflection: the tip's angle from the hub's line
    x1 = θ + x3                 tip angle seen from the hub axis (continuous in θ)
    x4 = (p × ṗ) / |p|²         its rate (ṗ the tip velocity relative to the hub frame)
    x2 = θ̇ + x4

which reduce to the lumped plant's (θ + α, θ̇ + α̇, α, α̇) when the beam is one rigid link.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path

import mujoco
import numpy as np

from slfm_mujoco.checks import check_choice, check_positive
from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.jit import njit
from slfm_mujoco.plant.friction import HubFriction
from slfm_mujoco.plant.interface import BEAM, PlantArrays, mjdata_arrays, placeholder_arrays
from slfm_mujoco.plant.model import (
    DEFAULT_INTEGRATOR,
    INTEGRATORS,
    apply_params,
    apply_rig,
    hub_torque_address,
    load_spec,
    route_mujoco_warnings,
)
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.rig import RigParams

BETA_L = (1.875104068711961, 4.694091132974175, 7.854757438237613, 10.99554073487547)
"""β_n L of a clamped-free Euler–Bernoulli beam, roots of cos βL cosh βL = −1 (n = 1..4)."""

CONTROL_PERIOD = 1e-3
"""Control period [s] that every default physics step divides exactly."""

TIMESTEP_CHOICES = (1e-4, 5e-5, 2.5e-5, 2e-5, 1e-5, 5e-6, 2.5e-6, 2e-6, 1e-6)
"""Candidate default physics steps [s], largest first; each divides :data:`CONTROL_PERIOD`."""

TIMESTEP_SAFETY = 1.5
"""The default step is the largest choice ≤ (stable limit)/TIMESTEP_SAFETY (see BEAM.md)."""

CALIBRATIONS = ("static", "first_mode")
"""Ways of deriving a beam from lumped parameters, see :meth:`BeamParams.from_plant`."""


@dataclasses.dataclass(frozen=True)
class BeamParams:
    """Uniform Euler–Bernoulli beam, clamped to the hub at its root. Validated on construction."""

    length: float = 0.5
    """L, beam length [m] (the lumped model's drawing length)."""
    ei: float = 1.2981
    """EI, flexural rigidity [N·m²]; default K_s L/3 from Table 1 (static calibration)."""
    rho_a: float = 0.7488
    """ρA, mass per unit length [kg/m]; default 3 J_l/L³ from Table 1."""

    def __post_init__(self) -> None:
        for name in ("length", "ei", "rho_a"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))

    @classmethod
    def from_plant(cls, params: PlantParams | None = None, match: str = "static") -> BeamParams:
        """Beam of length L = ``params.link_length`` calibrated to the lumped J_l and K_s.

        Args:
            params: Lumped parameters (Table 1 defaults).
            match: ``"static"``: ρA = 3 J_l/L³ (same inertia about the hub axis) and
                EI = K_s L/3 (same static tip stiffness: a tip force P deflects the tip by
                P L³/(3EI), an angle α = τ L/(3EI) for the hub torque τ = P L).
                ``"first_mode"``: the same ρA, and EI such that the first clamped-free
                frequency (β_1 L)² √(EI/(ρA L⁴)) equals the lumped √(K_s/J_l).
        """
        p = params if params is not None else PlantParams()
        length = p.link_length
        rho_a = 3.0 * p.j_l / length**3
        if match == "static":
            ei = p.k_s * length / 3.0
        elif match == "first_mode":
            ei = (p.k_s / p.j_l) * rho_a * length**4 / BETA_L[0] ** 4
        else:
            check_choice("match", match, CALIBRATIONS)
        return cls(length=length, ei=ei, rho_a=rho_a)

    @property
    def mass(self) -> float:
        """ρA L [kg]."""
        return self.rho_a * self.length

    @property
    def j_l(self) -> float:
        """Inertia about the hub axis ρA L³/3 [kg·m²], the lumped J_l."""
        return self.rho_a * self.length**3 / 3.0

    @property
    def k_s(self) -> float:
        """Static tip stiffness 3EI/L [N·m/rad], the lumped K_s (hub torque per tip angle)."""
        return 3.0 * self.ei / self.length

    def clamped_frequency(self, n: int) -> float:
        """ω_n = (β_n L)² √(EI/(ρA L⁴)) [rad/s] of mode n = 1..4 of the clamped-free beam."""
        if not 1 <= n <= len(BETA_L):
            raise ParameterError(f"mode n must be in 1..{len(BETA_L)}, got {n}")
        return BETA_L[n - 1] ** 2 * math.sqrt(self.ei / (self.rho_a * self.length**4))

    def to_plant(self, params: PlantParams | None = None) -> PlantParams:
        """``params`` (Table 1 defaults) with J_l, K_s and L replaced by this beam's."""
        p = params if params is not None else PlantParams()
        return p.replace(j_l=self.j_l, k_s=self.k_s, link_length=self.length)


MAX_SEGMENTS = 64
"""Most beam segments N. The cost grows steeply with N: the modal analysis of
:func:`frequency_table` took about 1 s at N = 40 and 70 s at N = 100 on one core, and the
stable time step falls as 1/N² (:func:`default_timestep`: 2.5e-5 s at N = 40, 2.5e-6 s at
N = 100); the convergence study stops at N = 40."""


def check_segments(segments: object) -> int:
    """``segments`` as an int, or a one-line error unless 1 ≤ segments ≤ MAX_SEGMENTS."""
    if (
        isinstance(segments, bool)
        or not isinstance(segments, (int, np.integer))
        or not 1 <= segments <= MAX_SEGMENTS
    ):
        raise ParameterError(
            f"segments must be an integer in [1, {MAX_SEGMENTS}], got {segments!r}"
        )
    return int(segments)


def hinge_positions(beam: BeamParams, segments: int) -> np.ndarray:
    """Distances of the hinges ``seg_1`` … ``seg_N`` from the root, (i − ½) L/N [m], (N,)."""
    n = check_segments(segments)
    return (np.arange(n) + 0.5) * beam.length / n


def static_shape(beam: BeamParams, segments: int) -> np.ndarray:
    """Hinge rotations (N,) of the static shape under a tip force, scaled to unit tip angle.

    Hinge i carries the moment P (L − x_i), so φ_i ∝ L − x_i; the scale makes the
    small-angle tip deflection Σ φ_i (L − x_i)/L equal to 1 [rad].
    """
    arm = beam.length - hinge_positions(beam, segments)
    return arm * beam.length / np.sum(arm**2)


def build_beam_spec(
    beam: BeamParams | None = None,
    plant_params: PlantParams | None = None,
    segments: int = 10,
    timestep: float = 1e-4,
    integrator: str = DEFAULT_INTEGRATOR,
    clamp_hub: bool = False,
    path: str | Path | None = None,
    rig: RigParams | None = None,
) -> mujoco.MjSpec:
    """The lumped scene's MjSpec with its link body replaced by an N-segment beam.

    Args:
        beam: Beam parameters (default: calibrated from ``plant_params``, static match).
        plant_params: Hub parameters J_eq, B_eq (Table 1 defaults); J_l, K_s unused.
        segments: Number N >= 1 of elastic hinges ``seg_1`` … ``seg_N``.
        timestep: Physics step [s] (not checked against the stable limit here).
        integrator: One of :data:`slfm_mujoco.plant.model.INTEGRATORS`.
        clamp_hub: Remove the joint ``hub`` and the actuator ``motor`` (cantilever).
        path: Scene file to start from (default ``models/scene.xml``).
        rig: Actuator and sensors of the hub (:func:`~slfm_mujoco.plant.model.apply_rig`)
            and the link's damping ratio ζ_l: each hinge gets the stiffness-proportional
            damping (2ζ_l/ω_1)·EI/ℓ, ω_1 the beam's first clamped-free frequency, so mode n
            has the damping ratio ζ_l ω_n/ω_1 (BEAM.md, "Structural damping").

    Bodies: ``hub`` ⊃ ``root`` (rigid, welded, length ℓ/2) ⊃ ``seg_1`` ⊃ … ⊃ ``seg_N``;
    body ``seg_i`` has its origin and hinge ``seg_i`` at (i − ½) ℓ, length ℓ (ℓ/2 for
    ``seg_N``, which carries the site ``tip``). Every geom is visual (massless, no contact).
    """
    plant_params = plant_params if plant_params is not None else PlantParams()
    beam = beam if beam is not None else BeamParams.from_plant(plant_params)
    n = check_segments(segments)
    timestep = check_positive("timestep", timestep)
    key = check_choice("integrator", str(integrator).lower(), INTEGRATORS)
    spec = apply_params(load_spec(path), plant_params)
    spec.modelname = f"slfm beam N={n}"
    spec.option.timestep = timestep
    spec.option.integrator = INTEGRATORS[key]
    spec.delete(spec.body("link"))
    rig = rig if rig is not None else RigParams()
    if clamp_hub:
        spec.delete(spec.actuator("motor"))
        spec.delete(spec.joint("hub"))
    else:
        apply_rig(spec, rig, plant_params)
    visual = spec.find_default("visual")
    ell = beam.length / n
    stiffness = beam.ei / ell
    damping = 2.0 * rig.link_damping / beam.clamped_frequency(1) * stiffness

    def add_piece(
        parent: mujoco.MjsBody, name: str, pos: float, length: float, joint: bool
    ) -> mujoco.MjsBody:
        body = parent.add_body(name=name, pos=[pos, 0.0, 0.0])
        mass = beam.rho_a * length
        izz = mass * length**2 / 12.0  # rod about its centre; bending is about z
        body.mass = mass
        body.ipos = [length / 2, 0.0, 0.0]
        body.inertia = [izz / 100.0, izz, izz]
        body.explicitinertial = True
        if joint:
            body.add_joint(
                name=name,
                type=mujoco.mjtJoint.mjJNT_HINGE,
                axis=[0.0, 0.0, 1.0],
                stiffness=[stiffness, 0.0, 0.0],
                damping=[damping, 0.0, 0.0],
            )
        body.add_geom(
            visual,
            name=f"{name}_bar",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[length / 2, 0.008, 0.012],
            pos=[length / 2, 0.0, 0.0],
            material="link",
        )
        return body

    parent = add_piece(spec.body("hub"), "root", 0.0, ell / 2, joint=False)
    for i in range(1, n + 1):
        length = ell / 2 if i == n else ell
        parent = add_piece(parent, f"seg_{i}", ell / 2 if i == 1 else ell, length, joint=True)
    parent.add_site(name="tip", pos=[ell / 2, 0.0, 0.0], size=[0.01, 0.0, 0.0])
    parent.add_geom(
        visual,
        name="tip_mass",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[0.02, 0.0, 0.0],
        pos=[ell / 2, 0.0, 0.0],
        material="tip",
    )
    return spec


def build_beam_model(
    beam: BeamParams | None = None,
    plant_params: PlantParams | None = None,
    segments: int = 10,
    timestep: float | None = None,
    integrator: str = DEFAULT_INTEGRATOR,
    clamp_hub: bool = False,
    path: str | Path | None = None,
    rig: RigParams | None = None,
) -> mujoco.MjModel:
    """Compile :func:`build_beam_spec`, refusing a time step above the stable limit.

    Args:
        beam: Beam parameters (default: calibrated from ``plant_params``).
        plant_params: Hub parameters (Table 1 defaults).
        segments: Number N >= 1 of elastic hinges.
        timestep: Physics step [s]; ``None`` picks :func:`default_timestep`.
        integrator: One of :data:`slfm_mujoco.plant.model.INTEGRATORS`.
        clamp_hub: Cantilever (no hub joint, no motor).
        path: Scene file to start from.
        rig: Actuator, sensors and link damping (ideal by default).

    Raises:
        ParameterError: ``timestep`` above :func:`stable_timestep` for this N and integrator.
    """
    route_mujoco_warnings()
    plant_params = plant_params if plant_params is not None else PlantParams()
    beam = beam if beam is not None else BeamParams.from_plant(plant_params)
    n = check_segments(segments)
    key = str(integrator).lower()
    if timestep is not None:
        timestep = check_positive("timestep", timestep)
    rig = rig if rig is not None else RigParams()
    limit = _stable_limit(
        beam, plant_params, n, key, bool(clamp_hub), None if path is None else str(path), rig
    )
    if timestep is None:
        timestep = default_timestep_for_limit(limit)
    if timestep > limit:
        raise ParameterError(
            f"timestep {timestep:g} s is above the stable limit {limit:.3g} s of the "
            f"{n}-segment beam with {key}; use timestep <= {limit:.3g} s"
        )
    return _compile(build_beam_spec(beam, plant_params, n, timestep, key, clamp_hub, path, rig))


def stable_timestep(model: mujoco.MjModel, tol: float = 1e-6, rel: float = 2e-3) -> float:
    """Largest physics step [s] at which MuJoCo's one-step map about q = 0 is stable.

    The discrete transition matrix A(dt) = ∂(q⁺, v⁺)/∂(q, v) is formed by central
    differences of one ``mj_step`` with the model's own integrator (``mjd_transitionFD``
    does not support RK4), and dt is bisected in log dt, to a relative ``rel``, for the
    largest dt with spectral radius ≤ 1 + ``tol``; the stable end of the final bracket is
    returned. The search starts at 2/ω_max (ω_max from the symmetric K v = ω² M v), the
    limit of the semi-implicit Euler step for an undamped mode; for RK4 the limit is
    2√2/ω_max. Hinge and slide joints only (nq = nv).
    """
    if model.nq != model.nv:
        raise SlfmError("stable_timestep needs a model of hinge/slide joints only (nq = nv)")
    saved = model.opt.timestep
    data = mujoco.MjData(model)
    nv = model.nv
    eps = 1e-6
    a = np.zeros((2 * nv, 2 * nv))

    def advance(state: np.ndarray) -> np.ndarray:
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.qvel[:] = state[:nv], state[nv:]
        mujoco.mj_step(model, data)
        return np.concatenate([data.qpos, data.qvel])

    def stable(dt: float) -> bool:
        model.opt.timestep = dt
        for j in range(2 * nv):
            dx = np.zeros(2 * nv)
            dx[j] = eps
            a[:, j] = (advance(dx) - advance(-dx)) / (2 * eps)
        from scipy.linalg import eigvals

        return bool(np.max(np.abs(eigvals(a, check_finite=False))) <= 1.0 + tol)

    try:
        omega_max = float(natural_frequencies(model)[-1])
        lo = 0.9 * 2.0 / omega_max if omega_max > 0.0 else 1e-3
        while not stable(lo):
            lo /= 2.0
            if lo < 1e-12:
                raise SlfmError("no stable time step above 1e-12 s found")
        hi = 2.0 * lo
        while stable(hi):
            lo, hi = hi, 2.0 * hi
            if hi > 10.0:
                return lo
        while hi / lo > 1.0 + rel:
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if stable(mid) else (lo, mid)
        return lo
    finally:
        model.opt.timestep = saved


def default_timestep_for_limit(limit: float) -> float:
    """Largest of :data:`TIMESTEP_CHOICES` ≤ limit/:data:`TIMESTEP_SAFETY` [s]."""
    for dt in TIMESTEP_CHOICES:
        if dt * TIMESTEP_SAFETY <= limit:
            return dt
    raise ParameterError(
        f"the stable limit {limit:.3g} s is below {TIMESTEP_SAFETY:g} x the smallest default "
        f"step {TIMESTEP_CHOICES[-1]:g} s; give a timestep explicitly"
    )


def default_timestep(
    segments: int,
    beam: BeamParams | None = None,
    plant_params: PlantParams | None = None,
    integrator: str = DEFAULT_INTEGRATOR,
    rig: RigParams | None = None,
) -> float:
    """The default physics step [s] of the N-segment beam (divides the 1 ms control period)."""
    plant_params = plant_params if plant_params is not None else PlantParams()
    beam = beam if beam is not None else BeamParams.from_plant(plant_params)
    limit = _stable_limit(
        beam,
        plant_params,
        check_segments(segments),
        str(integrator).lower(),
        False,
        None,
        rig if rig is not None else RigParams(),
    )
    return default_timestep_for_limit(limit)


@functools.lru_cache(maxsize=64)
def _stable_limit(
    beam: BeamParams,
    plant_params: PlantParams,
    segments: int,
    integrator: str,
    clamp_hub: bool,
    path: str | None,
    rig: RigParams,
) -> float:
    spec = build_beam_spec(beam, plant_params, segments, 1e-4, integrator, clamp_hub, path, rig)
    return stable_timestep(_compile(spec))


def _compile(spec: mujoco.MjSpec) -> mujoco.MjModel:
    try:
        return spec.compile()
    except Exception as exc:  # MuJoCo raises ValueError with a multi-line message
        first = " ".join(str(exc).split()) or type(exc).__name__
        raise SlfmError(f"cannot compile the beam MJCF: {first}") from None


@njit
def tip_in_hub(root: float, arms, phi, phi_dot) -> tuple[float, float]:
    """(x3, x4) [rad, rad/s] of hinge angles and rates φ, φ̇ (N,) (module docstring).

    ``root`` ℓ/2 [m], ``arms`` (N,) the piece lengths after each hinge [m]; p = (p_x, p_y)
    the tip in the hub frame, ṗ its velocity there.
    """
    big_phi, big_rate = 0.0, 0.0  # absolute angle and rate of each piece in the hub frame
    px, py, vx, vy = 0.0, 0.0, 0.0, 0.0
    for i in range(arms.size):
        big_phi += phi[i]
        big_rate += phi_dot[i]
        c, s = math.cos(big_phi), math.sin(big_phi)
        px += arms[i] * c
        py += arms[i] * s
        vx -= arms[i] * big_rate * s
        vy += arms[i] * big_rate * c
    px += root
    return math.atan2(py, px), (px * vy - py * vx) / (px * px + py * py)


class BeamPlant:
    """The hub with an N-segment beam, stepped by MuJoCo, read in the paper's coordinates.

    Same interface as :class:`slfm_mujoco.plant.mujoco_plant.MujocoPlant`: ``timestep``, ``time``,
    ``reset(x0)``, ``set_torque(u)``, ``set_acceleration_disturbance(d2, d4)``, ``step(n)``,
    ``x``, ``joint_state``, ``qpos``, ``tip_position``, ``warnings()``, ``params``.

    Args:
        params: Lumped parameters; J_eq and B_eq set the hub, and J_l, K_s (and L) the
            default beam through :meth:`BeamParams.from_plant` (static calibration).
        segments: Number N >= 1 of elastic hinges.
        timestep: Physics step [s]; ``None`` picks :func:`default_timestep` for N. A step
            above the stable limit is refused with the limit named.
        integrator: One of :data:`slfm_mujoco.plant.model.INTEGRATORS`.
        beam: Beam parameters overriding the calibration from ``params``.
        rig: Actuator, sensors and link damping (ideal by default).

    The paper coordinates x are computed from qpos, qvel by the planar chain's closed-form
    kinematics (see the module docstring), so they are current after ``step`` (MuJoCo's
    ``site_xpos`` lags one step behind ``qpos`` after ``mj_step``).
    """

    def __init__(
        self,
        params: PlantParams | None = None,
        segments: int = 10,
        timestep: float | None = None,
        integrator: str = DEFAULT_INTEGRATOR,
        beam: BeamParams | None = None,
        rig: RigParams | None = None,
    ) -> None:
        self.params = params if params is not None else PlantParams()
        self.beam = beam if beam is not None else BeamParams.from_plant(self.params)
        self.segments = check_segments(segments)
        self.model = build_beam_model(
            self.beam, self.params, self.segments, timestep, integrator, rig=rig
        )
        self.data = mujoco.MjData(self.model)
        m, n = self.model, self.segments
        names = ["hub"] + [f"seg_{i}" for i in range(1, n + 1)]
        ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name) for name in names]
        self._motor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "motor")
        self._tip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tip")
        if min(ids + [self._motor, self._tip]) < 0:
            raise SlfmError(
                "beam model must have joints 'hub', 'seg_1'.., actuator 'motor', site 'tip'"
            )
        self._torque_sensor = hub_torque_address(m)
        qadr, dadr = m.jnt_qposadr[ids], m.jnt_dofadr[ids]
        self._hub_q, self._seg_q = int(qadr[0]), np.asarray(qadr[1:])
        self._hub_v, self._seg_v = int(dadr[0]), np.asarray(dadr[1:])
        ell = self.beam.length / n
        self._root = ell / 2  # rigid root piece on the hub
        self._arms = np.full(n, ell)  # (N,) lengths of the pieces after each hinge
        self._arms[-1] = ell / 2
        self.shape = static_shape(self.beam, n)
        """(N,) hinge rotations of the unit static shape used by reset and disturbances."""
        self._qacc = np.zeros(m.nv)
        self._force = np.zeros(m.nv)
        p = self.params
        self._friction = (
            HubFriction(m, self.data, self._hub_v, p.friction, p.breakaway, p.hub_bias)
            if p.hub_load
            else None
        )
        self.reset()

    @property
    def timestep(self) -> float:
        """Physics step [s]."""
        return float(self.model.opt.timestep)

    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return float(self.data.time)

    def _tip_in_hub(self, phi: np.ndarray, phi_dot: np.ndarray) -> tuple[float, float]:
        """(x3, x4) of hinge angles and rates (N,): the tip's angle from the hub line, rate."""
        return tip_in_hub(self._root, self._arms, phi, phi_dot)

    def reset(self, x0: np.ndarray | None = None, time: float = 0.0) -> None:
        """Reset to the paper-coordinate state x0 = (x1, x2, x3, x4) (zeros by default).

        The beam takes the static tip-load shape φ = s·``shape`` with the scale s found by a
        1-D root solve so that the tip deflection is exactly x3, and rates φ̇ = ṡ·``shape``
        with ṡ giving x4 exactly (x4 is linear in ṡ); the hub gets θ = x1 − x3 and
        θ̇ = x2 − x4. Reading ``x`` right after returns x0 to rounding.
        """
        mujoco.mj_resetData(self.model, self.data)
        x0 = np.zeros(4) if x0 is None else np.asarray(x0, dtype=float)
        if x0.shape != (4,) or not np.all(np.isfinite(x0)):
            raise SlfmError(f"x0 must be 4 finite numbers (x1, x2, x3, x4), got {x0.tolist()}")
        x1, x2, x3, x4 = x0
        scale = self._shape_scale(x3)
        phi = scale * self.shape
        rate = self._tip_in_hub(phi, self.shape)[1]  # x4 per unit ṡ
        self.data.qpos[self._hub_q] = x1 - x3
        self.data.qpos[self._seg_q] = phi
        self.data.qvel[self._hub_v] = x2 - x4
        self.data.qvel[self._seg_v] = (x4 / rate) * self.shape
        self.data.time = time
        mujoco.mj_forward(self.model, self.data)
        if self._friction is not None:
            self._friction.reset()

    def _shape_scale(self, x3: float) -> float:
        """Scale s of the static shape whose tip deflection is x3 [rad] (odd in x3)."""
        if x3 == 0.0:
            return 0.0
        zeros = np.zeros(self.segments)

        def deflection(s: float) -> float:
            return self._tip_in_hub(s * self.shape, zeros)[0]

        # The shape curls up for large s: bracket below the first maximum of the deflection.
        grid = np.linspace(0.0, 4.0, 201)
        values = np.array([deflection(s) for s in grid])
        top = int(np.argmax(np.diff(values) <= 0.0)) if np.any(np.diff(values) <= 0.0) else 200
        reach = values[top]
        if abs(x3) >= reach:
            raise SlfmError(
                f"|x3| = {abs(x3):g} rad is beyond the largest tip deflection of "
                f"the static shape, {reach:.3g} rad"
            )
        from scipy.optimize import brentq  # a second to import: not with the engine

        s = brentq(lambda s: deflection(s) - abs(x3), 0.0, grid[top], xtol=1e-15, rtol=1e-15)
        return math.copysign(s, x3)

    def set_torque(self, u: float) -> None:
        """Set the actuator's control u, held: torque [N·m] (voltage [V] for a ``dc_motor``)."""
        self.data.ctrl[self._motor] = u

    def applied_torque(self) -> float:
        """The torque the actuator applies now [N·m] (as ``MujocoPlant.applied_torque``)."""
        mujoco.mj_forward(self.model, self.data)
        return float(self.data.sensordata[self._torque_sensor])

    def set_disturbance(self, d: np.ndarray) -> None:
        """Apply the eq. 9 disturbances d = (d1, d2, d3, d4): d2 and d4 only.

        As the lumped MuJoCo plant does
        (:meth:`slfm_mujoco.plant.mujoco_plant.MujocoPlant.set_disturbance`).
        """
        self.set_acceleration_disturbance(d[1], d[3])

    def set_acceleration_disturbance(self, d2: float, d4: float) -> None:
        """Add the joint forces M q̈_d of the acceleration q̈_d = (d2 − d4 on θ, d4·shape on φ).

        As in the lumped plant (where q̈_d = (d2 − d4, d4) on (θ, α)): the hub accelerates by
        d2 − d4 and the beam by d4 times the unit static shape, so to first order in the
        deflection ẋ2 gains d2 and ẋ4 gains d4 [rad/s²] (eq. 9) at the instant applied; the
        higher modes then respond to this distributed force as a real beam would. M is the
        mass matrix of the last computed state; the forces are held until the next call.
        """
        self._qacc[self._hub_v] = d2 - d4
        self._qacc[self._seg_v] = d4 * self.shape
        mujoco.mj_mulM(self.model, self.data, self._force, self._qacc)
        self.data.qfrc_applied[:] = self._force
        if self._friction is not None:
            self._friction.base = float(self._force[self._hub_v])

    def step(self, n: int = 1) -> None:
        """Advance n physics steps with the current torque (and the hub's friction)."""
        if self._friction is None:
            mujoco.mj_step(self.model, self.data, nstep=n)
        else:
            self._friction.step(n)

    @property
    def joint_state(self) -> np.ndarray:
        """(θ, x3, θ̇, x4): hub angle, tip deflection and their rates [rad, rad/s], a copy.

        The analogue of the lumped plant's (θ, α, θ̇, α̇), so that
        ``joint_to_paper(joint_state) == x``; the hinge angles are in :attr:`segment_angles`.
        """
        d = self.data
        x3, x4 = self._tip_in_hub(d.qpos[self._seg_q], d.qvel[self._seg_v])
        return np.array([d.qpos[self._hub_q], x3, d.qvel[self._hub_v], x4])

    @property
    def x(self) -> np.ndarray:
        """Paper-coordinate state (x1, x2, x3, x4) = (θ + x3, θ̇ + x4, x3, x4), a copy."""
        theta, x3, theta_dot, x4 = self.joint_state
        return np.array([theta + x3, theta_dot + x4, x3, x4])

    @property
    def segment_angles(self) -> np.ndarray:
        """Hinge rotations φ_1 … φ_N [rad], (N,), a copy."""
        return self.data.qpos[self._seg_q].copy()

    @property
    def qpos(self) -> np.ndarray:
        """MuJoCo joint positions (nq,) = (θ, φ_1 … φ_N), a copy, for replay."""
        return self.data.qpos.copy()

    @property
    def tip_position(self) -> np.ndarray:
        """Cartesian position of the tip site [m] (from qpos, current after ``step``), a copy."""
        d = self.data
        big_phi = d.qpos[self._hub_q] + np.cumsum(d.qpos[self._seg_q])
        theta = d.qpos[self._hub_q]
        return np.array(
            [
                self._root * math.cos(theta) + self._arms @ np.cos(big_phi),
                self._root * math.sin(theta) + self._arms @ np.sin(big_phi),
                0.0,
            ]
        )

    def warnings(self) -> int:
        """Total count of MuJoCo warnings raised so far."""
        return int(sum(w.number for w in self.data.warning))

    def engine_arrays(self) -> PlantArrays:
        """The live ``MjData`` arrays, hub and hinge addresses, and the chain's geometry."""
        m, d, p = self.model, self.data, self.params
        return placeholder_arrays(
            BEAM,
            self.timestep,
            p.hub_load,
            np.array([p.friction, p.breakaway, 0.0, p.hub_bias]),
            ids=np.array(
                [self._hub_q, 0, self._hub_v, 0, self._motor, max(self._torque_sensor, 0)],
                np.int64,
            ),
            seg=np.stack((self._seg_q, self._seg_v)).astype(np.int64),
            **mjdata_arrays(m, d),
            root=float(self._root),
            arms=self._arms,
            shape=self.shape,
            work=np.zeros((3, m.nv)),
        )

    def engine_sync(self, steps: int) -> None:
        """Nothing to count: ``MjData`` holds the time."""


@dataclasses.dataclass(frozen=True)
class FrequencyTable:
    """Clamped-hub natural frequencies of the chain against Euler–Bernoulli, per N.

    Arrays are indexed (i, k): i over ``segments``, k over modes 1..``modes``.
    """

    beam: BeamParams
    """The beam the table is for."""
    segments: tuple[int, ...]
    """Segment counts N, ascending."""
    exact: np.ndarray
    """(modes,) Euler–Bernoulli ω_n = (β_n L)² √(EI/(ρA L⁴)) [rad/s]."""
    frequencies: np.ndarray
    """(len(segments), modes) chain frequencies [rad/s]; NaN where N < mode number."""
    errors: np.ndarray
    """(len(segments), modes) relative errors ω/ω_exact − 1 [–]."""
    orders: np.ndarray
    """(len(segments) − 1, modes) observed orders log(|e_i|/|e_i+1|)/log(N_i+1/N_i) [–]."""

    def as_dict(self) -> dict:
        """Plain dict for JSON (NaN as None)."""

        def clean(a: np.ndarray) -> list:
            return [[None if not np.isfinite(v) else float(v) for v in row] for row in a]

        return {
            "beam": dataclasses.asdict(self.beam),
            "segments": list(self.segments),
            "exact": [float(v) for v in self.exact],
            "frequencies": clean(self.frequencies),
            "errors": clean(self.errors),
            "orders": clean(self.orders),
        }


def frequency_table(
    beam: BeamParams | None = None,
    segments: tuple[int, ...] = (5, 10, 20, 40),
    modes: int = 3,
) -> FrequencyTable:
    """Clamped-hub frequencies for each N, their errors and observed orders of convergence."""
    beam = beam if beam is not None else BeamParams.from_plant()
    if isinstance(modes, bool) or not isinstance(modes, int) or not 1 <= modes <= len(BETA_L):
        raise ParameterError(f"modes must be an integer in 1..{len(BETA_L)}, got {modes!r}")
    counts = tuple(sorted({check_segments(n) for n in segments}))
    if not counts:
        raise ParameterError("segments must name at least one segment count")
    exact = np.array([beam.clamped_frequency(k) for k in range(1, modes + 1)])
    freq = np.full((len(counts), modes), np.nan)
    for i, n in enumerate(counts):
        w = natural_frequencies(build_beam_model(beam, segments=n, clamp_hub=True))[:modes]
        freq[i, : w.size] = w
    errors = freq / exact - 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.log(np.array(counts[1:], dtype=float) / np.array(counts[:-1]))
        orders = np.log(np.abs(errors[:-1]) / np.abs(errors[1:])) / ratio[:, None]
    return FrequencyTable(beam, counts, exact, freq, errors, orders)


def natural_frequencies(model: mujoco.MjModel, eps: float = 1e-6) -> np.ndarray:
    """Natural frequencies [rad/s], ascending, of a model linearized about q = 0, v = 0.

    M from ``mj_fullM``; K = −∂(qfrc_passive − qfrc_bias)/∂q by central differences; the
    generalized eigenproblem K v = ω² M v. A free hub gives one ω = 0 (rigid rotation).
    """
    data = mujoco.MjData(model)
    nv = model.nv
    mujoco.mj_forward(model, data)
    mass = np.zeros((nv, nv))
    mujoco.mj_fullM(model, data, mass)
    stiff = np.zeros((nv, nv))

    def force(q: np.ndarray) -> np.ndarray:
        data.qpos[:] = q
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        return data.qfrc_passive - data.qfrc_bias

    for i in range(nv):
        dq = np.zeros(model.nq)
        dq[i] = eps
        stiff[:, i] = -(force(dq) - force(-dq)) / (2 * eps)
    stiff = 0.5 * (stiff + stiff.T)
    from scipy.linalg import eigh

    return np.sqrt(np.abs(eigh(stiff, mass, eigvals_only=True)))
