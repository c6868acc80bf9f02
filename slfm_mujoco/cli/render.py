"""slfm render: an offscreen video (H.264 MP4 or GIF) of saved runs, in real time.

One run directory: that run. Several: one arm per run in one scene, a colour and a legend
each, over the time span all of them cover (they must track the same reference).
"""

from __future__ import annotations

import argparse

from slfm_mujoco.errors import SlfmError


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``render``."""
    p = sub.add_parser(
        "render", help="render saved runs to an MP4 or GIF video", description=__doc__
    )
    p.add_argument(
        "run_dirs",
        nargs="+",
        metavar="RUN_DIR",
        help="run directory with trace.npz (several: a comparison)",
    )
    p.add_argument("--out", required=True, metavar="FILE", help="video file, .mp4 or .gif")
    p.add_argument("--width", type=int, default=640, help="frame width [px] (default 640)")
    p.add_argument(
        "--height",
        type=int,
        default=480,
        help="height of the arm view [px] (default 480; the panel is added)",
    )
    p.add_argument("--fps", type=float, default=30.0, help="frame rate [1/s] (default 30)")
    p.add_argument(
        "--camera",
        default="top+perspective",
        help="camera: top, perspective, another camera of the scene, free, or "
        "several joined by + side by side (default top+perspective)",
    )
    p.add_argument("--start", type=float, default=None, help="first time shown [s]")
    p.add_argument("--end", type=float, default=None, help="last time shown [s]")
    p.add_argument("--quality", type=float, default=7.0, help="H.264 quality 0-10 (default 7)")
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        help="anti-aliasing samples (default: 0 with a software OpenGL, ~2x faster; else 4)",
    )
    p.add_argument(
        "--panel",
        action="store_true",
        help="add a strip chart of y, y_d and u with a moving time cursor",
    )
    p.add_argument(
        "--labels",
        default=None,
        metavar="A,B,...",
        help="legend label per run, comma-separated (default: what differs in their metadata)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Render the video and print its size and the rendering speed."""
    from slfm_mujoco.outputs.video import render_video
    from slfm_mujoco.sim.trace import Trace

    traces = [Trace.load(d) for d in args.run_dirs]
    labels = None
    if args.labels is not None:
        labels = [s.strip() for s in args.labels.split(",")]
        if len(labels) != len(traces):
            raise SlfmError(
                f"--labels needs one label per run: {len(traces)} runs, {len(labels)} labels"
            )
    stats = render_video(
        traces,
        args.out,
        width=args.width,
        height=args.height,
        fps=args.fps,
        camera=args.camera,
        start=args.start,
        end=args.end,
        quality=args.quality,
        samples=args.samples,
        panel=args.panel,
        labels=labels,
    )
    print(
        f"wrote {stats.path}: {stats.frames} frames, {stats.width}x{stats.height} at "
        f"{stats.fps:g} fps ({stats.frames / stats.fps:.2f} s)"
    )
    if stats.arms > 1:
        print(
            f"{stats.arms} runs ({', '.join(stats.labels)}) on their common span "
            f"[{stats.start:g}, {stats.end:g}] s"
        )
    print(
        f"rendered at {stats.frames_per_second:.1f} frames/s ({stats.backend}, "
        f"{stats.seconds:.1f} s wall)"
    )
    return 0
