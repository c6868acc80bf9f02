"""slfm reproduce: every run, figure, table and video; OUT/report.md and report.html show it all.

report.html is report.md rendered (the same text): the figures inline, the videos in players,
relative links only, so the folder can be zipped and opened in any browser.
"""

from __future__ import annotations

import argparse

from slfm_mujoco.cli.simulate import add_full_trace_option, add_settle_option, overrides


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``reproduce``."""
    p = sub.add_parser(
        "reproduce", help="run everything; write OUT/report.md and report.html", description=__doc__
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="output directory (report.md, report.html, reproduce.json, one folder per stage)",
    )
    p.add_argument(
        "--quick", action="store_true", help="shorten every run (simulation.t_end = 2 s), for tests"
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a field of every scenario, e.g. simulation.t_end=1",
    )
    add_settle_option(p)
    add_full_trace_option(p)
    p.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="worker processes, one stage each (default: one per core; 1: in this process)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """0 if every stage completed (a printed run that stops is a result), 1 if one failed."""
    if args.jobs is not None and args.jobs < 1:  # the upper bound, the stages', is reproduce's
        from slfm_mujoco.errors import SlfmError

        raise SlfmError(f"jobs must be an integer >= 1 (one per stage at most), got {args.jobs!r}")
    from slfm_mujoco.reproduce import reproduce

    summary = reproduce(
        args.out,
        quick=args.quick,
        overrides=overrides(args),
        jobs=args.jobs,
        progress=not args.quiet,
        full_trace=args.full_trace,
    )
    failed = [n for n, s in summary["stages"].items() if not s["ok"]]
    print(
        f"wrote {summary['report']} and {summary['report_html'].name} in "
        f"{summary['wall_time_s']:.1f} s"
        + (f"; failed stages: {', '.join(failed)}" if failed else "")
    )
    return 1 if failed else 0
