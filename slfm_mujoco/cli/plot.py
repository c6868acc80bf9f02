"""slfm plot: the figures of saved runs, as PNG files.

One RUN_DIR: its figures (a directory of runs, as slfm compare writes: each run's figures
and the comparison across them). Several: the runs overlaid, each labelled by what differs
in its metadata from the others (controller, plant, a gain, ...).
"""

from __future__ import annotations

import argparse


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``plot``."""
    p = sub.add_parser("plot", help="write the figures of saved runs as PNG; overlay several",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR",
                   help="run directory (with trace.npz) or a directory of run directories; "
                   "two or more run directories are overlaid")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="where to write the figures (default RUN_DIR/figures for one run, "
                   "runs/overlay for several)")
    p.add_argument("--dpi", type=int, default=120, help="resolution (default 120)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write the figures and list them."""
    from slfm_mujoco.errors import SlfmError
    from slfm_mujoco.outputs.figures import plot_overlay, plot_run

    if not 20 <= args.dpi <= 600:
        raise SlfmError(f"--dpi must be between 20 and 600, got {args.dpi}")
    if len(args.run_dirs) == 1:
        paths = plot_run(args.run_dirs[0], args.out, dpi=args.dpi)
    else:
        paths = plot_overlay(args.run_dirs, args.out or "runs/overlay", dpi=args.dpi)
    for path in paths:
        print(path)
    print(f"wrote {len(paths)} file(s)")
    return 0
