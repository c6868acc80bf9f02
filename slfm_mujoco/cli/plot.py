"""``slfm plot``: the figures of a saved run (or of a directory of runs), as PNG files."""

from __future__ import annotations

import argparse


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``plot``."""
    p = sub.add_parser("plot", help="write the figures of a saved run as PNG",
                       description=__doc__)
    p.add_argument("run_dir", metavar="RUN_DIR",
                   help="run directory (with trace.npz) or a directory of run directories")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="where to write the figures (default RUN_DIR/figures)")
    p.add_argument("--dpi", type=int, default=120, help="resolution (default 120)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write the figures and list them."""
    from slfm_mujoco.errors import SlfmError
    from slfm_mujoco.outputs.figures import plot_run

    if not 20 <= args.dpi <= 600:
        raise SlfmError(f"--dpi must be between 20 and 600, got {args.dpi}")
    paths = plot_run(args.run_dir, args.out, dpi=args.dpi)
    for path in paths:
        print(path)
    print(f"wrote {len(paths)} file(s)")
    return 0
