"""``slfm compare``: every registered controller on one plant, beside the paper's Table 2."""

from __future__ import annotations

import argparse
from pathlib import Path

from slfm_mujoco.cli.common import parse_assignments, print_json
from slfm_mujoco.cli.simulate import add_run_options
from slfm_mujoco.sim.compare import compare, write_compare
from slfm_mujoco.sim.scenario import load_scenario


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``compare``."""
    p = sub.add_parser("compare", help="run proposed, DSC, SMC and LQR; table beside the paper's",
                       description=__doc__)
    add_run_options(p)
    p.set_defaults(func=run, scenario="table2-tuned")


def run(args: argparse.Namespace) -> int:
    """0 once every run is written, whatever the statuses; 2 for bad input."""
    scenario = load_scenario(args.scenario, parse_assignments(args.set))
    out = Path(args.out) if args.out else Path("runs") / f"compare-{scenario.name}-{args.plant}"
    results = compare(scenario, args.plant, args.segments, not args.quiet)
    metrics, table = write_compare(out, scenario, args.plant, results)
    if args.json:
        print_json({"controllers": metrics, "paper": scenario.paper})
    else:
        print(f"scenario {scenario.name} on {args.plant}:")
        print(table, end="")
        print(f"wrote {out}/")
    return 0
