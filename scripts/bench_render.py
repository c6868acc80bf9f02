"""Benchmark: video rendering speed with and without the strip-chart panel, side by side.

Renders the same synthetic swing (no simulation: the renderer reads traces only) for one
run and for a three-run comparison, each without and with ``panel``, in one process, and
prints frames per second and the panel's cost as a ratio:

    python scripts/bench_render.py [--width 640] [--height 480] [--frames 90] [--samples 4]
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np

from slfm_mujoco.outputs.video import render_video
from slfm_mujoco.sim.trace import Trace


def swing(controller: str, phase: float, duration: float) -> Trace:
    t = np.linspace(0.0, duration, int(duration * 1000) + 1)
    y_d = 1.5 * np.sin(2 * t)
    alpha = 0.04 * np.sin(7 * t + phase)
    y = y_d + 0.05 * np.sin(9 * t + phase)
    x = np.stack([y, np.gradient(y, t), alpha, np.gradient(alpha, t)])
    meta = {
        "scenario": "bench",
        "plant": "mujoco",
        "controller": controller,
        "params": {},
        "status": "ok",
    }
    return Trace(
        t=t,
        x=x,
        y_d=y_d,
        u=np.sin(3 * t),
        kc=np.ones((4, t.size)),
        qpos=np.stack([y - alpha, alpha]),
        meta=meta,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--frames", type=int, default=90)
    parser.add_argument("--fps", type=float, default=30.0)
    parser.add_argument("--samples", type=int, default=None)
    args = parser.parse_args()
    duration = (args.frames - 1) / args.fps
    cases = {"1 run": [swing("proposed", 0.0, duration)]}
    cases["3 runs"] = cases["1 run"] + [
        swing(c, p, duration) for c, p in (("dsc", 1.0), ("smc", 2.0))
    ]
    print(
        f"{args.frames} frames, arm view {args.width}x{args.height}, "
        f"samples {args.samples if args.samples is not None else 'default'}"
    )
    print(f"{'case':8} {'no panel [frames/s]':>20} {'panel [frames/s]':>17} {'ratio':>6}")
    with tempfile.TemporaryDirectory() as tmp:
        for name, traces in cases.items():
            speed = []
            for panel in (False, True):
                stats = render_video(
                    traces,
                    Path(tmp) / "v.mp4",
                    args.width,
                    args.height,
                    args.fps,
                    samples=args.samples,
                    panel=panel,
                )
                speed.append(stats.frames_per_second)
            print(
                f"{name:8} {speed[0]:20.1f} {speed[1]:17.1f} {speed[0] / speed[1]:6.2f}"
                f"   ({stats.backend})"
            )


if __name__ == "__main__":
    main()
