"""`slfm validate`: the MuJoCo plant against the exact solution of the integer-order model.

Two checks, both against :func:`slfm_mujoco.plant.reduced.state_matrices`:

1. Trajectories: the same torque signal (multisine plus a step, held over each physics
   step as MuJoCo holds ``ctrl``) into MuJoCo and into the exact zero-order-hold solution
   x⁺ = e^{A dt} x + Γ u; max |Δθ|, |Δα|, |Δy| over the run.
2. Linearization: MuJoCo's continuous-time A and B by central differences of ``qacc``
   from ``mj_forward`` in qpos, qvel and ctrl, mapped to paper coordinates, compared entry
   by entry and in eigenvalues.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import mujoco
import numpy as np

from slfm_mujoco.control.replay import ReplayController
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.plant.coordinates import JOINT_TO_PAPER, PAPER_TO_JOINT
from slfm_mujoco.plant.mujoco_plant import MujocoPlant
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.reduced import exact_response, state_matrices
from slfm_mujoco.schema import Field
from slfm_mujoco.sim.closed_loop import run_one

TRAJECTORY_TOL = 1e-9
"""Max allowed |MuJoCo − exact| in θ, α and y [rad] (issue 2)."""

LINEARIZATION_TOL = 1e-6
"""Max allowed relative difference of A, B entries and eigenvalues (issue 2)."""

MIN_STEPS = 100
"""Fewest physics steps a validation compares (fewer could not show an error growing)."""
MAX_STEPS = 2_000_000
"""Most physics steps (the exact solution holds 4 floats per step, twice)."""
DURATION = Field(float, 5.0, range=(0.0, 3600.0), bounds="(]", doc="run length [s]")
TIMESTEP = Field(
    float,
    None,
    range=(0.0, 0.01),
    bounds="(]",
    doc="physics step [s]; the plant's modes (up to ~30 rad/s) need dt << 0.03 s",
)


def multisine_torque(t: np.ndarray) -> np.ndarray:
    """Multisine plus a step [N·m]: 0.3 sin 2t + 0.2 sin(7.3t + 1) + 0.1 sin 31t + 0.2·1(t ≥ 1)."""
    return (
        0.3 * np.sin(2.0 * t)
        + 0.2 * np.sin(7.3 * t + 1.0)
        + 0.1 * np.sin(31.0 * t)
        + 0.2 * (t >= 1.0)
    )


def simulate_open_loop(plant, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Paper-coordinate states (4, n+1) of a plant under torques u[k] held per physics step.

    Runs :func:`~slfm_mujoco.sim.closed_loop.run_one` with a
    :class:`~slfm_mujoco.control.replay.ReplayController` at a control period of one step.
    """
    rec = run_one(
        plant, ReplayController(u), np.asarray(x0, dtype=float), int(u.size), plant.timestep
    )
    return np.hstack([rec.x, rec.x_end[:, None]])


def linearize(plant: MujocoPlant, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time (A (4, 4), B (4,)) of MuJoCo in paper coordinates, by central differences.

    Joint coordinates η = (q, v): η̇ = [[0, I], [∂qacc/∂q, ∂qacc/∂v]] η + [0; ∂qacc/∂u] u,
    then A = T A_η T⁻¹ and B = T B_η with x = T η (eq. 8).
    """
    m = plant.model
    d = mujoco.MjData(m)
    nv = m.nv

    def qacc(qpos: np.ndarray, qvel: np.ndarray, ctrl: float) -> np.ndarray:
        d.qpos[:], d.qvel[:], d.ctrl[:] = qpos, qvel, ctrl
        mujoco.mj_forward(m, d)
        return d.qacc.copy()

    q0, v0 = np.zeros(m.nq), np.zeros(nv)
    a_eta = np.zeros((2 * nv, 2 * nv))
    a_eta[:nv, nv:] = np.eye(nv)
    for i in range(nv):
        dq = np.zeros(m.nq)
        dq[i] = eps
        a_eta[nv:, i] = (qacc(q0 + dq, v0, 0.0) - qacc(q0 - dq, v0, 0.0)) / (2 * eps)
        a_eta[nv:, nv + i] = (qacc(q0, v0 + dq, 0.0) - qacc(q0, v0 - dq, 0.0)) / (2 * eps)
    b_eta = np.zeros(2 * nv)
    b_eta[nv:] = (qacc(q0, v0, eps) - qacc(q0, v0, -eps)) / (2 * eps)
    return JOINT_TO_PAPER @ a_eta @ PAPER_TO_JOINT, JOINT_TO_PAPER @ b_eta


def relative_difference(measured: np.ndarray, reference: np.ndarray) -> float:
    """Max |measured − reference| / max(|reference|, ‖reference‖_max·1e-3), entry by entry.

    Zero reference entries (and the zero eigenvalue of the free hub) are measured against a
    thousandth of the largest entry.
    """
    reference = np.asarray(reference)
    scale = np.maximum(np.abs(reference), 1e-3 * np.abs(reference).max())
    return float(np.max(np.abs(np.asarray(measured) - reference) / scale))


def sorted_eigenvalues(a: np.ndarray) -> np.ndarray:
    """Eigenvalues sorted by (real, imaginary) part, for comparison."""
    ev = np.linalg.eigvals(a)
    return ev[np.lexsort((ev.imag, ev.real))]


@dataclasses.dataclass
class ValidationReport:
    """Result of :func:`run_validation`; ``passed`` is the verdict."""

    max_abs_theta: float
    max_abs_alpha: float
    max_abs_tip: float
    a_rel: float
    b_rel: float
    eig_rel: float
    duration: float
    timestep: float
    integrator: str
    passed: bool

    def as_dict(self) -> dict:
        """Plain dict for JSON."""
        return dataclasses.asdict(self)


def run_validation(
    params: PlantParams | None = None,
    duration: float = 5.0,
    timestep: float | None = None,
    integrator: str | None = None,
    x0: tuple[float, float, float, float] = (0.2, 0.1, 0.15, 0.05),
    model: mujoco.MjModel | None = None,
) -> ValidationReport:
    """Run both checks on the plant built from ``params`` (defaults: Table 1, model defaults).

    ``model`` replaces the packaged MJCF (it is compared with the model of ``params``).
    """
    params = params if params is not None else PlantParams()
    duration = DURATION.check("duration", duration)
    if timestep is not None:
        timestep = TIMESTEP.check("timestep", timestep)
    kwargs: dict[str, Any] = {
        k: v for k, v in (("timestep", timestep), ("integrator", integrator)) if v is not None
    }
    plant = MujocoPlant(params, model=model, **kwargs)
    dt = plant.timestep
    n = int(round(duration / dt))
    if not MIN_STEPS <= n <= MAX_STEPS:
        raise ParameterError(
            f"duration / timestep = {duration:g} s / {dt:g} s = {n} physics "
            f"steps; a validation compares {MIN_STEPS} to {MAX_STEPS} steps"
        )
    u = multisine_torque(np.arange(n) * dt)
    x_0 = np.asarray(x0, dtype=float)
    sim = simulate_open_loop(plant, x_0, u)
    exact = exact_response(params, x_0, u, dt)
    diff = np.abs(sim - exact)
    # θ = x1 − x3 and α = x3; the tip angle is y = x1.
    theta_err = np.abs((sim[0] - sim[2]) - (exact[0] - exact[2])).max()
    a_fd, b_fd = linearize(plant)
    a, b = state_matrices(params)
    eig_fd, eig = sorted_eigenvalues(a_fd), sorted_eigenvalues(a)
    report = ValidationReport(
        max_abs_theta=float(theta_err),
        max_abs_alpha=float(diff[2].max()),
        max_abs_tip=float(diff[0].max()),
        a_rel=relative_difference(a_fd, a),
        b_rel=relative_difference(b_fd, b),
        eig_rel=relative_difference(eig_fd, eig),
        duration=n * dt,
        timestep=dt,
        integrator=mujoco.mjtIntegrator(plant.model.opt.integrator)
        .name.removeprefix("mjINT_")
        .lower(),
        passed=False,
    )
    report.passed = bool(
        max(report.max_abs_theta, report.max_abs_alpha, report.max_abs_tip) <= TRAJECTORY_TOL
        and max(report.a_rel, report.b_rel, report.eig_rel) <= LINEARIZATION_TOL
    )
    return report
