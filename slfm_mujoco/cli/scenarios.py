"""slfm scenarios and slfm scenario show: the built-in scenarios, and one fully resolved."""

from __future__ import annotations

import argparse

from slfm_mujoco.cli.simulate import overrides
from slfm_mujoco.scenario.scenario import builtin_scenarios, load_scenario
from slfm_mujoco.scenario.scenario_toml import resolved_toml


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``scenarios`` and ``scenario``."""
    p = sub.add_parser(
        "scenarios",
        help="list the built-in scenarios with their descriptions",
        description="List the built-in scenarios (use one with --scenario NAME).",
    )
    p.set_defaults(func=run_list)
    p = sub.add_parser(
        "scenario",
        help="print a scenario with every default resolved",
        description="slfm scenario show NAME: the scenario as TOML with every "
        "default resolved; save it, edit it and run it with --scenario FILE.toml.",
    )
    actions = p.add_subparsers(
        dest="action", required=True, metavar="ACTION", help="show: print the scenario"
    )
    show = actions.add_parser(
        "show",
        help="print the fully resolved TOML",
        description="Print the scenario as TOML, every default resolved.",
    )
    show.add_argument("scenario", metavar="NAME", help="built-in name or PATH.toml")
    show.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a scenario field first, as in simulate (repeatable)",
    )
    show.set_defaults(func=run_show, settle=None)


def run_list(args: argparse.Namespace) -> int:
    """Print one line per built-in scenario."""
    names = builtin_scenarios()
    width = max(len(n) for n in names)
    for name in names:
        print(f"{name:<{width}}  {load_scenario(name).description}")
    return 0


def run_show(args: argparse.Namespace) -> int:
    """Print the resolved TOML."""
    print(resolved_toml(load_scenario(args.scenario, overrides(args))), end="")
    return 0
