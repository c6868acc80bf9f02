"""slfm montecarlo: one scenario over a spread of parameters; samples.csv, summary.json.

The study directory also holds its figures and report.html (with report.md, the same text):
summary.json as tables and the figures inline, to open in a browser or share as a folder.

Distributions, seeds and sharding are those of slfm_mujoco.sim.montecarlo. Defaults come
from the scenario's [montecarlo] table, if it has one; flags override them (a --vary or
--grid replaces the table's entry for the same key).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tqdm import tqdm

from slfm_mujoco.cli.common import parse_assignments, print_json
from slfm_mujoco.cli.simulate import DEFAULT_SCENARIO
from slfm_mujoco.control import CONTROLLERS
from slfm_mujoco.outputs.figures import save_figure
from slfm_mujoco.outputs.pages import write_study_page
from slfm_mujoco.outputs.study import histogram_figure, metric_vs_key_figure, success_map_figure
from slfm_mujoco.sim.montecarlo import (
    GridAxis,
    Study,
    Vary,
    connect_dask,
    nominal_values,
    rows_to_csv,
    run_study,
    study_from_table,
)
from slfm_mujoco.sim.plants import PLANTS
from slfm_mujoco.sim.run_dir import RunDirectory, check_out
from slfm_mujoco.sim.scenario import load_scenario
from slfm_mujoco.sim.trace import atomic_path, write_json

DEFAULT_SAMPLES = 100


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``montecarlo``."""
    p = sub.add_parser("montecarlo", help="a Monte Carlo study over varied parameters",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default=DEFAULT_SCENARIO,
                   help=f"built-in name or PATH.toml (default {DEFAULT_SCENARIO})")
    p.add_argument("--samples", type=int, default=None,
                   help=f"runs (per grid point); default the [montecarlo] table's or "
                        f"{DEFAULT_SAMPLES}")
    p.add_argument("--seed", type=int, default=None, help="study seed (default 0)")
    p.add_argument("--vary", action="append", default=[], metavar="KEY=DIST",
                   help="e.g. plant.k_s=normal(1,0.1) (relative: nominal × draw), "
                        "plant.j_l=abs:uniform(0.03,0.035); uniform, normal, lognormal")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=a:b:n",
                   help="full-factorial sweep of one or two keys, n values from a to b")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario field for every sample, as in simulate")
    p.add_argument("--controller", choices=sorted(CONTROLLERS), default=None,
                   help="default the [montecarlo] table's or proposed")
    p.add_argument("--plant", choices=sorted(PLANTS), default=None,
                   help="default the [montecarlo] table's or mujoco")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: the machine's cores)")
    p.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="run the shards on a dask.distributed scheduler, e.g. "
                        "tcp://127.0.0.1:8786")
    p.add_argument("--out", default=None, metavar="DIR", help="study directory to write")
    p.add_argument("--json", action="store_true", help="print summary.json")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def build_study(args: argparse.Namespace) -> Study:
    """The study of the flags over the scenario's ``[montecarlo]`` table."""
    overrides = parse_assignments(args.set)
    table = load_scenario(args.scenario, overrides).raw.get("montecarlo", {})
    fields = study_from_table(args.scenario, table)
    vary = {v.key: v for v in fields.pop("vary")}
    vary.update({v.key: v for v in map(Vary.parse, args.vary)})
    grid = {g.key: g for g in fields.pop("grid")}
    grid.update({g.key: g for g in map(GridAxis.parse, args.grid)})
    for name in ("samples", "seed", "controller", "plant"):
        if getattr(args, name) is not None:
            fields[name] = getattr(args, name)
    fields.setdefault("samples", DEFAULT_SAMPLES)
    return Study(scenario=args.scenario, vary=tuple(vary.values()), grid=tuple(grid.values()),
                 overrides=tuple(overrides.items()), **fields)


def _figure_keys(rows: list[dict], keys: list[str]) -> list[str]:
    """Columns of the varied keys (the first element of a list-valued key)."""
    return [k if k in rows[0] else f"{k}[0]" for k in keys]


def _write_study(out: Path, study: Study, result) -> None:
    """samples.csv, summary.json, the figures and report.html (.md), into ``out`` (staged)."""
    with atomic_path(out / "samples.csv") as tmp:
        Path(tmp).write_text(rows_to_csv(result.rows))
    write_json(out / "summary.json", result.summary)
    keys = _figure_keys(result.rows, study.keys)
    figures = {"histograms": histogram_figure(result.rows, f"{study.scenario}, "
                                              f"{study.controller}: {study.size} samples")}
    if keys:
        figures["metric_vs_key"] = metric_vs_key_figure(result.rows, keys)
    if len(study.grid) == 2:
        figures["success_map"] = success_map_figure(result.rows,
                                                    (study.grid[0].key, study.grid[1].key))
    for name, fig in figures.items():
        save_figure(fig, out / "figures" / f"{name}.png")
    write_study_page(out)


def run(args: argparse.Namespace) -> int:
    """0 once the study is written; 2 for bad input (before anything runs)."""
    study = build_study(args)
    out = check_out(args.out if args.out is not None else Path("runs") /
                    f"montecarlo-{Path(study.scenario).stem}-{study.controller}")
    nominal_values(study)  # bad keys and values fail here, before a bar or a process
    client = connect_dask(args.dask) if args.dask else None
    try:
        with tqdm(total=study.size, desc=f"montecarlo {study.controller}", unit="sample",
                  disable=args.quiet, smoothing=0.1) as bar:
            result = run_study(study, workers=args.workers, dask=client, progress=bar.update)
    finally:
        if client is not None:
            client.close()
    with RunDirectory(out) as stage:
        _write_study(stage, study, result)
    s = result.summary
    if args.json:
        print_json(s)
    else:
        lo, hi = s["p_constraints_held_wilson95"]
        print(f"{study.controller} on {study.plant}, {study.scenario}: {s['samples']} samples "
              f"in {s['wall_time_s']:.1f} s ({s['samples_per_s']:.2f}/s), statuses "
              f"{s['statuses']}")
        print(f"  P(all constraints held) = {s['p_constraints_held']:.3f} "
              f"(Wilson 95 %: {lo:.3f} .. {hi:.3f})")
        for name in ("rmse", "peak_torque"):
            if s[name] is not None:
                q = s[name]
                print(f"  {name}: 5 % {q['q05']:.5g}, median {q['q50']:.5g}, 95 % {q['q95']:.5g}")
        w = s["worst_sample"]
        print(f"  worst: sample {w['sample']} ({w['status']}, rmse {w['rmse']})")
        print(f"  wrote {out}/")
    return 0
