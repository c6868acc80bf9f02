"""Videos and frames of saved runs, in real time: the arms, their strip chart, a legend.

Reads only :class:`~slfm_mujoco.sim.trace.Trace` objects and draws them with
:class:`~slfm_mujoco.outputs.render.ArmRenderer`. Frames are sampled at the video's frame
rate (qpos interpolated in time) so playback is real time; several runs are drawn over the
span they all cover, one arm per run, each labelled by
:func:`~slfm_mujoco.outputs.labels.default_labels`.
"""

from __future__ import annotations

import dataclasses
import math
import os
import queue
import shutil
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.outputs.labels import default_labels
from slfm_mujoco.outputs.panel import StripChart, panel_height
from slfm_mujoco.outputs.render import (
    ARM_COLOURS,
    DEFAULT_CAMERA,
    TRAIL_POINTS,
    VIDEO_FORMATS,
    ArmRenderer,
    check_frame_size,
    model_for_trace,
)
from slfm_mujoco.sim.trace import Trace, atomic_path

MIN_FPS = 1.0
"""Slowest frame rate [1/s]: slower, a real-time video of a 20 s run is a slide show of a
handful of frames (and a GIF's frame duration, 1000/fps ms, passes a minute at 0.016)."""
ENCODER_QUEUE = 8
"""Most frames rendered ahead of the encoder thread: enough to ride out ffmpeg's stalls,
few enough to hold a few MB (8 frames of 640x720 RGB are 11 MB)."""
REFERENCE_TOLERANCE = 1e-3
"""Largest |y_d| difference [rad] between compared runs over their common span: far below
what a frame or the strip chart shows, far above the interpolation error between two runs'
sample grids (one ghost and one y_d curve are drawn for all)."""


def as_traces(traces: Trace | Sequence[Trace]) -> list[Trace]:
    """One run or several as a list; at most one per colour of :data:`ARM_COLOURS`."""
    out = [traces] if isinstance(traces, Trace) else list(traces)
    if not out:
        raise SlfmError("need at least one run to render")
    if len(out) > len(ARM_COLOURS):
        raise SlfmError(f"at most {len(ARM_COLOURS)} runs fit in one video, got {len(out)}")
    for tr in out:
        if len(tr) < 2:
            raise SlfmError(f"trace has {len(tr)} sample(s); need at least 2 to render")
    return out


def common_span(traces: Sequence[Trace]) -> tuple[float, float]:
    """(start, end) [s] that every run covers: the latest start and the earliest end.

    Runs of different durations (a shorter scenario, a run the monitor stopped) are shown
    over this span; runs that share no span are refused.
    """
    t0 = max(float(tr.t[0]) for tr in traces)
    t1 = min(float(tr.t[-1]) for tr in traces)
    if t1 <= t0:
        spans = ", ".join(f"[{tr.t[0]:g}, {tr.t[-1]:g}] s" for tr in traces)
        raise SlfmError(f"the runs share no time span ({spans}); compare runs that overlap in time")
    return t0, t1


def frame_times(
    traces: Trace | Sequence[Trace],
    fps: float,
    start: float | None = None,
    end: float | None = None,
) -> np.ndarray:
    """Times [s] of the video frames: start, start + 1/fps, ... up to end (real time).

    The default span is the trace's, or for several runs their :func:`common_span`.
    """
    traces = as_traces(traces)
    if not (isinstance(fps, int | float) and math.isfinite(fps) and MIN_FPS <= fps <= 240):
        raise SlfmError(f"fps must be in [{MIN_FPS:g}, 240], got {fps!r}")
    t0, t1 = common_span(traces)
    start = t0 if start is None else float(start)
    end = t1 if end is None else float(end)
    if not t0 <= start < end <= t1 + 1e-9:
        span = "the trace's span" if len(traces) == 1 else "the runs' common span"
        raise SlfmError(
            f"need {t0:g} <= start < end <= {t1:g} s ({span}), got start = {start:g}, end = {end:g}"
        )
    n = int(math.floor((end - start) * fps + 1e-9)) + 1
    return start + np.arange(n) / fps


def check_references(traces: Sequence[Trace], times: np.ndarray, labels: Sequence[str]) -> None:
    """Refuse runs whose references y_d differ: one ghost and one y_d curve are drawn."""
    first = np.interp(times, traces[0].t, traces[0].y_d)
    for tr, label in zip(traces[1:], labels[1:], strict=True):
        gap = float(np.max(np.abs(np.interp(times, tr.t, tr.y_d) - first)))
        if gap > REFERENCE_TOLERANCE:
            raise SlfmError(
                f"runs track different references: {label}'s y_d differs from "
                f"{labels[0]}'s by up to {gap:.3g} rad; compare runs of one "
                "reference"
            )


def _interp_rows(when: float, t: np.ndarray, rows: np.ndarray) -> np.ndarray:
    return np.array([np.interp(when, t, row) for row in rows])


def iter_frames(
    traces: Trace | Sequence[Trace],
    times: np.ndarray,
    renderer: ArmRenderer,
    trail_seconds: float = 1.0,
    labels: Sequence[str] | None = None,
    panel: StripChart | None = None,
) -> Iterator[np.ndarray]:
    """Yield one frame per time [s]: the arms posed from their traces, ghost, trails, text.

    With ``panel``, its strip chart (cursor at the frame's time) is stacked under the arms.
    """
    traces = as_traces(traces)
    labels = list(labels) if labels is not None else default_labels(traces)
    # Tip paths on the traces' own samples (finer than the frames), for the trails.
    paths = []
    for tr, arm in zip(traces, renderer.arms, strict=True):
        lo = np.searchsorted(tr.t, times[0] - trail_seconds, side="left")
        hi = np.searchsorted(tr.t, times[-1], side="right")
        paths.append((tr.t[lo:hi], np.array([arm.pose(tr.qpos[:, k]) for k in range(lo, hi)])))
    first = traces[0]
    if len(traces) == 1:
        meta = first.meta
        footer = " | ".join(
            str(meta[k]) for k in ("controller", "plant", "scenario") if meta.get(k)
        )
    else:
        footer = " | ".join(sorted({str(tr.meta.get("scenario", "")) for tr in traces}))
    for tr, label in zip(traces, labels, strict=True):
        if tr.meta.get("status", "ok") != "ok":
            who = "" if len(traces) == 1 else f" {label}"
            footer += f" |{who} {tr.meta['status']} at {float(tr.t[-1]):.3g} s"
    for when in times:
        qpos = [_interp_rows(when, tr.t, tr.qpos) for tr in traces]
        past = np.linspace(max(when - trail_seconds, float(first.t[0])), when, TRAIL_POINTS)
        trails = []
        for sample_t, tips in paths:
            ok = sample_t.size >= 2 and past[-1] > past[0]
            trails.append(
                np.stack([np.interp(past, sample_t, tips[:, j]) for j in range(3)], axis=1)
                if ok
                else None
            )
        y_d = float(np.interp(when, first.t, first.y_d))
        y = [float(np.interp(when, tr.t, tr.x[0])) for tr in traces]
        text = [("time", f"{when:6.2f} s"), ("reference y_d", f"{y_d:+.3f} rad")]
        legend: list[str] = []
        if len(traces) == 1:
            text += [
                ("tip angle y", f"{y[0]:+.3f} rad"),
                ("hub angle theta", f"{qpos[0][0]:+.3f} rad"),
                ("error y - y_d", f"{y[0] - y_d:+.4f} rad"),
            ]
        else:
            legend = [
                f"{label}: y {yk:+.3f}  e {yk - y_d:+.4f}"
                for label, yk in zip(labels, y, strict=True)
            ]
        frame = renderer.render(
            qpos if len(traces) > 1 else qpos[0],
            reference_angle=y_d,
            trail=trails if len(traces) > 1 else trails[0],
            text=text,
            footer=footer if len(traces) == 1 else f"{footer} | y, e = y - y_d [rad]",
            legend=legend,
        )
        yield frame if panel is None else np.concatenate([frame, panel.frame(when)], axis=0)


def _setup(
    traces: Trace | Sequence[Trace],
    times: np.ndarray | None,
    fps: float,
    start: float | None,
    end: float | None,
    labels: Sequence[str] | None,
) -> tuple[list[Trace], list[str], np.ndarray, list[Any], Sequence[Any] | None]:
    """(traces, labels, frame times [s], MuJoCo models, colours) of a video or frames."""
    runs = as_traces(traces)
    names = list(labels) if labels is not None else default_labels(runs)
    if len(names) != len(runs):
        raise SlfmError(f"need one label per run: {len(runs)} runs, {len(names)} labels")
    at = frame_times(runs, fps, start, end) if times is None else np.asarray(times)
    check_references(runs, at, names)
    models = [model_for_trace(tr) for tr in runs]
    colours = None if len(runs) == 1 else ARM_COLOURS[: len(runs)]
    return runs, names, at, models, colours


def render_frames(
    traces: Trace | Sequence[Trace],
    times: Sequence[float] | np.ndarray,
    width: int = 640,
    height: int = 480,
    camera: str = DEFAULT_CAMERA,
    panel: bool = False,
    labels: Sequence[str] | None = None,
    samples: int | None = None,
) -> np.ndarray:
    """Render the run(s) at the given times [s]; return (k, height', width, 3) uint8.

    height' is ``height`` plus the panel's :func:`~slfm_mujoco.outputs.panel.panel_height`
    with ``panel``.
    """
    traces = as_traces(traces)
    times = _times_in_span(times, traces, "times")
    traces, labels, times, models, colours = _setup(traces, times, 0, None, None, labels)
    chart = _span_chart(traces, labels, width, height, colours) if panel else None
    with ArmRenderer(models, width, height, camera, samples=samples, colours=colours) as renderer:
        return np.stack(list(iter_frames(traces, times, renderer, labels=labels, panel=chart)))


def _times_in_span(
    times: Sequence[float] | np.ndarray, traces: list[Trace], name: str
) -> np.ndarray:
    """``times`` [s] as a float array; raise unless 1-D, non-empty and in the common span."""
    out = np.asarray(times, dtype=float)
    if out.ndim != 1 or out.size == 0:
        raise SlfmError(f"{name} must be a non-empty 1-D sequence")
    t0, t1 = common_span(traces)
    if out.min() < t0 - 1e-9 or out.max() > t1 + 1e-9:
        span = "the trace's span" if len(traces) == 1 else "the runs' common span"
        raise SlfmError(f"{name} must lie in {span} [{t0:g}, {t1:g}] s")
    return out


def _span_chart(
    traces: list[Trace],
    labels: Sequence[str],
    width: int,
    height: int,
    colours: Sequence[Any] | None,
) -> StripChart:
    """The strip chart of :func:`render_frames`: over the runs' whole common span."""
    t0, t1 = common_span(traces)
    return StripChart(traces, labels, width, panel_height(height), t0, t1, colours or ARM_COLOURS)


@dataclasses.dataclass(frozen=True)
class RenderStats:
    """What :func:`render_video` wrote."""

    path: Path
    """The video file."""
    frames: int
    """Number of frames."""
    width: int
    """Frame width [px]."""
    height: int
    """Frame height [px], panel included."""
    fps: float
    """Playback frame rate [1/s]."""
    seconds: float
    """Wall time spent rendering and encoding [s]."""
    backend: str
    """OpenGL backend used."""
    arms: int = 1
    """Runs shown."""
    start: float = 0.0
    """First time shown [s]."""
    end: float = 0.0
    """Last time shown [s]."""
    labels: tuple[str, ...] = ()
    """Legend label of each run."""
    stills: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros((0, 0, 0, 3), np.uint8), repr=False, compare=False
    )
    """The frames at ``render_video(stills=...)``'s times, (k, height, width, 3) uint8."""

    @property
    def frames_per_second(self) -> float:
        """Rendering (and encoding) speed [frames/s]."""
        return self.frames / self.seconds if self.seconds > 0 else float("inf")


class _Encoder:
    """An imageio writer fed from a queue by a second thread, while the next frames render.

    :meth:`append` hands a frame over (blocking only while :data:`ENCODER_QUEUE` frames
    wait); the thread writes them in order. An error of the writer is kept and raised by
    the next :meth:`append` or by :meth:`close` as a one-line :class:`SlfmError`.
    """

    def __init__(self, writer: Any, name: str) -> None:
        self._writer = writer
        self._name = name
        self._queue: queue.Queue[np.ndarray | None] = queue.Queue(maxsize=ENCODER_QUEUE)
        self._error: BaseException | None = None
        self._abort = False
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="slfm-video-encoder", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while (frame := self._queue.get()) is not None:
            if self._error is None and not self._abort:
                try:
                    self._writer.append_data(frame)
                except BaseException as exc:  # kept for the rendering thread to raise
                    self._error = exc

    def _failure(self) -> SlfmError:
        exc = self._error
        lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
        first = lines[0] if lines else type(exc).__name__
        return SlfmError(f"cannot encode {self._name}: {first}")

    def append(self, frame: np.ndarray) -> None:
        """Queue one frame (height, width, 3) uint8 for the encoder."""
        if self._error is not None:
            raise self._failure()
        self._queue.put(frame)

    def close(self, abort: bool = False) -> None:
        """Write the queued frames (drop them with ``abort``), end the thread and the writer."""
        if self._closed:
            return
        self._closed = True
        self._abort = abort
        self._queue.put(None)
        self._thread.join()
        try:
            self._writer.close()
        except Exception as exc:
            if self._error is None:
                self._error = exc
        if self._error is not None and not abort:
            raise self._failure() from None


def _staging_file(path: Path) -> str:
    """A new hidden file beside ``path``, with its suffix (imageio picks the writer by it)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(
            prefix=f".{path.name}.", suffix=".part" + path.suffix, dir=path.parent
        )
    except OSError as exc:
        raise SlfmError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    os.close(fd)
    return name


def render_video(
    traces: Trace | Sequence[Trace],
    path: str | Path,
    width: int = 640,
    height: int = 480,
    fps: float = 30.0,
    camera: str = DEFAULT_CAMERA,
    start: float | None = None,
    end: float | None = None,
    quality: float = 7.0,
    trail_seconds: float = 1.0,
    samples: int | None = None,
    panel: bool = False,
    labels: Sequence[str] | None = None,
    stills: Sequence[float] | np.ndarray = (),
) -> RenderStats:
    """Render one run, or several in one scene, in real time to an MP4 or a GIF.

    Several runs: one arm each, coloured from :data:`ARM_COLOURS` with a legend, shown over
    their :func:`common_span`; they must track the same reference (one ghost is drawn).

    Args:
        traces: The run, or the runs, to show.
        path: ``.mp4`` or ``.gif`` file; written to a temporary name and renamed at the end.
        width: Frame width [px] (even for MP4).
        height: Height of the arm view [px] (even for MP4); the panel is added below.
        fps: Frame rate [1/s]; frames are sampled from the traces at this rate.
        camera: ``top``, ``perspective``, another camera of the scene, ``free``, or several
            joined by ``+`` side by side (default: top and perspective).
        start: First time shown [s] (default: the start of the common span).
        end: Last time shown [s] (default: its end).
        quality: H.264 quality, 0-10 (imageio's scale).
        trail_seconds: Length of the tip trails [s].
        samples: Anti-aliasing samples (see :class:`ArmRenderer`).
        panel: Stack a strip chart of y, y_d and u with a moving time cursor under the arms.
        labels: Legend label per run (default: :func:`default_labels`).
        stills: Times [s] of frames to return as well (:attr:`RenderStats.stills`), drawn
            by the same renderer as :func:`render_frames` draws them (with ``panel``, its
            strip chart spans the runs' common span): a poster frame costs no second
            model and GL context.

    One renderer draws every frame; a second thread encodes them while the next render
    (:class:`_Encoder`). An encoder error is a one-line :class:`SlfmError`, and the file
    is written only whole.
    """
    path = Path(path)
    kind = VIDEO_FORMATS.get(path.suffix.lower())
    if kind is None:
        raise SlfmError(f"video path must end in {' or '.join(VIDEO_FORMATS)}, got {str(path)!r}")
    width, height = check_frame_size(width, height)
    if kind == "mp4" and (width % 2 or height % 2):
        raise SlfmError(
            f"MP4 (H.264, yuv420p) needs an even width and height, got {width}x{height}"
        )
    if not 0 <= quality <= 10:
        raise SlfmError(f"quality must be between 0 and 10, got {quality:g}")
    traces, labels, times, models, colours = _setup(traces, None, fps, start, end, labels)
    chart = (
        StripChart(
            traces,
            labels,
            width,
            panel_height(height),
            float(times[0]),
            float(times[-1]),
            colours or ARM_COLOURS,
        )
        if panel
        else None
    )
    still_times = _times_in_span(stills, traces, "stills") if len(stills) else None
    still_chart = (
        _span_chart(traces, labels, width, height, colours)
        if panel and still_times is not None
        else None
    )
    import imageio.v2 as imageio

    began = time.perf_counter()
    if path.is_dir():
        raise SlfmError(f"cannot write {str(path)!r}: it is a directory")
    # Rendered under a hidden name and renamed when whole (atomic_path); signals are held
    # only for the rename, so that a Ctrl-C stops a long video at once.
    staged = _staging_file(path)
    try:
        with ArmRenderer(
            models, width, height, camera, samples=samples, colours=colours
        ) as renderer:
            if kind == "mp4":
                writer = imageio.get_writer(
                    staged,
                    format="FFMPEG",
                    mode="I",
                    fps=fps,
                    codec="libx264",
                    quality=quality,
                    pixelformat="yuv420p",
                    macro_block_size=2,
                )
            else:
                writer = imageio.get_writer(staged, mode="I", duration=1000.0 / fps, loop=0)
            encoder = _Encoder(writer, str(path))
            try:
                for frame in iter_frames(traces, times, renderer, trail_seconds, labels, chart):
                    encoder.append(frame)
                # While the encoder finishes the video.
                still_frames = (
                    np.stack(
                        list(
                            iter_frames(
                                traces, still_times, renderer, trail_seconds, labels, still_chart
                            )
                        )
                    )
                    if still_times is not None
                    else np.zeros((0, height + (chart.height if chart else 0), width, 3), np.uint8)
                )
            except BaseException:
                encoder.close(abort=True)
                raise
            encoder.close()
            backend = renderer.backend
        with atomic_path(path) as tmp:
            shutil.copymode(tmp, staged)  # mkstemp's 0600 -> an ordinary output's mode
            os.replace(staged, tmp)
    finally:
        if os.path.exists(staged):
            os.remove(staged)
    seconds = time.perf_counter() - began
    total = height + (chart.height if chart is not None else 0)
    return RenderStats(
        path,
        len(times),
        width,
        total,
        float(fps),
        seconds,
        backend,
        len(traces),
        float(times[0]),
        float(times[-1]),
        tuple(labels),
        still_frames,
    )
