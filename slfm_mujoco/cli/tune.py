"""slfm tune: gain tuning with Optuna; writes a tuned scenario file and a search report.

Every trial is stored as it ends in an Optuna RDB storage, by default the SQLite file
DIR/tune.db: after any interruption the same command continues the study to --trials
completed trials and ends with the same trials and best trial as a run that never stopped
(each trial's TPE sampler is seeded from --seed and the trial's number; slfm_mujoco.studies.tune).
optuna-dashboard sqlite:///DIR/tune.db shows the study.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, cast

from slfm_mujoco.cli.common import parse_assignments
from slfm_mujoco.control.base import SearchDim
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.outputs.study import save_search_figure
from slfm_mujoco.sim.metrics import LIMIT_METRICS
from slfm_mujoco.sim.plants import PLANTS
from slfm_mujoco.sim.run_dir import RunDirectory, StudyDirectory, check_out
from slfm_mujoco.studies.montecarlo import Vary
from slfm_mujoco.studies.tune import (
    ROBUST_STATS,
    SEARCH_FILE,
    TUNE_DB,
    TuneSpec,
    check_spec,
    open_study,
    tune,
    write_tuning,
)


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``tune``."""
    p = sub.add_parser(
        "tune", help="tune a controller's gains (Optuna TPE, seeded)", description=__doc__
    )
    p.add_argument("--controller", required=True, help="proposed, dsc, smc, ...")
    p.add_argument("--scenario", required=True, help="built-in name or PATH.toml")
    p.add_argument("--trials", required=True, type=int, help="number of trials (the budget)")
    p.add_argument("--seed", type=int, default=0, help="TPE sampler seed (default 0)")
    p.add_argument(
        "--plant",
        choices=sorted(PLANTS),
        default="mujoco",
        help="plant to tune on (default mujoco)",
    )
    p.add_argument(
        "--param",
        action="append",
        metavar="NAME=LOW:HIGH[:log]",
        help="search this gain (e.g. c[1]=5:50:log; Gamma[*]=3:300:log ties a vector's "
        "entries to one value); if given, only these",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a scenario field before tuning",
    )
    p.add_argument(
        "--u-max",
        type=float,
        default=None,
        help="torque limit [N·m]: a trial whose peak |u| exceeds it is infeasible",
    )
    p.add_argument(
        "--limit",
        action="append",
        metavar="METRIC=VALUE",
        help="a trial whose METRIC exceeds VALUE is infeasible (e.g. "
        "max_abs_tip_deflection_after_settle=0.045); metrics: " + ", ".join(LIMIT_METRICS),
    )
    p.add_argument(
        "--robust",
        type=int,
        default=0,
        metavar="SAMPLES",
        help="objective over a Monte Carlo set of SAMPLES runs per trial",
    )
    p.add_argument(
        "--vary",
        action="append",
        metavar="KEY=DIST",
        help="what the robust set varies (default plant.k_s, plant.j_l, "
        "plant.b_eq = uniform(0.9, 1.1)); as for slfm montecarlo",
    )
    p.add_argument(
        "--robust-seed", type=int, default=1, help="seed of the robust set's samples (default 1)"
    )
    p.add_argument(
        "--robust-stat",
        choices=ROBUST_STATS,
        default="worst",
        help="objective over the robust set (default worst)",
    )
    p.add_argument(
        "--workers", type=int, default=1, help="processes for the robust set (default 1)"
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="directory to write (scenario.toml, search.json, search.png, and "
        f"the trials in {TUNE_DB} unless --storage is given)",
    )
    p.add_argument(
        "--storage",
        default=None,
        metavar="URL",
        help=f"Optuna RDB storage of the trials, e.g. sqlite:///study.db or "
        f"postgresql://... (default sqlite:///DIR/{TUNE_DB})",
    )
    p.add_argument(
        "--study-name",
        default=None,
        metavar="NAME",
        help="Optuna study name in the storage (default tune-CONTROLLER-SCENARIO-PLANT)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def parse_param(item: str) -> SearchDim:
    """``NAME=LOW:HIGH[:log]`` → :class:`SearchDim`."""
    name, sep, rest = item.partition("=")
    parts = rest.split(":")
    if (
        not sep
        or not name.strip()
        or len(parts) not in (2, 3)
        or (len(parts) == 3 and parts[2] != "log")
    ):
        raise SlfmError(f"--param expects NAME=LOW:HIGH or NAME=LOW:HIGH:log, got {item!r}")
    try:
        low, high = float(parts[0]), float(parts[1])
    except ValueError:
        raise SlfmError(
            f"--param {name.strip()}: LOW and HIGH must be numbers, got {rest!r}"
        ) from None
    return SearchDim(name.strip(), low, high, log=len(parts) == 3)


def parse_limits(items: list[str] | None) -> tuple[tuple[str, float], ...]:
    """``METRIC=VALUE`` items → ((metric, bound), ...); TuneSpec checks names and bounds."""
    out = []
    for item in items or ():
        name, sep, value = item.partition("=")
        try:
            bound = float(value)
        except ValueError:
            bound = None
        if not sep or bound is None:
            raise SlfmError(f"--limit expects METRIC=VALUE with a number, got {item!r}")
        out.append((name.strip(), bound))
    return tuple(out)


def _write(result, where: Path, out: Path) -> dict[str, Path]:
    """scenario.toml, search.json and search.png into ``where`` (``out`` once committed)."""
    paths = write_tuning(result, where, final=out)
    paths["figure"] = save_search_figure(where / SEARCH_FILE, where / "search.png")
    return {k: out / p.relative_to(where) for k, p in paths.items()}


def run(args: argparse.Namespace) -> int:
    """Exit 0 when the search is written (1 if no trial was feasible); 2 for bad input."""
    space = tuple(parse_param(p) for p in args.param) if args.param else None
    spec = TuneSpec(
        controller=args.controller,
        scenario=args.scenario,
        trials=args.trials,
        seed=args.seed,
        plant=args.plant,
        overrides=parse_assignments(args.set),
        space=space,
        u_max=args.u_max,
        limits=parse_limits(args.limit),
        robust=args.robust,
        robust_seed=args.robust_seed,
        robust_stat=args.robust_stat,
        workers=args.workers,
        **(
            {"robust_vary": tuple(Vary.parse(v) for v in args.vary)}
            if args.vary
            else cast(dict[str, Any], {})
        ),
    )
    out = check_out(args.out)
    check_spec(spec)  # bad input fails before --out is made
    if args.storage is not None:
        result = tune(spec, not args.quiet, args.storage, args.study_name)
        with RunDirectory(out) as stage:
            paths = _write(result, stage, out)
    else:
        directory = StudyDirectory(out, TUNE_DB)
        with directory as root:
            storage = f"sqlite:///{(root / TUNE_DB).resolve()}"
            open_study(spec, storage, args.study_name)  # refused: --out left as it was
            directory.keep()
            result = tune(spec, not args.quiet, storage, args.study_name)
            paths = _write(result, root, out)
    feasible = sum(r["feasible"] for r in result.trials)
    print(
        f"tune {spec.controller} on {spec.plant}, scenario {spec.scenario}: "
        f"{feasible}/{spec.trials} trials feasible"
    )
    if result.best is None:
        print(f"  no feasible trial; wrote {paths['search']}")
        return 1
    best = result.best
    params = ", ".join(f"{k} = {v:.4g}" for k, v in best["params"].items())
    print(f"  best trial {best['number']}: rmse {best['objective']:.6g} rad ({params})")
    if result.importances:
        top = sorted(result.importances.items(), key=lambda kv: -kv[1])[:3]
        print("  importances: " + ", ".join(f"{k} {v:.2f}" for k, v in top))
    print(f"  wrote {paths['scenario']}, {paths['search']}, {paths['figure']}")
    return 0
