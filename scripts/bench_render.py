"""Benchmark: video rendering speed, by render setting and with and without the panel.

Renders the same synthetic swing (no simulation: the renderer reads traces only) in one
process and prints frames per second, side by side:

* ``--settings``: the arm view alone (no encoding, no panel), one row per render setting
  (multisampling, shadows, shadow map size, reflection), each as a ratio to the defaults;
  rounds alternate the settings' order and the best round is kept, so a loaded machine
  slows every row alike.
* otherwise: whole videos (render and encode) for one run and for a three-run comparison,
  each without and with ``panel``, and the render-only speed of the same frames, so that
  ``video / render`` shows what encoding still costs.

    python scripts/bench_render.py [--width 640] [--height 480] [--frames 90] [--samples 4]
    python scripts/bench_render.py --settings [--frames 60] [--rounds 2]
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from slfm_mujoco.outputs import render as R
from slfm_mujoco.outputs.video import frame_times, iter_frames, render_video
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


OLD = {"samples": 4, "shadowsize": 1024, "numslices": 28, "numstacks": 16}
"""The settings of the videos before issue 34: MuJoCo's multisampling and tessellation."""
SETTINGS: dict[str, dict] = {
    "defaults": {},
    "samples 4": {"samples": 4},
    "samples 2": {"samples": 2},
    "no shadows": {"shadows": False},
    "shadow map 1024": {"shadowsize": 1024},
    "shadow map 256": {"shadowsize": 256},
    "slices 28/16": {"numslices": 28, "numstacks": 16},
    "slices 12/6": {"numslices": 12, "numstacks": 6},
    "reflection": {"reflection": True},
    "before (4, 28/16)": OLD,
}
"""Render settings of ``--settings``: keyword arguments of :class:`ArmRenderer`, and the
model's ``vis.quality`` fields (shadow map size [px], slices and stacks of round geoms),
changed from the defaults (:data:`~slfm_mujoco.outputs.render.SHADOW_SIZE`,
:data:`~slfm_mujoco.outputs.render.SLICES`, :data:`~slfm_mujoco.outputs.render.STACKS`,
no multisampling with a software OpenGL)."""
CAPS = {"shadowsize": "SHADOW_SIZE", "numslices": "SLICES", "numstacks": "STACKS"}
"""``vis.quality`` field -> the renderer's cap on it."""


def render_only(traces: list[Trace], width: int, height: int, fps: float, **setting) -> float:
    """Frames per second of rendering the arm view of ``traces`` (no encoding)."""
    times = frame_times(traces, fps)
    models = [R.model_for_trace(tr) for tr in traces]
    caps = {name: getattr(R, name) for name in CAPS.values()}
    for field, cap in CAPS.items():
        if field in setting:
            value = setting.pop(field)
            for model in models:
                setattr(model.vis.quality, field, value)
            setattr(R, cap, max(caps[cap], value))
    colours = None if len(traces) == 1 else R.ARM_COLOURS[: len(traces)]
    try:
        with R.ArmRenderer(models, width, height, colours=colours, **setting) as renderer:
            frames = iter_frames(traces, times, renderer)
            next(frames)  # the first frame pays for the GL state
            began = time.perf_counter()
            n = sum(1 for _ in frames)
            return n / (time.perf_counter() - began)
    finally:
        for cap, value in caps.items():
            setattr(R, cap, value)


def bench_settings(args: argparse.Namespace) -> None:
    trace = [swing("proposed", 0.0, (args.frames - 1) / args.fps)]
    best = dict.fromkeys(SETTINGS, 0.0)
    for k in range(args.rounds):
        order = list(SETTINGS) if k % 2 == 0 else list(SETTINGS)[::-1]
        for name in order:
            setting = dict(SETTINGS[name])
            speed = render_only(trace, args.width, args.height, args.fps, **setting)
            best[name] = max(best[name], speed)
    print(
        f"arm view {args.width}x{args.height}, {args.frames} frames, camera "
        f"{R.DEFAULT_CAMERA}, best of {args.rounds} rounds (render only)"
    )
    print(f"{'setting':18} {'frames/s':>9} {'vs defaults':>12}")
    for name, speed in best.items():
        print(f"{name:18} {speed:9.2f} {speed / best['defaults']:12.2f}")


def bench_videos(args: argparse.Namespace) -> None:
    duration = (args.frames - 1) / args.fps
    cases = {"1 run": [swing("proposed", 0.0, duration)]}
    cases["3 runs"] = cases["1 run"] + [
        swing(c, p, duration) for c, p in (("dsc", 1.0), ("smc", 2.0))
    ]
    print(
        f"{args.frames} frames, arm view {args.width}x{args.height}, "
        f"samples {args.samples if args.samples is not None else 'default'}"
    )
    print(
        f"{'case':8} {'render only':>12} {'video, no panel':>16} {'video, panel':>13} "
        f"{'video/render':>13}   [frames/s]"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for name, traces in cases.items():
            options = {} if args.samples is None else {"samples": args.samples}
            alone = render_only(traces, args.width, args.height, args.fps, **options)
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
                f"{name:8} {alone:12.2f} {speed[0]:16.2f} {speed[1]:13.2f} "
                f"{speed[0] / alone:13.2f}   ({stats.backend})"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--frames", type=int, default=90)
    parser.add_argument("--fps", type=float, default=30.0)
    parser.add_argument("--samples", type=int, default=None)
    parser.add_argument("--settings", action="store_true", help="one row per render setting")
    parser.add_argument("--rounds", type=int, default=2, help="rounds of --settings")
    args = parser.parse_args()
    if args.settings:
        bench_settings(args)
    else:
        bench_videos(args)


if __name__ == "__main__":
    main()
