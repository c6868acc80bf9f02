"""The ``slfm`` command line.

Each subcommand lives beside the code it drives and exposes ``add_subcommand(subparsers)``,
which registers its parser and sets ``func(args) -> int``. A user mistake raises
:class:`~slfm_mujoco.errors.SlfmError`; :func:`main` prints it on one line and exits 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from collections.abc import Sequence

from slfm_mujoco import __version__
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.sim.provenance import record_command

SUBCOMMAND_MODULES = (
    "slfm_mujoco.cli.simulate",
    "slfm_mujoco.cli.compare",
    "slfm_mujoco.cli.montecarlo",
    "slfm_mujoco.cli.validate",
    "slfm_mujoco.cli.frequencies",
    "slfm_mujoco.cli.plot",
    "slfm_mujoco.cli.render",
    "slfm_mujoco.cli.linearize",
    "slfm_mujoco.cli.reproduce",
    "slfm_mujoco.cli.scenarios",
    "slfm_mujoco.cli.tune",
)
"""Modules that each add one subcommand, in the order ``slfm --help`` lists them."""


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="slfm",
        description="Simulation and fractional-order adaptive control of a single-link "
        "flexible manipulator on MuJoCo.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                help="slfm COMMAND --help for its options")
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).add_subcommand(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; return the exit code (0 ok, 1 check failed, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    record_command(["slfm", *(sys.argv[1:] if argv is None else argv)])
    warnings.formatwarning = lambda message, *_, **__: f"slfm {args.command}: warning: {message}\n"
    try:
        return int(args.func(args))
    except SlfmError as exc:
        print(f"slfm {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"slfm {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `slfm simulate | head`: the reader left; not an error
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
