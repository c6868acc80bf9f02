"""slfm compare: the controllers on one plant, beside the paper's Table 2.

Runs every registered controller (or those named with --controller) and writes one run
directory per controller, compare.json and compare-SCENARIO.md (the table).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from slfm_mujoco.cli.common import print_json
from slfm_mujoco.cli.simulate import add_run_options, overrides
from slfm_mujoco.control import check_controller
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.compare import compare, table_file, write_compare
from slfm_mujoco.sim.plants import check_plant
from slfm_mujoco.sim.run_dir import RunDirectory, check_out

DEFAULT_SCENARIO = "table2-tuned"


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``compare``."""
    p = sub.add_parser(
        "compare",
        help="run the controllers on one plant; table beside the paper's",
        description=__doc__,
    )
    add_run_options(p, DEFAULT_SCENARIO)
    p.add_argument(
        "--controller",
        action="append",
        default=None,
        metavar="NAME",
        help="a controller to run (repeatable; default every registered one)",
    )
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="directory to write (default runs/compare-SCENARIO-PLANT)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """0 once every run is written, whatever the statuses; 2 for bad input."""
    check_plant(args.plant)
    for name in args.controller or ():
        check_controller(name)
    scenario = load_scenario(args.scenario, overrides(args))
    out = check_out(
        args.out if args.out is not None else Path("runs") / f"compare-{scenario.name}-{args.plant}"
    )
    results = compare(scenario, args.plant, args.segments, not args.quiet, args.controller)
    with RunDirectory(out) as stage:
        metrics, table = write_compare(stage, scenario, args.plant, results, args.full_trace)
    if args.json:
        print_json({"controllers": metrics, "paper": scenario.paper})
    else:
        print(f"scenario {scenario.name} on {args.plant}:")
        print(table, end="")
        print(f"wrote {out}/ (table: {table_file(scenario.name)})")
    return 0
