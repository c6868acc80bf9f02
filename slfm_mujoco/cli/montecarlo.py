"""slfm montecarlo: one scenario over a spread of parameters; samples.csv, summary.json.

The study directory also holds its figures and report.html (with report.md, the same text):
summary.json as tables and the figures inline, to open in a browser or share as a folder.

Distributions, seeds and blocks are those of slfm_mujoco.studies.montecarlo. Defaults come
from the scenario's [montecarlo] table, if it has one; flags override them (a --vary or
--grid replaces the table's entry for the same key).

Each block of samples is written to DIR/blocks/ as it finishes; after any interruption the
same command (or --resume --out DIR) runs only the missing blocks and writes the same
samples.csv and summary.json as a run that never stopped (slfm_mujoco.studies.study_store). A
different study is never written into DIR: the command is refused, naming what differs.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from tqdm import tqdm

from slfm_mujoco.cli.common import parse_assignments, print_json
from slfm_mujoco.cli.simulate import DEFAULT_SCENARIO
from slfm_mujoco.control import CONTROLLERS
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.plants import PLANTS
from slfm_mujoco.sim.run_dir import StudyDirectory, check_out
from slfm_mujoco.studies.montecarlo import (
    GridAxis,
    Study,
    Vary,
    block_count,
    block_range,
    connect_dask,
    iter_blocks,
    nominal_values,
    study_from_table,
    summarize,
)
from slfm_mujoco.studies.study_store import (
    STUDY_FILE,
    SUMMARY_FILE,
    StudyStore,
    read_identity,
    study_from_identity,
)

DEFAULT_SAMPLES = 100


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``montecarlo``."""
    p = sub.add_parser(
        "montecarlo",
        help="a Monte Carlo study over varied parameters",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--scenario", default=None, help=f"built-in name or PATH.toml (default {DEFAULT_SCENARIO})"
    )
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        help=f"runs (per grid point); default the [montecarlo] table's or {DEFAULT_SAMPLES}",
    )
    p.add_argument("--seed", type=int, default=None, help="study seed (default 0)")
    p.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="KEY=DIST",
        help="e.g. plant.k_s=normal(1,0.1) (relative: nominal × draw), "
        "plant.j_l=abs:uniform(0.03,0.035), rig.seed=abs:integers(0,1000); "
        "uniform, normal, lognormal, integers",
    )
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=a:b:n",
        help="full-factorial sweep of one or two keys, n values from a to b",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a scenario field for every sample, as in simulate",
    )
    p.add_argument(
        "--controller",
        choices=sorted(CONTROLLERS),
        default=None,
        help="default the [montecarlo] table's or proposed",
    )
    p.add_argument(
        "--plant",
        choices=sorted(PLANTS),
        default=None,
        help="default the [montecarlo] table's or mujoco",
    )
    p.add_argument(
        "--block",
        type=int,
        default=None,
        help=f"samples per batch and per block file (default {Study.block})",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes (default: the machine's cores)",
    )
    p.add_argument(
        "--dask",
        default=None,
        metavar="ADDRESS",
        help="run the blocks on a dask.distributed scheduler, e.g. tcp://127.0.0.1:8786",
    )
    p.add_argument("--out", default=None, metavar="DIR", help="study directory to write")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the study in --out DIR (its own command if no study flag "
        "is given; otherwise the flags must describe the same study)",
    )
    p.add_argument("--json", action="store_true", help="print summary.json")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


STUDY_FLAGS = ("scenario", "samples", "seed", "vary", "grid", "set", "controller", "plant", "block")
"""The flags that define a study (the others say how to run it)."""


def build_study(args: argparse.Namespace) -> Study:
    """The study of the flags over the scenario's ``[montecarlo]`` table."""
    scenario = args.scenario if args.scenario is not None else DEFAULT_SCENARIO
    overrides = parse_assignments(args.set)
    table = load_scenario(scenario, overrides).raw.get("montecarlo", {})
    fields = study_from_table(scenario, table)
    vary = {v.key: v for v in fields.pop("vary")}
    vary.update({v.key: v for v in map(Vary.parse, args.vary)})
    grid = {g.key: g for g in fields.pop("grid")}
    grid.update({g.key: g for g in map(GridAxis.parse, args.grid)})
    for name in ("samples", "seed", "controller", "plant", "block"):
        if getattr(args, name) is not None:
            fields[name] = getattr(args, name)
    fields.setdefault("samples", DEFAULT_SAMPLES)
    return Study(
        scenario=scenario,
        vary=tuple(vary.values()),
        grid=tuple(grid.values()),
        overrides=tuple(overrides.items()),
        **fields,
    )


def resumed_study(args: argparse.Namespace) -> Study:
    """``--resume``: the study recorded in ``--out``, or the flags' if any study flag is given."""
    if args.out is None:
        raise SlfmError("--resume needs --out DIR, the study directory to continue")
    identity = read_identity(check_out(args.out))
    if identity is None:
        raise SlfmError(
            f"--resume: --out {args.out!r} holds no study ({STUDY_FILE} missing); "
            f"run the study's command without --resume to begin it"
        )
    if any(getattr(args, name) not in (None, []) for name in STUDY_FLAGS):
        return build_study(args)  # StudyStore refuses it if it differs
    return study_from_identity(identity)


def _figure_keys(columns: list[str], keys: list[str]) -> list[str]:
    """Columns of the varied keys (the first element of a list-valued key)."""
    return [k if k in columns else f"{k}[0]" for k in keys]


def _write_figures(store: StudyStore) -> None:
    """The figures of a finished study, from samples.csv."""
    from slfm_mujoco.outputs.plotting import save_figure  # matplotlib: once there is a study
    from slfm_mujoco.outputs.study import (
        histogram_figure,
        metric_vs_key_figure,
        study_table,
        success_map_figure,
    )

    study = store.study
    keys = _figure_keys(store.columns, study.keys)
    table = study_table(store.rows(), keys)
    figures = {
        "histograms": histogram_figure(
            table, f"{study.scenario}, {study.controller}: {study.size} samples"
        )
    }
    if keys:
        figures["metric_vs_key"] = metric_vs_key_figure(table, keys)
    if len(study.grid) == 2:
        figures["success_map"] = success_map_figure(table, (study.grid[0].key, study.grid[1].key))
    for name, fig in figures.items():
        save_figure(fig, store.root / "figures" / f"{name}.png")


def run(args: argparse.Namespace) -> int:
    """0 once the study is written; 2 for bad input (before anything runs)."""
    study = resumed_study(args) if args.resume else build_study(args)
    out = check_out(
        args.out
        if args.out is not None
        else Path("runs") / f"montecarlo-{Path(study.scenario).stem}-{study.controller}"
    )
    nominal_values(study)  # bad keys and values fail here, before a bar or a process
    start = time.perf_counter()
    directory = StudyDirectory(out, STUDY_FILE)
    with directory as root:
        store = StudyStore(root, study)
        if store.complete:
            store.remove_blocks()
        todo = [] if store.complete else store.missing()
        if len(todo) < block_count(study):
            directory.keep()
        ran = sum(len(block_range(study, k)) for k in todo)
        if todo:
            client = connect_dask(args.dask) if args.dask else None
            try:
                with tqdm(
                    total=study.size,
                    initial=study.size - ran,
                    unit="sample",
                    desc=f"montecarlo {study.controller}",
                    disable=args.quiet,
                    smoothing=0.1,
                ) as bar:
                    for k, rows in iter_blocks(study, todo, args.workers, client):
                        store.write_block(k, rows)
                        directory.keep()
                        bar.update(len(rows))
            finally:
                if client is not None:
                    client.close()
        wall = time.perf_counter() - start
        if not store.complete:
            store.write_samples()
            _write_figures(store)
            store.finish(summarize(study, store.rows()))
        if not (root / "report.html").is_file():  # the page of summary.json and the figures
            from slfm_mujoco.outputs.pages import write_study_page

            write_study_page(root)
    s = json.loads((out / SUMMARY_FILE).read_text())
    if args.json:
        print_json(s)
        return 0
    lo, hi = s["p_constraints_held_wilson95"]
    earlier = f", {study.size - ran} of them from an earlier run" if ran < study.size else ""
    rate = f"{ran} run in {wall:.1f} s ({ran / wall:.2f}/s)" if ran else "nothing left to run"
    print(
        f"{study.controller} on {study.plant}, {study.scenario}: {s['samples']} samples"
        f"{earlier}; {rate}; statuses {s['statuses']}"
    )
    print(
        f"  P(all constraints held) = {s['p_constraints_held']:.3f} "
        f"(Wilson 95 %: {lo:.3f} .. {hi:.3f})"
    )
    for name in ("rmse", "peak_torque"):
        if s[name] is not None:
            q = s[name]
            print(f"  {name}: 5 % {q['q05']:.5g}, median {q['q50']:.5g}, 95 % {q['q95']:.5g}")
    w = s["worst_sample"]
    print(f"  worst: sample {w['sample']} ({w['status']}, rmse {w['rmse']})")
    print(f"  wrote {out}/")
    return 0
