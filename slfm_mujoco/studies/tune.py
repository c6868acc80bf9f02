"""Gain tuning with Optuna: one objective, one budget, the same for every controller.

A study samples the controller's :attr:`~slfm_mujoco.control.base.Controller.search_space`
(or the dimensions given) with Optuna's TPE sampler, seeded, one trial at a time, so a
fixed seed gives the same trials. Each trial is one closed-loop run of the scenario on one
plant; its objective is the RMSE of S1 = y − y_d [rad]. Trial 0 is the scenario's own gains
(``start_from_scenario``), the same warm start for every controller. A trial is
*infeasible* when the run did not finish (divergence, barrier breach), when any |x_i|
reached k_ci(t), when the peak torque exceeds ``u_max`` [N·m], or when a metric named in
``limits`` exceeds its bound (a goal such as the tip deflection after 2 s); Optuna's TPE is told so
through ``Trial.set_constraint`` (Optuna ≥ 5.0), and the best trial is the feasible one of
least RMSE. With ``robust`` > 0 the objective is the worst (or mean) RMSE over a Monte
Carlo set run by :func:`slfm_mujoco.studies.montecarlo.run_study`, feasible only if every
sample is.

:func:`tune` returns a :class:`TuneResult`; :func:`write_tuning` writes, atomically,

- ``scenario.toml``: the scenario (all of its tables, no ``extends``) with the best gains
  and a ``[tuning]`` table recording the search and its objective, which
  ``slfm simulate --scenario DIR/scenario.toml`` reproduces exactly;
- ``search.json``: every trial (number, parameters, objective, feasibility, status), the
  best trial, and the parameter importances (Optuna's PED-ANOVA, None if it cannot tell).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import optuna
from optuna.trial import TrialState
from tqdm import tqdm

from slfm_mujoco.checks import check_choice, check_count, check_workers
from slfm_mujoco.control import CONTROLLERS
from slfm_mujoco.control.search import SearchDim
from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.scenario.scenario import Scenario, load_scenario, scenario_from_dict
from slfm_mujoco.scenario.scenario_toml import scenario_toml
from slfm_mujoco.sim.closed_loop import make_controller, simulate
from slfm_mujoco.sim.metrics import LIMIT_METRICS
from slfm_mujoco.sim.trace import atomic_path, write_json
from slfm_mujoco.studies.montecarlo import Study, Vary, run_study

SCENARIO_FILE = "scenario.toml"
SEARCH_FILE = "search.json"
TUNE_DB = "tune.db"
"""The SQLite file of the trials in ``--out`` (the default ``--storage``)."""
ROBUST_VARY = tuple(Vary(f"plant.{k}", "uniform", 0.9, 1.1) for k in ("k_s", "j_l", "b_eq"))
"""The default robust set: ±10 % on K_s, J_l, B_eq, uniform, the physics only (the
controllers keep the nominal ``[model]``)."""
ROBUST_STATS = ("worst", "mean")


@dataclasses.dataclass(frozen=True)
class TuneSpec:
    """What to tune, where, and with what budget."""

    controller: str
    scenario: str
    """Built-in scenario name or path to a .toml file."""
    trials: int
    """Number of trials (the budget), >= 1."""
    seed: int = 0
    """Seed of the TPE sampler."""
    plant: str = "mujoco"
    overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    """Dotted-key scenario overrides (``--set``), applied before the trial's gains."""
    space: tuple[SearchDim, ...] | None = None
    """The dimensions searched; None for the controller's own ``search_space``."""
    u_max: float | None = None
    """Torque limit [N·m]: a trial whose peak |u| exceeds it is infeasible; None for none."""
    limits: tuple[tuple[str, float], ...] = ()
    """(metric, bound) pairs: a trial with a metric above its bound (or without it, a run
    stopped before the settling time) is infeasible."""
    robust: int = 0
    """Monte Carlo samples per trial (``--robust``); 0 for the nominal scenario alone."""
    robust_vary: tuple[Vary, ...] = ROBUST_VARY
    """What the robust set varies (``--vary``)."""
    robust_seed: int = 1
    """Seed of the robust set; a held-out check should use another."""
    robust_stat: str = "worst"
    """``worst`` (largest RMSE) or ``mean`` over the robust set."""
    workers: int = 1
    """Local worker processes for the robust set."""
    start_from_scenario: bool = True
    """Trial 0 is the scenario's own gains (clipped into the bounds), so the tuned gains are
    never worse than the file's; the same start for every controller."""

    def __post_init__(self) -> None:
        check_count("robust", self.robust, 0)
        check_workers("workers", self.workers)
        check_choice("robust_stat", self.robust_stat, ROBUST_STATS)
        if self.controller not in CONTROLLERS:
            raise SlfmError(
                f"unknown controller {self.controller!r}; choose from {', '.join(CONTROLLERS)}"
            )
        check_count("trials", self.trials)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f"seed must be an integer >= 0, got {self.seed!r}")
        if self.u_max is not None and not (math.isfinite(self.u_max) and self.u_max > 0):
            raise ParameterError(f"u_max must be a number > 0, got {self.u_max!r}")
        for name, bound in self.limits:
            check_choice("limit metric", name, LIMIT_METRICS)
            if (
                isinstance(bound, bool)
                or not isinstance(bound, int | float)
                or not (math.isfinite(bound) and bound > 0)
            ):
                raise ParameterError(f"limit {name} must be a number > 0, got {bound!r}")


@dataclasses.dataclass
class TuneResult:
    """The finished search."""

    spec: TuneSpec
    space: tuple[SearchDim, ...]
    trials: list[dict[str, Any]]
    """Per trial: ``number``, ``params``, ``objective``, ``feasible``, ``status``,
    ``message``, ``peak_torque``."""
    best: dict[str, Any] | None
    """The best feasible trial (as in ``trials``) with its ``gains`` table; None if none."""
    importances: dict[str, float] | None
    scenario_tables: dict[str, Any]
    """The scenario's merged tables with the best gains, as written to scenario.toml."""
    storage: str = "memory"
    """The Optuna storage (URL without password) that holds the trials."""
    study_name: str = ""
    """The Optuna study's name there."""


def resolve_space(controller: str, space: tuple[SearchDim, ...] | None) -> tuple[SearchDim, ...]:
    """The dimensions to search, each checked against the controller's gains."""
    cls = CONTROLLERS[controller]
    dims = cls.search_space if space is None else tuple(space)
    if not dims:
        raise ParameterError(f"the search space of {controller} is empty")
    defaults = cls.gains_type()
    fields = {f.name for f in dataclasses.fields(cls.gains_type)}
    seen: set[str] = set()
    tied: set[str] = set()
    entries: set[str] = set()
    for dim in dims:
        name, index = dim.field
        if name not in fields:
            raise ParameterError(
                f"unknown gain {dim.name!r} of controller {controller} in the "
                f"search space; gains: {', '.join(sorted(fields))}"
            )
        value = getattr(defaults, name)
        if index is None and isinstance(value, tuple) != dim.tied:
            raise ParameterError(
                f"gain {controller}.{name} is a vector: tune its entries "
                f"{name}[1] .. {name}[{len(value)}] or all of them as {name}[*]"
                if isinstance(value, tuple)
                else f"{dim.name}: {controller}.{name} is a scalar: tune it as {name}"
            )
        if index is not None and (not isinstance(value, tuple) or index >= len(value)):
            size = len(value) if isinstance(value, tuple) else "no"
            raise ParameterError(f"{dim.name}: {controller}.{name} has {size} entries")
        probe = value[0] if dim.tied else value[index] if index is not None else value
        if isinstance(probe, bool) or not isinstance(probe, int | float | type(None)):
            raise ParameterError(f"gain {controller}.{name} is not a number and cannot be tuned")
        if dim.name in seen:
            raise ParameterError(f"{dim.name} appears twice in the search space")
        if index is not None and name in tied or dim.tied and name in entries:
            raise ParameterError(f"{name}[*] and an entry of {name} both in the search space")
        seen.add(dim.name)
        (tied if dim.tied else entries).add(name)
    return dims


def gains_table(
    scenario: Scenario,
    plant: str,
    controller: str,
    dims: tuple[SearchDim, ...],
    values: dict[str, float],
) -> dict[str, Any]:
    """The fields of the controller's gain table that ``values`` set (whole vectors)."""
    gains = make_controller(controller, scenario, plant).gains
    table: dict[str, Any] = {}
    for dim in dims:
        name, index = dim.field
        if dim.tied:
            table[name] = [float(values[dim.name])] * len(getattr(gains, name))
        elif index is None:
            table[name] = (int if dim.integer else float)(values[dim.name])
        else:
            vec = table.setdefault(name, [float(v) for v in getattr(gains, name)])
            vec[index] = float(values[dim.name])
    return table


def with_gains(scenario: Scenario, controller: str, table: dict[str, Any]) -> dict[str, Any]:
    """The scenario's merged tables with ``table`` merged into the controller's."""
    data = dict(scenario.raw)
    data[controller] = {**dict(data.get(controller, {})), **table}
    return data


def within(
    m: Mapping[str, Any], u_max: float | None, limits: tuple[tuple[str, float], ...] = ()
) -> bool:
    """Whether the metrics (of a run or a study row) make a feasible trial."""
    return bool(
        m["status"] == "ok"
        and m["constraints_satisfied"]
        and (u_max is None or m["peak_torque"] <= u_max)
        and all(m.get(k) is not None and m[k] <= v for k, v in limits)
    )


def evaluate(
    scenario: Scenario,
    plant: str,
    controller: str,
    u_max: float | None = None,
    limits: tuple[tuple[str, float], ...] = (),
) -> tuple[float, bool, Mapping[str, Any]]:
    """(objective, feasible, metrics) of one run; the objective is the RMSE [rad]."""
    m = simulate(scenario, plant, controller).metrics
    feasible = within(m, u_max, limits)
    rmse = m["rmse"]
    objective = float(rmse) if rmse is not None and math.isfinite(rmse) else math.inf
    return objective, feasible, m


def start_values(
    scenario: Scenario, plant: str, controller: str, dims: tuple[SearchDim, ...]
) -> dict[str, float]:
    """The scenario's own gains at each dimension, clipped into its bounds (trial 0).

    A tied dimension (``NAME[*]``) starts at the vector's first entry.
    """
    gains = make_controller(controller, scenario, plant).gains
    out = {}
    for dim in dims:
        name, index = dim.field
        value = getattr(gains, name)
        value = float(value[0] if dim.tied else value[index] if index is not None else value)
        out[dim.name] = min(max(value, dim.low), dim.high)
    return out


def robust_study(
    spec: TuneSpec, table: dict[str, Any], samples: int | None = None, seed: int | None = None
) -> Study:
    """The Monte Carlo set of ``spec`` for the gains ``table`` (another seed: held out)."""
    gains = tuple((f"{spec.controller}.{k}", v) for k, v in table.items())
    return Study(
        scenario=spec.scenario,
        samples=samples or spec.robust,
        seed=spec.robust_seed if seed is None else seed,
        vary=spec.robust_vary,
        overrides=(*spec.overrides.items(), *gains),
        controller=spec.controller,
        plant=spec.plant,
    )


def evaluate_robust(spec: TuneSpec, table: dict[str, Any]) -> tuple[float, bool, Mapping[str, Any]]:
    """(objective, feasible, metrics) over the robust set: the worst or mean RMSE.

    Feasible only if every sample is; ``metrics`` names the worst (or first infeasible)
    sample and the largest peak torque.
    """
    rows = run_study(robust_study(spec, table), workers=spec.workers).rows
    ok = [within(r, spec.u_max, spec.limits) for r in rows]
    rmse = [r["rmse"] if r["rmse"] is not None else math.inf for r in rows]
    value = max(rmse) if spec.robust_stat == "worst" else float(np.mean(rmse))
    worst = rows[int(np.argmax(np.where(ok, rmse, np.inf)))] if all(ok) else rows[ok.index(False)]
    return (
        float(value),
        bool(all(ok)),
        {
            "status": worst["status"],
            "message": f"worst of {len(rows)}: {worst['message']}",
            "peak_torque": max((r["peak_torque"] or 0.0) for r in rows),
        },
    )


def spec_identity(spec: TuneSpec) -> dict[str, Any]:
    """What a continued tuning study must share with the stored one (all but the budget).

    The spec's fields but ``trials`` (a study may be continued to more trials) and
    ``workers``, the SHA-256 of the resolved scenario and the versions that compute a trial.
    """
    from slfm_mujoco.sim.provenance import _versions

    tables = load_scenario(spec.scenario, spec.overrides).raw
    versions = _versions()
    return {
        "controller": spec.controller,
        "scenario": str(spec.scenario),
        "scenario_sha256": hashlib.sha256(
            json.dumps(tables, sort_keys=True, default=str).encode()
        ).hexdigest(),
        "plant": spec.plant,
        "seed": spec.seed,
        "set": [[k, v] for k, v in spec.overrides.items()],
        "space": None if spec.space is None else [dataclasses.asdict(d) for d in spec.space],
        "u_max": spec.u_max,
        "limits": [list(x) for x in spec.limits],
        "robust": spec.robust,
        "robust_vary": [f"{v.key}={v.describe()}" for v in spec.robust_vary],
        "robust_seed": spec.robust_seed,
        "robust_stat": spec.robust_stat,
        "start_from_scenario": spec.start_from_scenario,
        "versions": {k: versions[k] for k in ("slfm_mujoco", "mujoco", "numpy")},
    }


def default_study_name(spec: TuneSpec) -> str:
    """``tune-CONTROLLER-SCENARIO-PLANT``: the Optuna study of a tuning run.

    Without the seed: like every other field, a changed seed is refused (naming the
    difference), not silently begun as a second study beside the first in ``tune.db``.
    """
    return f"tune-{spec.controller}-{Path(str(spec.scenario)).stem}-{spec.plant}"


def open_study(
    spec: TuneSpec, storage: str | None = None, study_name: str | None = None
) -> optuna.Study:
    """The Optuna study of ``spec`` in ``storage`` (an RDB URL; None: in memory).

    A study of that name is continued if its recorded spec (:func:`spec_identity`, a user
    attribute) is this one, refused with what differs otherwise. Trials left RUNNING by a
    killed process are marked FAIL (this process holds the ``--out`` lock; nothing else
    runs them), which TPE ignores.
    """
    from slfm_mujoco.studies.study_store import differences

    name = study_name if study_name is not None else default_study_name(spec)
    if not isinstance(name, str) or not name.strip() or len(name) > 512:
        raise ParameterError(
            f"--study-name must be a non-empty name of at most 512 "
            f"characters, got {name[:40]!r}{'...' if len(name) > 40 else ''}"
            f" ({len(name)} characters)"
        )
    identity = spec_identity(spec)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            study = optuna.create_study(
                storage=storage, study_name=name, direction="minimize", load_if_exists=True
            )
            stored = study.user_attrs.get(SPEC_ATTR)
            if stored is None:
                if study.trials:
                    raise SlfmError(
                        f"the Optuna study {name!r} in --storage was not made by "
                        f"slfm tune; choose another --study-name"
                    )
                study.set_user_attr(SPEC_ATTR, identity)
            elif diff := differences(stored, json.loads(json.dumps(identity))):
                raise SlfmError(
                    f"the Optuna study {name!r} in --storage is another search "
                    f"({'; '.join(diff)}); run the command that began it, or choose "
                    f"another --study-name"
                )
            for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
                study.tell(t.number, state=TrialState.FAIL)
    except SlfmError:
        raise
    except Exception as exc:  # noqa: BLE001 - SQLAlchemy and driver errors of a bad URL
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SlfmError(f"cannot open --storage {_shown(storage)!r}: {reason}") from None
    if study.direction != optuna.study.StudyDirection.MINIMIZE:
        raise SlfmError(
            f"the Optuna study {name!r} in --storage maximizes; choose another --study-name"
        )
    return study


def _shown(storage: str | None) -> str:
    """The storage URL without its password."""
    if storage is None:
        return "memory"
    try:
        from sqlalchemy.engine import make_url

        return make_url(storage).render_as_string(hide_password=True)
    except Exception:  # noqa: BLE001 - not a URL at all: show it as given
        return str(storage)


SPEC_ATTR = "slfm_tune_spec"
"""User attribute of the Optuna study that records :func:`spec_identity`."""
RECORD_ATTR = "slfm_record"
"""User attribute of a trial: its row of search.json (number, feasibility, gains...)."""


def trial_sampler(seed: int, index: int) -> optuna.samplers.TPESampler:
    """The TPE sampler of the ``index``-th completed trial: seeded from (seed, index).

    Optuna keeps the trials in its storage but not the sampler's random state: a study
    resumed with ``TPESampler(seed=seed)`` draws from a fresh generator, so its later trials
    differ from an uninterrupted run's. A sampler per trial, seeded by
    ``SeedSequence(seed, spawn_key=(index,))``, makes trial ``index`` a function of the
    seed and the trials before it alone, which a resumed study shares.
    """
    word = np.random.SeedSequence(seed, spawn_key=(index,)).generate_state(1)[0]
    return optuna.samplers.TPESampler(seed=int(word))


def completed_records(study: optuna.Study) -> list[dict[str, Any]]:
    """The records of the study's completed trials, in order of ``number``.

    ``number`` counts completed trials (0, 1, ...); it is Optuna's trial number in a study
    that was never interrupted, and skips the FAIL trials a killed run leaves.
    """
    out = []
    for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        record = dict(t.user_attrs.get(RECORD_ATTR) or {})
        if "number" not in record or "objective" not in record:
            raise SlfmError(
                f"trial {t.number} of the Optuna study {study.study_name!r} was "
                f"not made by slfm tune; choose another --study-name"
            )
        record["objective"] = math.inf if record["objective"] is None else record["objective"]
        out.append(record)
    out.sort(key=lambda r: r["number"])
    if [r["number"] for r in out] != list(range(len(out))):
        raise SlfmError(
            f"the Optuna study {study.study_name!r} has gaps in its trials; choose "
            f"another --study-name"
        )
    return out


def check_spec(spec: TuneSpec) -> tuple[tuple[SearchDim, ...], Scenario]:
    """(dimensions, scenario) of ``spec``; a one-line error for a bad space or gain table."""
    dims = resolve_space(spec.controller, spec.space)
    base = load_scenario(spec.scenario, spec.overrides)
    make_controller(spec.controller, base, spec.plant)  # a bad gain table fails here, once
    return dims, base


def tune(
    spec: TuneSpec,
    progress: bool = False,
    storage: str | None = None,
    study_name: str | None = None,
) -> TuneResult:
    """Run the search of ``spec``; see the module docstring.

    Args:
        spec: What to tune.
        progress: Show a progress bar.
        storage: Optuna RDB URL (``sqlite:///DIR/tune.db``); a study found there under
            ``study_name`` is continued to ``spec.trials`` completed trials. None: in memory.
        study_name: Default :func:`default_study_name`.
    """
    dims, base = check_spec(spec)
    study = open_study(spec, storage, study_name)
    records = completed_records(study)

    def objective(trial: optuna.Trial, index: int) -> tuple[float, dict[str, Any]]:
        values = {
            d.name: (
                trial.suggest_int(d.name, int(d.low), int(d.high), log=d.log)
                if d.integer
                else trial.suggest_float(d.name, d.low, d.high, log=d.log)
            )
            for d in dims
        }
        table = gains_table(base, spec.plant, spec.controller, dims, values)
        try:
            if spec.robust:
                value, feasible, m = evaluate_robust(spec, table)
            else:
                scenario = scenario_from_dict(with_gains(base, spec.controller, table))
                value, feasible, m = evaluate(
                    scenario, spec.plant, spec.controller, spec.u_max, spec.limits
                )
        except SlfmError as exc:  # e.g. a gain combination its controller refuses
            value, feasible, m = (
                math.inf,
                False,
                {"status": "rejected", "message": str(exc), "peak_torque": None},
            )
        trial.set_constraint("infeasible", 0.0 if feasible else 1.0)
        record = {
            "number": index,
            "params": values,
            "objective": value,
            "feasible": feasible,
            "status": m["status"],
            "message": m["message"],
            "peak_torque": m["peak_torque"],
            "gains": table,
        }
        trial.set_user_attr(
            RECORD_ATTR, {**record, "objective": value if math.isfinite(value) else None}
        )
        # TPE models finite values only; an infeasible trial is also marked by the constraint.
        return (value if math.isfinite(value) else 1e3), record

    bar = tqdm(
        total=spec.trials,
        initial=min(len(records), spec.trials),
        desc=f"tune {spec.controller}",
        disable=not progress,
        unit="trial",
        leave=False,
    )
    with bar, warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        while len(records) < spec.trials:
            index = len(records)
            waiting = study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
            if index == 0 and spec.start_from_scenario and not waiting:
                study.enqueue_trial(start_values(base, spec.plant, spec.controller, dims))
            study.sampler = trial_sampler(spec.seed, index)
            trial = study.ask()
            value, record = objective(trial, index)
            study.tell(trial, value)
            records.append(record)
            bar.update(1)
    records = records[: spec.trials]
    feasible = [r for r in records if r["feasible"]]
    best = min(feasible, key=lambda r: (r["objective"], r["number"])) if feasible else None
    tables = with_gains(base, spec.controller, best["gains"]) if best else dict(base.raw)
    if best is not None:
        tables["name"] = f"tuned-{spec.controller}-{base.name}"
        tables["description"] = (
            f"{base.description}; {spec.controller} gains tuned by "
            f"slfm tune ({spec.trials} trials, seed {spec.seed})"
        )
        tables["tuning"] = {
            "controller": spec.controller,
            "plant": spec.plant,
            "base": str(spec.scenario),
            "trials": spec.trials,
            "seed": spec.seed,
            "best_trial": best["number"],
            "objective": best["objective"],
            "objective_name": f"{spec.robust_stat} rmse over {spec.robust} "
            f"samples (seed {spec.robust_seed})"
            if spec.robust
            else "rmse",
            **({"u_max": spec.u_max} if spec.u_max is not None else {}),
            **({"limits": dict(spec.limits)} if spec.limits else {}),
            **(
                {
                    "robust": {
                        "samples": spec.robust,
                        "seed": spec.robust_seed,
                        "stat": spec.robust_stat,
                        "vary": {v.key: v.describe() for v in spec.robust_vary},
                    }
                }
                if spec.robust
                else {}
            ),
        }
    return TuneResult(
        spec=spec,
        space=dims,
        trials=records,
        best=best,
        importances=_importances(study, dims),
        scenario_tables=tables,
        storage=_shown(storage),
        study_name=study.study_name,
    )


def _importances(study: optuna.Study, dims: tuple[SearchDim, ...]) -> dict[str, float] | None:
    """PED-ANOVA importances of the parameters (Optuna, no extra dependency).

    How much each parameter's distribution in the best 10 % of trials differs from all
    trials; None with fewer than 10 finished trials.
    """
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if len(done) < 10 or len({t.value for t in done}) < 2:
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = optuna.importance.get_param_importances(
                study, evaluator=optuna.importance.PedAnovaImportanceEvaluator()
            )
    except (RuntimeError, ValueError, ZeroDivisionError):
        return None
    return {d.name: float(result.get(d.name, 0.0)) for d in dims}


def search_report(result: TuneResult) -> dict[str, Any]:
    """The content of ``search.json``."""
    spec = result.spec
    best = result.best
    return {
        "controller": spec.controller,
        "scenario": str(spec.scenario),
        "plant": spec.plant,
        "trials": spec.trials,
        "seed": spec.seed,
        "overrides": spec.overrides,
        "u_max": spec.u_max,
        "limits": dict(spec.limits),
        "objective": "rmse",
        "space": [dataclasses.asdict(d) for d in result.space],
        "best": best,
        "feasible_trials": int(sum(r["feasible"] for r in result.trials)),
        "importances": result.importances,
        "history": [
            {k: v for k, v in r.items() if k != "gains"}
            | {"objective": r["objective"] if math.isfinite(r["objective"]) else None}
            for r in result.trials
        ],
        "running_best": _running_best(result.trials),
        "optuna": {"storage": result.storage, "study_name": result.study_name},
    }


def _running_best(trials: list[dict[str, Any]]) -> list[float | None]:
    out, best = [], np.inf
    for r in trials:
        if r["feasible"]:
            best = min(best, r["objective"])
        out.append(None if not np.isfinite(best) else float(best))
    return out


def write_tuning(
    result: TuneResult, out: str | Path, final: str | Path | None = None
) -> dict[str, Path]:
    """Write ``scenario.toml`` (if a feasible trial exists) and ``search.json`` under out.

    ``final``: where ``out`` will be once committed, when ``out`` is the staging directory
    of a :class:`~slfm_mujoco.sim.run_dir.RunDirectory` (the scenario's header names it).
    """
    out = Path(out)
    shown = Path(final) if final is not None else out
    paths = {"search": write_json(out / SEARCH_FILE, search_report(result))}
    if result.best is not None:
        spec = result.spec
        header = (
            f"Written by slfm tune: {spec.controller} on {spec.plant}, scenario "
            f"{spec.scenario}, {spec.trials} trials, seed {spec.seed}.\n"
            f"Reproduce: slfm simulate --scenario {shown / SCENARIO_FILE} --plant "
            f"{spec.plant} --controller {spec.controller}"
        )
        text = scenario_toml(result.scenario_tables, header)
        path = out / SCENARIO_FILE
        with atomic_path(path) as tmp:
            Path(tmp).write_text(text)
        paths["scenario"] = path
    return paths
