"""The closed loop: a controller computes the torque each control period, a plant steps.

Closed-loop runs (:func:`simulate`), open-loop runs and ``slfm validate`` (through
:class:`~slfm_mujoco.control.replay.ReplayController`) all go through one per-update
sequence, :func:`slfm_mujoco.sim.engine.period` (compiled): a built-in controller's whole
run is one compiled call (:func:`run_compiled_samples`), a Python controller (a plug-in)
calls ``update`` here and the same sequence per sample (:func:`run_loop`).

B samples (one plant and one controller each) form a batch; a single run is a batch of
one (:func:`simulate` calls :func:`simulate_batch`). Two clocks: the physics step of the
plant and the control period, an integer multiple; the torque is held between updates.
Each update is monitored per sample: a non-finite signal, or a state or torque beyond
:data:`DIVERGENCE_LIMIT`, stops that sample as ``diverged``; |v_i| ≥ k_bi or k_bi ≤ 0 as
``barrier_breach``. Its trace is kept up to that point and holds only finite numbers; the
other samples go on.

Between controller and physics sits the scenario's rig (``[rig]``,
:mod:`slfm_mujoco.plant.rig`): the controller sees only the sensors' sampled measurements
(:mod:`slfm_mujoco.plant.sensors`; one noise stream per sample, so that each sample's noise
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

from slfm_mujoco.control import Controller, check_controller, controllers, resolve_alias
from slfm_mujoco.control.base import StackedController
from slfm_mujoco.errors import Divergence, SlfmError
from slfm_mujoco.plant.interface import Plant
from slfm_mujoco.plant.rig import RigParams
from slfm_mujoco.scenario.scenario import Scenario
from slfm_mujoco.sim import engine
from slfm_mujoco.sim.metrics import Metrics, compute_metrics
from slfm_mujoco.sim.plants import make_plant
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
    check_controller(name)
    registry = controllers()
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
    plants: Sequence[Plant],
    ctrl: StackedController,
    x0: np.ndarray,
    n: int,
    control_period: float,
    disturbance: np.ndarray | None = None,
    progress: str | None = None,
    record: bool = True,
    rig: RigParams | None = None,
) -> BatchRecord:
    """Reset the plants and ``ctrl`` at x0, then n updates: ``ctrl.update``, then the rig.

    The Python driver of the compiled engine, for a controller written in Python (a
    plug-in): each update calls ``ctrl.update`` on the B samples' readings, then each
    sample's :meth:`~slfm_mujoco.sim.engine.Loop.period`, the compiled sequence that
    :func:`~slfm_mujoco.sim.engine.run_compiled` runs too (monitor, actuator input, delay
    line, the period's samples, sensors). A sample the monitor stops is recorded up to its
    stop and no longer stepped while the others go on.

    Args:
        plants: B plants of :mod:`slfm_mujoco.sim.plants` (each with ``engine_arrays()``).
        ctrl: A stacked controller (:meth:`~slfm_mujoco.control.base.Controller.stack`).
        x0: Initial states, paper coordinates, (B, 4).
        n: Number of control updates.
        control_period: T_c [s], an integer multiple of the rig's sample period, itself an
            integer multiple of each plant's ``timestep``.
        disturbance: d(t_k) of eq. 9 for every update, held over each period: (4, n) the
            same for every sample, (B, 4, n) one per sample; None for none.
        progress: Label of a progress bar on stderr (shown after a second), or None.
        record: Keep qpos and the controller's signals (x, u and the rig's signals are
            always kept: the metrics need them).
        rig: Sensors, delay and actuator input, the same for every sample (the ideal rig
            by default). A controller whose ``actuator_input`` is true (an excitation
            signal) gives the actuator's input itself, which is not converted.

    Returns:
        The :class:`BatchRecord`.
    """
    rig = rig if rig is not None else RigParams()
    start = time.perf_counter()
    x0 = np.asarray(x0, dtype=float)
    B = x0.shape[0]
    models = [None] * B  # the observer's model: the controllers' own
    if rig.velocity == "observer":
        tasks = getattr(ctrl, "tasks", None) or (getattr(ctrl, "task", None),) * B
        models = [getattr(tk, "plant", None) for tk in tasks]
    direct = bool(getattr(ctrl, "actuator_input", False))  # a duck-typed plug-in may lack it
    each = disturbance if disturbance is not None and disturbance.ndim == 3 else [disturbance] * B
    loops = [
        engine.Loop(p, x, rig, control_period, n, d, m, direct, record)
        for p, x, m, d in zip(plants, x0, models, each, strict=True)
    ]
    x_m = np.array([lp.x_m for lp in loops])  # (B, 4): np.stack's, cheaper per update
    ctrl.reset(0.0, x_m)
    t_arr = control_period * np.arange(n)
    status, message = ["ok"] * B, [f"completed {n} control steps"] * B
    steps = np.full(B, n)
    active = np.ones(B, dtype=bool)
    live = list(range(B))  # the samples of active, in order
    stopped = False  # a sample stopped at this update
    layout: dict[str, slice] = {}
    packed_rec = np.empty((B, 0, n))
    applied = np.zeros((2, B))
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
            try:
                u = ctrl.update(t, x_m)
            except Divergence as exc:  # a stepper met a non-finite signal: a result
                for i in np.flatnonzero(active):
                    status[i], message[i], steps[i] = "diverged", f"{exc} (controller)", k
                    loops[i].record.x_end[:] = loops[i].x
                break
            signals = ctrl.signals
            packed = (
                np.concatenate(tuple(signals.values()), axis=1) if signals else np.zeros((B, 0))
            )
            if record and k == 0 and signals:
                sizes = np.cumsum([0] + [v.shape[1] for v in signals.values()])
                layout = {
                    name: slice(a, b)
                    for name, a, b in zip(signals, sizes[:-1], sizes[1:], strict=True)
                }
                packed_rec = np.empty((B, sizes[-1], n))
            barrier = ctrl.barrier()
            applied = applied.copy()  # the controller may keep what it hears
            for b in live:
                code = loops[b].period(
                    k,
                    float(u[b]),
                    packed[b],
                    None if barrier is None else (barrier[0][b], barrier[1][b]),
                )
                if record:
                    packed_rec[b, :, k] = packed[b]
                applied[:, b] = loops[b].applied
                if code != engine.OK:
                    active[b], stopped = False, True
                    status[b] = engine.STATUS[code]
                    steps[b] = k if code == engine.DIVERGED else k + 1
                    if code == engine.PLANT_NONFINITE:
                        counts = loops[b].state.counts
                        message[b] = plant_message(
                            counts[engine.PLANT_STEPS], counts[engine.WHICH], plants[b].timestep
                        )
                    else:
                        sig = {name: v[b] for name, v in signals.items()}
                        bar_b = None if barrier is None else (barrier[0][b], barrier[1][b])
                        why = stop_message(loops[b].x, u[b], sig, bar_b, code == engine.DIVERGED)
                        message[b] = f"{why} at t = {t:.4f} s"
            if stopped:
                live, stopped = [b for b in live if active[b]], False
                if not live:
                    break
            ctrl.applied(applied[0], applied[1])
            x_m = np.array([lp.x_m for lp in loops])
            if (k + 1) % PROGRESS_EVERY == 0:
                bar.update(PROGRESS_EVERY)
    for b in map(int, np.flatnonzero(active)):
        loops[b].record.x_end[:] = loops[b].x
    recs = [lp.record for lp in loops]
    return BatchRecord(
        t=t_arr,
        x=np.stack([r.x for r in recs]),
        u=np.stack([r.u for r in recs]),
        qpos=np.stack([r.qpos for r in recs]),
        internals={name: packed_rec[:, rows] for name, rows in layout.items()},
        x_end=np.stack([r.x_end for r in recs]),
        status=status,
        message=message,
        steps=steps,
        wall=time.perf_counter() - start,
        rig={
            "x_measured": np.stack([r.x_measured for r in recs]),
            "control": np.stack([r.control for r in recs]),
            "u_applied": np.stack([r.u_applied for r in recs]),
        },
    )


def plant_message(plant_steps: int, which: int, timestep: float) -> str:
    """The message of a run stopped by the fractional plant's non-finite right-hand side.

    ``plant_steps``: the steps made before the failing one; ``which``: its evaluation (0:
    the predictor's, 1: the corrector's); ``timestep`` h [s].
    """
    t = (plant_steps + which) * timestep
    return f"fun returned a non-finite value at t = {t:g} (plant)"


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
        d = disturbance[b] if disturbance is not None and disturbance.ndim == 3 else disturbance
        return engine.run_compiled(plants[b], ctrls[b], x0[b], n, control_period, d, rig, record)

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
            message.append(plant_message(r["plant_steps"], r["which"], plants[0].timestep))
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
        [body],
        type(ctrl).stack([ctrl]),
        np.asarray(x0)[None],
        n,
        control_period,
        disturbance,
        progress,
        rig=rig,
    )
    return rec.sample(0)


def batch_disturbance(scenarios: Sequence[Scenario], n: int) -> np.ndarray | None:
    """d(t_k) of a batch: (4, n) shared, (B, 4, n) where they differ, or None.

    They differ where a tip torque is divided by each plant's own J_l.
    """
    first = scenario_disturbance(scenarios[0], n)
    model = scenarios[0].disturbance_model
    if first is None or (
        not model.tip_torque and all(s.disturbance_model == model for s in scenarios[1:])
    ):
        return first  # d(t) of Table 1's sines does not depend on the plant
    t = scenarios[0].simulation.control_period * np.arange(n)  # the batch shares its clock
    each = [first, *(s.d(t) for s in scenarios[1:])]
    return first if all(np.array_equal(d, first) for d in each[1:]) else np.stack(each)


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
    return controller_batch_key(scenario, make_controller(controller, scenario, plant))


def controller_batch_key(scenario: Scenario, ctrl: Controller) -> tuple:
    """:func:`batch_key` of a scenario whose controller is built (``ctrl``)."""
    sim = scenario.simulation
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
    if isinstance(controller, Controller) and len(scenarios) > 1:
        raise SlfmError("a controller instance runs a batch of one; give a registered name")
    ctrls = [make_controller(controller, s, plant, **controller_options) for s in scenarios]
    pairs = zip(scenarios, ctrls, strict=True)
    keys = {controller_batch_key(s, c) for s, c in pairs} if len(scenarios) > 1 else ()
    if len(keys) > 1:
        raise SlfmError(
            "scenarios of one batch must share clock, step, disturbance and "
            "controller structure (sim.closed_loop.batch_key)"
        )
    controller = ctrls[0].name
    plants = [make_plant(plant, s, segments) for s in scenarios]
    n = sim.n_control
    x0 = np.array([s.x0 for s in scenarios], dtype=float)
    disturbance = batch_disturbance(scenarios, n)
    compiled = all(engine.supported(p, c) for p, c in zip(plants, ctrls, strict=True))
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
            plants,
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
            plants[b],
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
