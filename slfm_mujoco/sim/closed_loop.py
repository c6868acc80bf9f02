"""The one loop: a controller computes the torque each control period, a plant steps.

Closed-loop runs (:func:`simulate`), open-loop runs and ``slfm validate`` (through
:class:`~slfm_mujoco.control.replay.ReplayController`) all go through :func:`run_loop`.

Two clocks: the physics step of the plant and the control period, an integer
multiple; the torque is held between updates. Between controller and physics sits the
scenario's rig (``[rig]``, :mod:`slfm_mujoco.plant.rig`): the controller sees only the
sensors' sampled measurements (:mod:`slfm_mujoco.plant.sensors`), its torque reaches the
actuator through the delay line, and the torque MuJoCo applies is handed back to it
(``Controller.applied``) and recorded beside the commanded one. Each update is monitored:
a non-finite signal, or a state or torque beyond :data:`DIVERGENCE_LIMIT`, stops the run as
``diverged``; |v_i| ≥ k_bi or k_bi ≤ 0 stops it as ``barrier_breach``. The trace is kept
up to that point and holds only finite numbers.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from tqdm import tqdm

from slfm_mujoco.control import Controller, controllers
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.plant.coordinates import joint_to_paper, paper_to_joint
from slfm_mujoco.plant.rig import RigParams
from slfm_mujoco.plant.sensors import Delay, Sensors
from slfm_mujoco.sim.metrics import compute_metrics
from slfm_mujoco.sim.plants import make_plant
from slfm_mujoco.sim.scenario import Scenario
from slfm_mujoco.sim.trace import Trace

DIVERGENCE_LIMIT = 1e6
"""|x_i| [rad, rad/s] or |u| [N·m] above this counts as diverged (long before overflow)."""

PROGRESS_EVERY = 1000
"""Control updates between two progress-bar updates."""


@dataclasses.dataclass
class RunResult:
    """A finished run: its trace and its metrics (``metrics["status"]`` tells how it ended)."""

    trace: Trace
    metrics: dict


@dataclasses.dataclass
class LoopRecord:
    """What :func:`run_loop` recorded, ``steps`` samples (the run may stop early).

    Attributes:
        t: Update times [s], (steps,).
        x: True state at each update, paper coordinates, (4, steps).
        u: Torque commanded at each update [N·m], (steps,).
        qpos: Plant joint positions at each update, (nq, steps).
        internals: Controller signals by name, each (k, steps).
        x_end: State after the last physics step taken, (4,).
        status: ``ok``, ``diverged`` or ``barrier_breach``.
        message: What stopped the run, with its time, or the count of updates.
        steps: Number of recorded updates.
        wall: Wall time of the loop [s].
        rig: ``x_measured`` (4, steps), the state the controller saw; ``control`` (steps,),
            the actuator input set at the update (torque [N·m], voltage [V] for a
            ``dc_motor``; the delayed command with a delay); ``u_applied`` (steps,), the
            torque the actuator then applies [N·m] (MuJoCo's, after limits and back-EMF).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    qpos: np.ndarray
    internals: dict[str, np.ndarray]
    x_end: np.ndarray
    status: str
    message: str
    steps: int
    wall: float
    rig: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)


def make_controller(name: str | Controller, scenario: Scenario, plant: str = "mujoco",
                    **options) -> Controller:
    """The registered controller ``name`` built for ``scenario`` on ``plant``.

    ``name`` may also be a :class:`Controller` instance (built by the caller, e.g. from
    ``scenario.task(plant)``), which is used as it is.
    """
    if isinstance(name, Controller):
        if options:
            raise SlfmError(f"options {', '.join(options)} apply to a controller name, not to "
                            "an instance")
        return name
    registry = controllers()
    if name not in registry:
        raise SlfmError(f"unknown controller {name!r}; choose from {', '.join(registry)}")
    return registry[name](scenario.task(plant), scenario.controllers.get(name), **options)


def run_meta(scenario: Scenario, plant: str, body, segments: int | None, **fields) -> dict:
    """The trace metadata every run shares (scenario, plant, its step), plus ``fields``."""
    return {
        "scenario": scenario.name,
        "plant": plant,
        "params": dataclasses.asdict(scenario.plant),
        "model_params": dataclasses.asdict(scenario.model),
        "segments": segments if plant == "beam" else None,
        "dt": body.timestep,
        "plant_time": body.time,
        "warnings": body.warnings(),
        "scenario_tables": scenario.raw,
        **fields,
    }


def _problem(x: np.ndarray, u: float, packed: np.ndarray, signals: dict,
             controller) -> tuple[str, str] | None:
    """(status, message) if this update must stop the run, else None.

    ``packed`` is every signal of ``signals`` in one vector.
    """
    # One scalar carries every NaN or inf forward, so the happy path costs a few sums.
    total = float(x.sum()) + float(u) + float(packed.sum())
    if not math.isfinite(total):
        for name, value in (("x", x), ("u", np.asarray(u)), *signals.items()):
            if not np.all(np.isfinite(value)):
                label = name if name in ("x", "u") else f"controller signal {name}"
                return "diverged", f"non-finite {label}"
    peak_x = float(np.max(np.abs(x)))
    if peak_x > DIVERGENCE_LIMIT:
        return "diverged", f"|x{int(np.argmax(np.abs(x))) + 1}| exceeded {DIVERGENCE_LIMIT:g}"
    if abs(u) > DIVERGENCE_LIMIT:
        return "diverged", f"|u| exceeded {DIVERGENCE_LIMIT:g}"
    barrier = controller.barrier()
    if barrier is not None:
        kb, v = barrier
        bad = (kb <= 0) | (np.abs(v) >= kb)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            return "barrier_breach", (f"|v{i + 1}| = {abs(v[i]):.4g} reached k_b{i + 1} = "
                                      f"{kb[i]:.4g}")
    return None


def run_loop(body, ctrl, x0: np.ndarray, n: int, control_period: float,
             disturbance: np.ndarray | None = None, progress: str | None = None,
             rig: RigParams | None = None) -> LoopRecord:
    """Reset ``body`` and ``ctrl`` at x0, then n updates: measure, control, monitor, step.

    Args:
        body: A plant of :mod:`slfm_mujoco.sim.plants`.
        ctrl: A controller (``reset``, ``update``, ``applied``, ``signals``, ``barrier``).
        x0: Initial state, paper coordinates, (4,).
        n: Number of control updates.
        control_period: T_c [s], an integer multiple of the rig's sample period, itself an
            integer multiple of ``body.timestep``.
        disturbance: d(t_k) of eq. 9 for every update, (4, n), held over each period; None
            for none.
        progress: Label of a progress bar on stderr (shown after a second), or None.
        rig: Sensors, delay and actuator input between controller and plant (the ideal rig
            by default: exact state, no delay, the torque as the actuator input).

    Each sample period T_s of the rig: the actuator input of the command leaving the delay
    line is set, the plant steps T_s, and the sensors sample the true joint state
    (:class:`~slfm_mujoco.plant.sensors.Sensors`; held until the next sample). The
    controller runs every T_c = m T_s on the latest sample.

    Returns:
        The :class:`LoopRecord`.
    """
    rig = rig if rig is not None else RigParams()
    ts = rig.sample_period(body.timestep, control_period)
    samples, substeps = int(round(control_period / ts)), int(round(ts / body.timestep))
    sensors, delay = Sensors(rig, ts), Delay(rig.delay, np.zeros(2))
    exact = rig.exact_sensors
    start = time.perf_counter()
    body.reset(x0)
    x_m = body.x if exact else joint_to_paper(sensors.reset(paper_to_joint(body.x)))
    ctrl.reset(0.0, x_m)
    t_arr = control_period * np.arange(n)
    x_arr = np.empty((4, n))
    u_arr = np.empty(n)
    q_arr = np.empty((body.qpos.size, n))
    rig_arr = {"x_measured": np.empty((4, n)), "control": np.empty(n),
               "u_applied": np.empty(n)}
    layout: dict[str, slice] = {}
    packed_arr = np.empty((0, n))
    status, message, k_end = "ok", f"completed {n} control steps", n
    bar = tqdm(total=n, desc=progress, disable=progress is None, delay=1.0, unit="update",
               mininterval=0.5, leave=False)
    # Overflow and NaN are caught by the monitor, which names them; numpy need not warn.
    with bar, np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for k in range(n):
            t = t_arr[k]
            x = body.x
            u = ctrl.update(t, x_m)
            signals = ctrl.signals
            if not layout and signals:
                sizes = np.cumsum([0] + [np.size(v) for v in signals.values()])
                layout = {name: slice(a, b) for name, a, b in zip(signals, sizes[:-1], sizes[1:],
                                                                  strict=True)}
                packed_arr = np.empty((sizes[-1], n))
            packed = np.concatenate(tuple(signals.values())) if signals else np.zeros(0)
            problem = _problem(x, u, packed, signals, ctrl)
            if problem is not None and problem[0] == "diverged":
                status, message, k_end = problem[0], f"{problem[1]} at t = {t:.4f} s", k
                break
            # The actuator input asks for u at the measured hub rate θ̇_m = x2 − x4; the
            # delay line carries it with the torque it asks for (u_asked, for ``applied``).
            command, u_asked = delay.push((rig.control(u, x_m[1] - x_m[3]), u))
            body.set_torque(command)
            u_applied = body.applied_torque()
            x_arr[:, k], u_arr[k], q_arr[:, k] = x, u, body.qpos
            rig_arr["x_measured"][:, k] = x_m
            rig_arr["control"][k], rig_arr["u_applied"][k] = command, u_applied
            packed_arr[:, k] = packed
            if problem is not None:
                status, message, k_end = problem[0], f"{problem[1]} at t = {t:.4f} s", k + 1
                break
            ctrl.applied(u_applied, u_asked)
            if disturbance is not None:
                body.set_disturbance(disturbance[:, k])
            for j in range(samples):
                if j:  # later samples of this period: the command of this update, delayed
                    body.set_torque(delay.push((rig.control(u, x_m[1] - x_m[3]), u))[0])
                body.step(substeps)
                if not exact:
                    eta_m = sensors.sample(paper_to_joint(body.x))
            x_m = body.x if exact else joint_to_paper(eta_m)
            if (k + 1) % PROGRESS_EVERY == 0:
                bar.update(PROGRESS_EVERY)
    sl = slice(0, k_end)
    return LoopRecord(t=t_arr[sl], x=x_arr[:, sl], u=u_arr[sl], qpos=q_arr[:, sl],
                      internals={name: packed_arr[rows, sl] for name, rows in layout.items()},
                      x_end=body.x, status=status, message=message, steps=k_end,
                      wall=time.perf_counter() - start,
                      rig={name: value[..., sl] for name, value in rig_arr.items()})


def scenario_disturbance(scenario: Scenario, n: int) -> np.ndarray | None:
    """d(t_k) of Table 1 at the n control updates, (4, n), or None without disturbance."""
    if not scenario.disturbance:
        return None
    return scenario.d(scenario.simulation.control_period * np.arange(n))


def simulate(
    scenario: Scenario,
    plant: str = "mujoco",
    controller: str | Controller = "proposed",
    segments: int | None = None,
    progress: bool = False,
    **controller_options,
) -> RunResult:
    """Run ``controller`` (a registered name or an instance) on ``plant``; trace and metrics."""
    sim = scenario.simulation
    ctrl = make_controller(controller, scenario, plant, **controller_options)
    controller = ctrl.name
    body = make_plant(plant, scenario, segments)
    n = sim.n_control
    rec = run_loop(body, ctrl, np.asarray(scenario.x0, dtype=float), n, sim.control_period,
                   scenario_disturbance(scenario, n),
                   f"simulate {controller} on {plant}" if progress else None, scenario.rig)
    meta = run_meta(scenario, plant, body, segments, controller=controller,
                    form=getattr(getattr(ctrl, "gains", None), "form", None), q=scenario.q,
                    status=rec.status, message=rec.message, steps=rec.steps,
                    control_period=sim.control_period, wall_time_s=rec.wall,
                    rig=dataclasses.asdict(scenario.rig),
                    control_limit=None if scenario.rig.actuator == "ideal"
                    else scenario.rig.control_limit)
    trace = Trace(t=rec.t, x=rec.x, y_d=scenario.reference.value(rec.t), u=rec.u,
                  kc=scenario.constraints.kc_series(rec.t), qpos=rec.qpos,
                  internals=rec.internals, rig=rec.rig, meta=meta)
    return RunResult(trace, compute_metrics(trace, sim.settle_time))
