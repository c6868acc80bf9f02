"""slfm plot: the figures of saved runs, as PNG files.

One RUN_DIR: its figures (a directory of runs, as slfm compare writes: each run's figures
and the comparison across them). Several: the runs overlaid, each labelled by what differs
in its metadata from the others (controller, plant, a gain, ...).

--html (one RUN_DIR): also RUN_DIR/report.html (and report.md, the same text): how each run
ended, the run's figures inline and every video in RUN_DIR (slfm render RUN_DIR --out
RUN_DIR/arm.mp4) in a player; relative links only, so the folder can be zipped and opened
anywhere.
"""

from __future__ import annotations

import argparse


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``plot``."""
    p = sub.add_parser(
        "plot",
        help="write the figures of saved runs as PNG; overlay several",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "run_dirs",
        nargs="+",
        metavar="RUN_DIR",
        help="run directory (with trace.npz) or a directory of run directories; "
        "two or more run directories are overlaid",
    )
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="where to write the figures (default RUN_DIR/figures for one run, "
        "runs/overlay for several)",
    )
    p.add_argument("--dpi", type=int, default=120, help="resolution (default 120)")
    p.add_argument(
        "--html",
        action="store_true",
        help="also write RUN_DIR/report.html (and .md): the figures inline, the "
        "videos in RUN_DIR in a player (one RUN_DIR; figures inside it)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write the figures and list them."""
    from pathlib import Path

    from slfm_mujoco.errors import SlfmError

    if not 20 <= args.dpi <= 600:
        raise SlfmError(f"--dpi must be between 20 and 600, got {args.dpi}")
    if args.html and len(args.run_dirs) > 1:
        raise SlfmError(f"--html takes one RUN_DIR (its page), got {len(args.run_dirs)}")
    for run_dir in args.run_dirs:  # before matplotlib loads (issue 34: errors in 0.5 s)
        if not Path(run_dir).is_dir():
            raise SlfmError(f"run directory {str(run_dir)!r} does not exist")

    from slfm_mujoco.outputs.comparisons import plot_overlay
    from slfm_mujoco.outputs.figures import plot_run
    from slfm_mujoco.outputs.pages import check_inside, write_run_page

    if args.html and args.out is not None:
        check_inside(args.run_dirs[0], args.out)
    if len(args.run_dirs) == 1:
        paths = plot_run(args.run_dirs[0], args.out, dpi=args.dpi)
    else:
        paths = plot_overlay(args.run_dirs, args.out or "runs/overlay", dpi=args.dpi)
    if args.html:
        paths.append(write_run_page(args.run_dirs[0], paths))
    for path in paths:
        print(path)
    print(f"wrote {len(paths)} file(s)")
    return 0
