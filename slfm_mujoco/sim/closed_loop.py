"""The one loop: a controller computes the torque each control period, a plant steps.

Closed-loop runs (:func:`simulate`), open-loop runs and ``slfm validate`` (through
:class:`~slfm_mujoco.control.replay.ReplayController`) all go through :func:`run_loop`.

The loop is batched: B samples (one plant and one controller each, stacked into a batch
plant and a stacked controller) advance together by array operations; a single run is a
batch of one (:func:`simulate` calls :func:`simulate_batch`). Two clocks: the
physics step of the plant and the control period, an integer multiple; the torque is held
between updates. Each update is monitored per sample: a non-finite signal, or a state or
torque beyond :data:`DIVERGENCE_LIMIT`, stops that sample as ``diverged``; |v_i| ≥ k_bi or
k_bi ≤ 0 as ``barrier_breach``. Its trace is kept up to that point and holds only finite
numbers; the other samples go on.

Between controller and physics sits the scenario's rig (``[rig]``,
:mod:`slfm_mujoco.plant.rig`): the controller sees only the sensors' sampled measurements
(:mod:`slfm_mujoco.plant.sensors`; one sensor set per sample, so that each sample's noise
is that of its single run), its torque reaches the actuator through the delay line, and the
torque MuJoCo applies is handed back to it (``Controller.applied``) and recorded beside the
commanded one.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from tqdm import tqdm

from slfm_mujoco.control import Controller, controllers, resolve_alias
from slfm_mujoco.control.base import StackedController
from slfm_mujoco.errors import Divergence, SlfmError
from slfm_mujoco.plant.batch import MujocoBatch, PlantStack
from slfm_mujoco.plant.interface import BatchPlant
from slfm_mujoco.plant.rig import RigParams
from slfm_mujoco.plant.rig_plant import RigPlant
from slfm_mujoco.sim import engine
from slfm_mujoco.sim.metrics import Metrics, compute_metrics
from slfm_mujoco.sim.plants import make_plant
from slfm_mujoco.sim.scenario import Scenario
from slfm_mujoco.sim.trace import Trace

DIVERGENCE_LIMIT = engine.DIVERGENCE_LIMIT

PROGRESS_EVERY = 1000
"""Control updates between two progress-bar updates."""


@dataclasses.dataclass
class RunResult:
    """A finished run: its trace and its metrics (``metrics["status"]`` tells how it ended)."""

    trace: Trace
    metrics: Metrics


@dataclasses.dataclass
class LoopRecord:
    """What :func:`run_loop` recorded for one sample, ``steps`` updates (it may stop early).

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
        wall: Wall time of the loop [s] (of the whole batch it ran in).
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


@dataclasses.dataclass
class BatchRecord:
    """What :func:`run_loop` recorded for B samples; sample b holds ``steps[b]`` updates.

    Attributes:
        t: Update times [s], (n,).
        x: (B, 4, n); u: (B, n); qpos: (B, nq, n) (empty (B, 0, n) if not recorded);
        internals: each (B, k, n) (none if not recorded); x_end: (B, 4).
        status, message: per sample. steps: (B,). wall: loop wall time [s].
        rig: as :class:`LoopRecord`'s, (B, 4, n) and (B, n).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    qpos: np.ndarray
    internals: dict[str, np.ndarray]
    x_end: np.ndarray
    status: list[str]
    message: list[str]
    steps: np.ndarray
    wall: float
    rig: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.status)

    def sample(self, b: int) -> LoopRecord:
        """Sample b's record, cut at its last recorded update."""
        sl = slice(0, int(self.steps[b]))
        return LoopRecord(
            t=self.t[sl],
            x=self.x[b, :, sl],
            u=self.u[b, sl],
            qpos=self.qpos[b, :, sl],
            internals={k: v[b, :, sl] for k, v in self.internals.items()},
            x_end=self.x_end[b],
            status=self.status[b],
            message=self.message[b],
            steps=int(self.steps[b]),
            wall=self.wall,
            rig={k: v[b, ..., sl] for k, v in self.rig.items()},
        )


def make_controller(
    name: str | Controller, scenario: Scenario, plant: str = "mujoco", **options
) -> Controller:
    """The registered controller ``name`` built for ``scenario`` on ``plant``.

    ``name`` may also be a :class:`Controller` instance (built by the caller, e.g. from
    ``scenario.task(plant)``), which is used as it is.
    """
    if isinstance(name, Controller):
        if options:
            raise SlfmError(
                f"options {', '.join(options)} apply to a controller name, not to an instance"
            )
        return name
    registry = controllers()
    if name not in registry:
        raise SlfmError(f"unknown controller {name!r}; choose from {', '.join(registry)}")
    table = dict(scenario.controllers.get(name) or {})
    if options.get("output") is not None:
        table["output"] = options.pop("output")
    built, table = resolve_alias(name, table)
    return registry[built](scenario.task(plant), table, **options)


def run_meta(scenario: Scenario, plant: str, body, segments: int | None, **fields) -> dict:
    """The trace metadata every run shares (scenario, plant, its step), plus ``fields``."""
    return {
        "scenario": scenario.name,
        "plant": plant,
        "params": dataclasses.asdict(scenario.plant),
        "model_params": dataclasses.asdict(scenario.model or scenario.plant),
        "segments": segments if plant == "beam" else None,
        "dt": body.timestep,
        "plant_time": body.time,
        "warnings": body.warnings(),
        "scenario_tables": scenario.raw,
        **fields,
    }


def _problems(
    x: np.ndarray, u: np.ndarray, packed: np.ndarray, signals: dict, ctrl, active: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(diverged, breached), (B,) each, of the active samples at this update.

    ``packed`` is every signal of ``signals`` in one (B, k) array. A non-finite value or a
    state or torque beyond :data:`DIVERGENCE_LIMIT` is a divergence; |v_i| ≥ k_bi or
    k_bi ≤ 0 a barrier breach.
    """
    finite = np.isfinite(x).all(axis=1) & np.isfinite(u) & np.isfinite(packed).all(axis=1)
    big = (np.abs(x).max(axis=1) > DIVERGENCE_LIMIT) | (np.abs(u) > DIVERGENCE_LIMIT)
    diverged = active & (~finite | big)
    breached = np.zeros_like(active)
    barrier = ctrl.barrier()
    if barrier is not None:
        kb, v = barrier
        breached = active & ~diverged & ((kb <= 0) | (np.abs(v) >= kb)).any(axis=1)
    return diverged, breached


def _why(b: int, x: np.ndarray, u: np.ndarray, signals: dict, ctrl, diverged: bool) -> str:
    """The message of sample b's stop (only computed for a sample that stops)."""
    barrier = ctrl.barrier()
    return stop_message(
        x[b],
        u[b],
        {k: v[b] for k, v in signals.items()},
        None if barrier is None else (barrier[0][b], barrier[1][b]),
        diverged,
    )


def stop_message(x: np.ndarray, u: float, signals: dict, barrier, diverged: bool) -> str:
    """Why one sample stopped: what was not finite or too large, or which barrier it met.

    x (4,), u, the signals of the update (each (k,)), barrier (k_b, v) or None.
    """
    if diverged:
        for name, value in (("x", x), ("u", u), *signals.items()):
            if not np.all(np.isfinite(value)):
                return f"non-finite {name if name in ('x', 'u') else 'controller signal ' + name}"
        if np.max(np.abs(x)) > DIVERGENCE_LIMIT:
            return f"|x{int(np.argmax(np.abs(x))) + 1}| exceeded {DIVERGENCE_LIMIT:g}"
        return f"|u| exceeded {DIVERGENCE_LIMIT:g}"
    kb, v = barrier
    i = int(np.flatnonzero((kb <= 0) | (np.abs(v) >= kb))[0])
    return f"|v{i + 1}| = {abs(v[i]):.4g} reached k_b{i + 1} = {kb[i]:.4g}"


def run_loop(
    body: BatchPlant,
    ctrl: StackedController,
    x0: np.ndarray,
    n: int,
    control_period: float,
    disturbance: np.ndarray | None = None,
    progress: str | None = None,
    record: bool = True,
    rig: RigParams | None = None,
) -> BatchRecord:
    """Reset ``body`` and ``ctrl`` at x0, then n updates: measure, control, monitor, step.

    B samples advance together; a sample the monitor stops is recorded up to its stop and
    then held at zero torque (its later values are not recorded) while the others go on.

    Args:
        body: A batch plant of :mod:`slfm_mujoco.plant.batch`.
        ctrl: A stacked controller (:meth:`~slfm_mujoco.control.base.Controller.stack`).
        x0: Initial states, paper coordinates, (B, 4).
        n: Number of control updates.
        control_period: T_c [s], an integer multiple of the rig's sample period, itself an
            integer multiple of ``body.timestep``.
        disturbance: d(t_k) of eq. 9 for every update, (4, n), held over each period, the
            same for every sample; None for none.
        progress: Label of a progress bar on stderr (shown after a second), or None.
        record: Keep qpos and the controller's signals (x, u and the rig's signals are
            always kept: the metrics need them).
        rig: Sensors, delay and actuator input between controller and plant, the same for
            every sample (the ideal rig by default: exact state, no delay, the torque as
            the actuator input).

    The rig wraps the plant (:class:`~slfm_mujoco.plant.rig_plant.RigPlant`, the object the
    Gymnasium environment steps too): each sample period T_s the actuator input of the
    command leaving the delay line is set, the plant steps T_s, and the sensors sample the
    true joint state (held until the next sample). The controller runs every T_c = m T_s on
    the latest sample. A controller whose ``actuator_input`` is true (an excitation signal)
    gives the actuator's input itself, which is not converted.

    Returns:
        The :class:`BatchRecord`.
    """
    rig = rig if rig is not None else RigParams()
    start = time.perf_counter()
    x0 = np.asarray(x0, dtype=float)
    B = x0.shape[0]
    models = None  # the observer's model: the controllers' own
    if rig.velocity == "observer":
        tasks = getattr(ctrl, "tasks", None) or (getattr(ctrl, "task", None),) * B
        models = [getattr(tk, "plant", None) for tk in tasks]
    plant = RigPlant(
        body, rig, control_period, models, actuator_input=getattr(ctrl, "actuator_input", False)
    )
    x_m = plant.reset(x0)
    ctrl.reset(0.0, x_m)
    t_arr = control_period * np.arange(n)
    rec = _Recorder(B, n, body.qpos.shape[1], record)
    status, message = ["ok"] * B, [f"completed {n} control steps"] * B
    steps = np.full(B, n)
    x_end = np.empty((B, 4))
    active = np.ones(B, dtype=bool)
    bar = tqdm(
        total=n,
        desc=progress,
        disable=progress is None,
        delay=1.0,
        unit="update",
        mininterval=0.5,
        leave=False,
    )
    # Overflow and NaN are caught by the monitor, which names them; numpy need not warn.
    with bar, np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for k in range(n):
            t = t_arr[k]
            x = body.x
            try:
                u = ctrl.update(t, x_m)
            except Divergence as exc:  # a stepper met a non-finite signal: a result
                _diverge_all(active, status, message, steps, x_end, x, k, f"{exc} (controller)")
                break
            signals = ctrl.signals
            packed = rec.pack(signals)
            diverged, breached = _problems(x, u, packed, signals, ctrl, active)
            # Stopped samples, and those diverging now, get zero torque from here on.
            u_go = np.where(active & ~diverged, u, 0.0)
            command, u_asked, u_applied = plant.actuate(u_go, x_m)
            rec.store(k, x, u, x_m, command, u_applied, body.qpos, packed)
            stopped = diverged | breached
            if stopped.any():
                _stop(stopped, diverged, status, message, steps, x_end, x, u, signals, ctrl, t, k)
                active &= ~stopped
                if not active.any():
                    break
                u_go = np.where(active, u_go, 0.0)
            ctrl.applied(u_applied, u_asked)
            try:
                x_m = plant.advance(
                    u_go, command, None if disturbance is None else disturbance[:, k]
                )
            except Divergence as exc:  # the fractional plant's stepper met a non-finite value
                _diverge_all(active, status, message, steps, x_end, body.x, k + 1, f"{exc} (plant)")
                break
            if (k + 1) % PROGRESS_EVERY == 0:
                bar.update(PROGRESS_EVERY)
    if active.any():
        x_end[active] = body.x[active]
    return BatchRecord(
        t=t_arr,
        x=rec.x,
        u=rec.u,
        qpos=rec.qpos,
        internals=rec.internals(),
        x_end=x_end,
        status=status,
        message=message,
        steps=steps,
        wall=time.perf_counter() - start,
        rig=rec.rig,
    )


class _Recorder:
    """The arrays :func:`run_loop` fills, one column per update, for B samples and n updates.

    x, u and the rig's signals are always kept (the metrics need them); qpos and the
    controller's signals only with ``record``.
    """

    def __init__(self, B: int, n: int, nq: int, record: bool) -> None:
        self.B, self.n, self.record = B, n, record
        self.x = np.empty((B, 4, n))
        self.u = np.empty((B, n))
        self.qpos = np.empty((B, nq if record else 0, n))
        self.rig = {
            "x_measured": np.empty((B, 4, n)),
            "control": np.empty((B, n)),
            "u_applied": np.empty((B, n)),
        }
        self.layout: dict[str, slice] = {}
        self.packed = np.empty((B, 0, n))

    def pack(self, signals: dict[str, np.ndarray]) -> np.ndarray:
        """The controller's signals side by side, (B, k); the layout fixed at the first."""
        if not signals:
            return np.zeros((self.B, 0))
        packed = np.concatenate(tuple(signals.values()), axis=1)
        if self.record and not self.layout:
            sizes = np.cumsum([0] + [v.shape[1] for v in signals.values()])
            self.layout = {
                name: slice(a, b) for name, a, b in zip(signals, sizes[:-1], sizes[1:], strict=True)
            }
            self.packed = np.empty((self.B, sizes[-1], self.n))
        return packed

    def store(self, k: int, x, u, x_m, command, u_applied, qpos, packed) -> None:
        """Column k: true and measured state, torque, actuator input and applied torque."""
        self.x[:, :, k], self.u[:, k] = x, u
        self.rig["x_measured"][:, :, k] = x_m
        self.rig["control"][:, k], self.rig["u_applied"][:, k] = command, u_applied
        if self.record:
            self.qpos[:, :, k] = qpos
            self.packed[:, :, k] = packed

    def internals(self) -> dict[str, np.ndarray]:
        """Each recorded controller signal, (B, k, n)."""
        return {name: self.packed[:, rows] for name, rows in self.layout.items()}


def _stop(
    stopped: np.ndarray,
    diverged: np.ndarray,
    status: list,
    message: list,
    steps: np.ndarray,
    x_end: np.ndarray,
    x: np.ndarray,
    u: np.ndarray,
    signals: dict,
    ctrl,
    t: float,
    k: int,
) -> None:
    """Record why and when each sample the monitor stops at update k ended."""
    for b in np.flatnonzero(stopped):
        status[b] = "diverged" if diverged[b] else "barrier_breach"
        message[b] = f"{_why(int(b), x, u, signals, ctrl, bool(diverged[b]))} at t = {t:.4f} s"
        steps[b] = k if diverged[b] else k + 1
        x_end[b] = x[b]


def _diverge_all(
    active: np.ndarray,
    status: list,
    message: list,
    steps: np.ndarray,
    x_end: np.ndarray,
    x: np.ndarray,
    k_end: int,
    why: str,
) -> None:
    """A Divergence raised for the whole batch: every running sample diverged, kept to k_end."""
    for b in np.flatnonzero(active):
        status[b], message[b], steps[b], x_end[b] = "diverged", why, k_end, x[b]
    active[:] = False


def run_compiled_samples(
    plants: Sequence,
    ctrls: Sequence[Controller],
    x0: np.ndarray,
    n: int,
    control_period: float,
    disturbance: np.ndarray | None,
    rig: RigParams,
    record: bool = True,
    progress: str | None = None,
    nthread: int = 1,
) -> BatchRecord:
    """:func:`run_loop`'s record for B samples, each run whole by the compiled engine.

    Every (plant, controller) pair must be :func:`~slfm_mujoco.sim.engine.supported`;
    sample b's record is what ``run_loop`` gives it alone (samples are independent), on
    ``nthread`` threads (each sample's plant and controller are its own).
    """
    start = time.perf_counter()

    def one(b: int) -> dict:
        return engine.run_compiled(
            plants[b], ctrls[b], x0[b], n, control_period, disturbance, rig, record
        )

    with tqdm(
        total=len(plants),
        desc=progress,
        disable=progress is None or len(plants) < 2,
        delay=1.0,
        unit="sample",
        leave=False,
    ) as bar:
        if nthread > 1 and len(plants) > 1:  # the compiled runs release the GIL
            with ThreadPoolExecutor(nthread) as pool:
                runs = []
                for r in pool.map(one, range(len(plants))):
                    runs.append(r)
                    bar.update(1)
        else:
            runs = []
            for b in range(len(plants)):
                runs.append(one(b))
                bar.update(1)
    status, message = [], []
    for r in runs:
        k, code = r["steps"], r["code"]
        status.append(r["status"])
        if code == engine.OK:
            message.append(f"completed {n} control steps")
        elif code in (engine.DIVERGED, engine.BREACHED):
            col = k if code == engine.DIVERGED else k - 1
            sig = r["stop_signals"]
            barrier = (sig["kb"], sig["v"]) if "kb" in sig else None
            why = stop_message(r["x"][:, col], r["u"][col], sig, barrier, code == engine.DIVERGED)
            message.append(f"{why} at t = {control_period * col:.4f} s")
        elif code == engine.CONTROLLER_NONFINITE:
            message.append(f"non-finite derivative f_n at t = {control_period * k:g} (controller)")
        else:
            t = (r["plant_steps"] + r["which"]) * plants[0].timestep
            message.append(f"fun returned a non-finite value at t = {t:g} (plant)")
    stack = np.stack
    return BatchRecord(
        t=control_period * np.arange(n),
        x=stack([r["x"] for r in runs]),
        u=stack([r["u"] for r in runs]),
        qpos=stack([r["qpos"] for r in runs]),
        internals={k: stack([r["internals"][k] for r in runs]) for k in runs[0]["internals"]},
        x_end=stack([r["x_end"] for r in runs]),
        status=status,
        message=message,
        steps=np.array([r["steps"] for r in runs]),
        wall=time.perf_counter() - start,
        rig={k: stack([r["rig"][k] for r in runs]) for k in runs[0]["rig"]},
    )


def run_one(
    body,
    ctrl,
    x0: np.ndarray,
    n: int,
    control_period: float,
    disturbance: np.ndarray | None = None,
    progress: str | None = None,
    rig: RigParams | None = None,
) -> LoopRecord:
    """:func:`run_loop` for one plant and one (unstacked) controller: a batch of one."""
    rec = run_loop(
        PlantStack([body]),
        type(ctrl).stack([ctrl]),
        np.asarray(x0)[None],
        n,
        control_period,
        disturbance,
        progress,
        rig=rig,
    )
    return rec.sample(0)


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
    return simulate_batch([scenario], plant, controller, segments, progress, **controller_options)[
        0
    ]


def batch_key(scenario: Scenario, plant: str, controller: str | Controller) -> tuple:
    """What scenarios of one batch share: clock, plant step, disturbance, controller form."""
    sim = scenario.simulation
    ctrl = make_controller(controller, scenario, plant)
    return (
        sim.dt,
        sim.integrator,
        sim.method,
        sim.t_end,
        scenario.disturbance,
        scenario.q,
        scenario.rig,
        ctrl.batch_key(),
    )


def simulate_batch(
    scenarios: Sequence[Scenario],
    plant: str = "mujoco",
    controller: str | Controller = "proposed",
    segments: int | None = None,
    progress: bool = False,
    record: bool = True,
    nthread: int = 1,
    **controller_options,
) -> list[RunResult]:
    """Run ``controller`` on ``plant`` for B scenarios side by side (one :func:`run_loop`).

    The scenarios must share a :func:`batch_key` (they may differ in any plant, model,
    gain, reference or initial value). Sample b's trace and metrics are those that
    :func:`simulate` gives for ``scenarios[b]`` alone.

    Args:
        scenarios: The B scenarios.
        plant: A plant of :data:`~slfm_mujoco.sim.plants.PLANTS`.
        controller: A registered controller name, or an instance (a batch of one only).
        segments: Beam segments (beam only).
        progress: Show a progress bar of the updates.
        record: Keep qpos and the controller signals in the traces (off for studies that
            need the metrics only).
        nthread: Threads running the samples of a batch (compiled samples, or the
            rollout pool of a MuJoCo batch of a plug-in controller).
        **controller_options: Single gains, as for :func:`make_controller`.
    """
    first = scenarios[0]
    sim = first.simulation
    keys = {batch_key(s, plant, controller) for s in scenarios} if len(scenarios) > 1 else ()
    if len(keys) > 1:
        raise SlfmError(
            "scenarios of one batch must share clock, step, disturbance and "
            "controller structure (sim.closed_loop.batch_key)"
        )
    if isinstance(controller, Controller) and len(scenarios) > 1:
        raise SlfmError("a controller instance runs a batch of one; give a registered name")
    ctrls = [make_controller(controller, s, plant, **controller_options) for s in scenarios]
    controller = ctrls[0].name
    plants = [make_plant(plant, s, segments) for s in scenarios]
    n = sim.n_control
    x0 = np.array([s.x0 for s in scenarios], dtype=float)
    disturbance = scenario_disturbance(first, n)
    compiled = all(engine.supported(p, c) for p, c in zip(plants, ctrls, strict=True))
    # rollout's state carries no actuator sensor: a limited actuator runs sample by sample;
    # nor does it step the hub's dry friction (plant/friction.py), which needs each step
    batched = (
        not compiled
        and plant == "mujoco"
        and len(plants) > 1
        and first.rig.actuator == "ideal"
        and not any(s.plant.hub_load for s in scenarios)
    )
    body = MujocoBatch(plants, nthread) if batched else PlantStack(plants)
    if compiled:
        rec = run_compiled_samples(
            plants,
            ctrls,
            x0,
            n,
            sim.control_period,
            disturbance,
            first.rig,
            record,
            f"simulate {controller} on {plant}" if progress else None,
            nthread,
        )
    else:
        rec = run_loop(
            body,
            type(ctrls[0]).stack(ctrls),
            x0,
            n,
            sim.control_period,
            disturbance,
            f"simulate {controller} on {plant}" if progress else None,
            record,
            first.rig,
        )
    out = []
    for b, (scenario, ctrl) in enumerate(zip(scenarios, ctrls, strict=True)):
        r = rec.sample(b)
        meta = run_meta(
            scenario,
            plant,
            plants[b] if compiled else body,
            segments,
            controller=controller,
            form=getattr(getattr(ctrl, "gains", None), "form", None),
            q=scenario.q,
            status=r.status,
            message=r.message,
            steps=r.steps,
            control_period=sim.control_period,
            batch=len(scenarios),
            rig=dataclasses.asdict(scenario.rig),
            control_limit=None if scenario.rig.actuator == "ideal" else scenario.rig.control_limit,
        )
        if batched:
            meta["plant_time"] = float(sim.control_period * r.steps)
        trace = Trace(
            t=r.t,
            x=r.x,
            y_d=scenario.reference.value(r.t),
            u=r.u,
            kc=scenario.constraints.kc_series(r.t),
            qpos=r.qpos,
            internals=r.internals,
            rig=r.rig,
            meta=meta,
        )
        metrics = compute_metrics(
            trace, sim.settle_time, wall_time_s=r.wall, controller_report=ctrl.report()
        )
        out.append(RunResult(trace, metrics))
    return out
