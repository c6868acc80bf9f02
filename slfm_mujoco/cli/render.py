"""slfm render: an offscreen video (H.264 MP4 or GIF) of a saved run, in real time."""

from __future__ import annotations

import argparse


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``render``."""
    p = sub.add_parser("render", help="render a saved run to an MP4 or GIF video",
                       description=__doc__)
    p.add_argument("run_dir", metavar="RUN_DIR", help="run directory with trace.npz")
    p.add_argument("--out", required=True, metavar="FILE", help="video file, .mp4 or .gif")
    p.add_argument("--width", type=int, default=640, help="frame width [px] (default 640)")
    p.add_argument("--height", type=int, default=480, help="frame height [px] (default 480)")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate [1/s] (default 30)")
    p.add_argument("--camera", default="top",
                   help="camera: top (default), perspective, another camera of the scene, "
                   "or free")
    p.add_argument("--start", type=float, default=None, help="first time shown [s]")
    p.add_argument("--end", type=float, default=None, help="last time shown [s]")
    p.add_argument("--quality", type=float, default=7.0, help="H.264 quality 0-10 (default 7)")
    p.add_argument("--samples", type=int, default=None,
                   help="anti-aliasing samples (default 4; 0 is ~2x faster, jagged)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Render the video and print its size and the rendering speed."""
    from slfm_mujoco.outputs.render import render_video
    from slfm_mujoco.sim.trace import Trace

    trace = Trace.load(args.run_dir)
    stats = render_video(trace, args.out, width=args.width, height=args.height, fps=args.fps,
                         camera=args.camera, start=args.start, end=args.end,
                         quality=args.quality, samples=args.samples)
    print(f"wrote {stats.path}: {stats.frames} frames, {stats.width}x{stats.height} at "
          f"{stats.fps:g} fps ({stats.frames / stats.fps:.2f} s)")
    print(f"rendered at {stats.frames_per_second:.1f} frames/s ({stats.backend}, "
          f"{stats.seconds:.1f} s wall)")
    return 0
