"""Offscreen videos of a saved run: the arm, a ghost of the reference, a tip trail, text.

Reads only a :class:`~slfm_mujoco.sim.trace.Trace`: the model is rebuilt from its ``meta``
(plant and parameters) and posed from its ``qpos``; nothing is simulated again. Frames are
sampled at the video's frame rate (qpos interpolated in time) so playback is real time.

The OpenGL backend is chosen when the first frame is drawn, and the environment is never
changed: if the user set ``MUJOCO_GL`` to ``egl``, ``osmesa`` or ``glfw`` only that one is
tried; otherwise ``egl``, then ``osmesa``, then ``glfw``.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import os
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import mujoco
import numpy as np

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.sim.trace import Trace, atomic_path

GL_BACKENDS = ("egl", "osmesa", "glfw")
"""Offscreen OpenGL backends, in the order they are tried."""

MAX_FRAME_SIZE = 4096
"""Largest width or height [px] accepted; the offscreen buffer is grown up to it."""

VIDEO_FORMATS = {".mp4": "mp4", ".gif": "gif"}

REFERENCE_RGBA = (0.1, 0.8, 0.3, 0.45)
TRAIL_RGBA = (0.9, 0.15, 0.15, 0.9)
TRAIL_RADIUS = 0.006
"""Radius of the tip trail's capsules [m]."""
SHADOW_SIZE = 1024
"""Shadow map size [px]; MuJoCo's 4096 costs ~5x the frame time with a software OpenGL."""
TRAIL_POINTS = 30
"""Points in the tip trail."""
GHOST_LIFT = 0.03
"""Height of the reference ghost above the link [m], so the two do not z-fight."""

_chosen_backend: str | None = None


def _backend_order() -> tuple[str, ...]:
    if _chosen_backend is not None:
        return (_chosen_backend,)
    user = os.environ.get("MUJOCO_GL", "").strip().lower()
    if user:
        if user not in GL_BACKENDS:
            raise SlfmError(f"MUJOCO_GL={user!r} cannot render offscreen here; "
                            f"use one of {', '.join(GL_BACKENDS)} or unset it")
        return (user,)
    return GL_BACKENDS


def create_gl_context(width: int, height: int):
    """Return (backend name, current GL context) from the first backend that works."""
    global _chosen_backend
    errors = []
    for name in _backend_order():
        try:
            module = importlib.import_module(f"mujoco.{name}")
            ctx = module.GLContext(width, height)
            ctx.make_current()
        except Exception as exc:  # each backend fails in its own way (ImportError, RuntimeError)
            first = " ".join(str(exc).split())[:120] or type(exc).__name__
            errors.append(f"{name}: {first}")
            continue
        _chosen_backend = name
        return name, ctx
    raise SlfmError("no OpenGL backend can render offscreen (" + "; ".join(errors)
                    + "); install EGL (libegl1) or OSMesa (libosmesa6), or set MUJOCO_GL")


def model_for_trace(trace: Trace) -> mujoco.MjModel:
    """Rebuild the MuJoCo model the trace's qpos belongs to, from ``trace.meta``.

    The lumped model for plants ``mujoco``, ``integer`` and ``fractional`` (whose qpos is
    (θ, α)); :func:`slfm_mujoco.plant.beam.build_beam_spec` with ``meta["segments"]``
    (default 10) for ``beam``, calibrated from the lumped parameters as
    :class:`~slfm_mujoco.plant.beam.BeamPlant` does by default.
    """
    from slfm_mujoco.plant.model import build_model

    meta = trace.meta
    params = PlantParams.from_mapping(meta.get("params") or {})
    plant = meta.get("plant", "mujoco")
    if plant == "beam":
        try:
            beam = importlib.import_module("slfm_mujoco.plant.beam")
        except ImportError:
            raise SlfmError("trace is of plant 'beam' but slfm_mujoco.plant.beam is not available "
                            "in this installation") from None
        # The spec, not build_beam_model: drawing needs no stable time step.
        spec = beam.build_beam_spec(plant_params=params, segments=int(meta.get("segments") or 10))
        try:
            model = spec.compile()
        except Exception as exc:
            raise SlfmError(f"cannot compile the beam model: {' '.join(str(exc).split())}") \
                from None
    elif plant in ("mujoco", "integer", "fractional"):
        model = build_model(params)
    else:
        raise SlfmError(f"cannot render plant {plant!r}; known: mujoco, integer, fractional, "
                        "beam")
    if trace.qpos.ndim != 2 or trace.qpos.shape[0] != model.nq:
        raise SlfmError(f"trace qpos has shape {trace.qpos.shape}, but the {plant} model has "
                        f"nq = {model.nq}")
    return model


def check_frame_size(width: int, height: int) -> tuple[int, int]:
    """Return (width, height) as ints, or raise unless 16 ≤ each ≤ MAX_FRAME_SIZE."""
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or int(value) != value:
            raise SlfmError(f"frame {name} must be an integer, got {value!r}")
        if not 16 <= int(value) <= MAX_FRAME_SIZE:
            raise SlfmError(f"frame {name} must be between 16 and {MAX_FRAME_SIZE} px, "
                            f"got {value}")
    return int(width), int(height)


class ArmRenderer:
    """Offscreen renderer of an SLFM model, with reference ghost, tip trail and text overlay.

    Args:
        model: The compiled model, changed in place: its offscreen buffer is grown to the
            frame if needed and its shadow map capped at :data:`SHADOW_SIZE`.
        width: Frame width [px].
        height: Frame height [px].
        camera: A camera of the model (``top``, ``perspective``, ...) or ``free`` for the
            default free camera.
        max_trail: Most trail segments drawn.
        reflection: Draw the floor's reflection. Off by default: with a software OpenGL
            (Mesa llvmpipe) it costs ~6x the frame time, for little information.
        shadows: Draw shadows; by default on, except for the ``top`` camera, where the
            trail's shadow would read as a second trail.
        samples: Multisample anti-aliasing samples (default: the model's, 4); 0 renders
            ~2.4x faster with a software OpenGL, with jagged edges.

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, model: mujoco.MjModel, width: int = 640, height: int = 480,
                 camera: str = "top", max_trail: int = 200, reflection: bool = False,
                 shadows: bool | None = None, samples: int | None = None) -> None:
        self.width, self.height = check_frame_size(width, height)
        self.model = model
        self.camera = mujoco.MjvCamera()
        if camera == "free":
            mujoco.mjv_defaultFreeCamera(model, self.camera)
        else:
            cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
            if cam_id < 0:
                names = [model.camera(i).name for i in range(model.ncam)] + ["free"]
                raise SlfmError(f"unknown camera {camera!r}; available: {', '.join(names)}")
            self.camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self.camera.fixedcamid = cam_id
        vis = model.vis.global_
        vis.offwidth = max(int(vis.offwidth), self.width)
        vis.offheight = max(int(vis.offheight), self.height)
        model.vis.quality.shadowsize = min(int(model.vis.quality.shadowsize), SHADOW_SIZE)
        if samples is not None:
            if isinstance(samples, bool) or int(samples) != samples or not 0 <= samples <= 16:
                raise SlfmError(f"samples must be an integer from 0 to 16, got {samples!r}")
            model.vis.quality.offsamples = int(samples)
        self.data = mujoco.MjData(model)
        self._tip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip")
        mujoco.mj_kinematics(model, self.data)
        self.tip_radius = float(np.linalg.norm(self.tip_position()[:2]))
        self.backend, self._gl = create_gl_context(self.width, self.height)
        scale = int(min(300, max(100, 50 * round(3 * self.height / 480))))
        self._con = mujoco.MjrContext(model, scale)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._scene = mujoco.MjvScene(model, maxgeom=model.ngeom + max_trail + 16)
        if shadows is None:
            shadows = camera != "top"
        self._flags = {mujoco.mjtRndFlag.mjRND_REFLECTION: bool(reflection),
                       mujoco.mjtRndFlag.mjRND_SHADOW: bool(shadows)}
        self._option = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()
        self._viewport = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def tip_position(self) -> np.ndarray:
        """World position of the tip [m] at the current pose (site ``tip``, else last body)."""
        if self._tip >= 0:
            return self.data.site_xpos[self._tip].copy()
        return self.data.xpos[-1].copy()

    def pose(self, qpos: np.ndarray) -> np.ndarray:
        """Set the joint positions, update kinematics; return the tip position [m]."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)  # camera poses are not part of kinematics
        return self.tip_position()

    def render(self, qpos: np.ndarray, reference_angle: float | None = None,
               trail: np.ndarray | None = None, text: Sequence[tuple[str, str]] = (),
               footer: str = "") -> np.ndarray:
        """Render one frame (height, width, 3) uint8.

        Args:
            qpos: Joint positions (nq,).
            reference_angle: y_d [rad]: a translucent ghost link at this angle.
            trail: Recent tip positions (k, 3) [m], oldest first, drawn as a fading line.
            text: (label, value) rows written in the top-left corner.
            footer: One line written in the bottom-left corner.
        """
        self.pose(qpos)
        mujoco.mjv_updateScene(self.model, self.data, self._option, self._perturb,
                               self.camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        for flag, on in self._flags.items():
            self._scene.flags[flag] = on
        if trail is not None and len(trail) > 1:
            self._add_trail(np.asarray(trail, dtype=float))
        if reference_angle is not None:
            self._add_ghost(float(reference_angle))
        mujoco.mjr_render(self._viewport, self._scene, self._con)
        if text:
            mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_TOPLEFT,
                               self._viewport, "\n".join(k for k, _ in text),
                               "\n".join(v for _, v in text), self._con)
        if footer:
            mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL,
                               mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, self._viewport, footer,
                               "", self._con)
        if reference_angle is not None or trail is not None:
            mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL,
                               mujoco.mjtGridPos.mjGRID_BOTTOMRIGHT, self._viewport,
                               "green\nred", "reference y_d\ntip path", self._con)
        mujoco.mjr_readPixels(self._rgb, None, self._viewport, self._con)
        return np.flipud(self._rgb).copy()

    def _new_geom(self) -> mujoco.MjvGeom | None:
        scn = self._scene
        if scn.ngeom >= scn.maxgeom:
            return None
        scn.ngeom += 1
        return scn.geoms[scn.ngeom - 1]

    def _add_ghost(self, angle: float) -> None:
        r = self.tip_radius
        c, s = math.cos(angle), math.sin(angle)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).reshape(-1)
        rgba = np.array(REFERENCE_RGBA, dtype=np.float32)
        bar = self._new_geom()
        if bar is not None:
            mujoco.mjv_initGeom(bar, mujoco.mjtGeom.mjGEOM_BOX,
                                np.array([r / 2, 0.012, 0.004]),
                                np.array([c * r / 2, s * r / 2, GHOST_LIFT]), rot, rgba)
        ball = self._new_geom()
        if ball is not None:
            mujoco.mjv_initGeom(ball, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([0.024, 0, 0]),
                                np.array([c * r, s * r, GHOST_LIFT]), np.eye(3).reshape(-1),
                                rgba)

    def _add_trail(self, points: np.ndarray) -> None:
        n = len(points) - 1
        for k in range(n):
            geom = self._new_geom()
            if geom is None:
                return
            rgba = np.array(TRAIL_RGBA, dtype=np.float32)
            rgba[3] *= (k + 1) / n
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                                np.eye(3).reshape(-1), rgba)
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, TRAIL_RADIUS,
                                 points[k], points[k + 1])

    def close(self) -> None:
        """Free the GL resources."""
        if getattr(self, "_con", None) is not None:
            self._gl.make_current()
            self._con.free()
            self._con = None
        if getattr(self, "_gl", None) is not None:
            self._gl.free()
            self._gl = None

    def __enter__(self) -> ArmRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


MIN_FPS = 1.0
"""Slowest frame rate [1/s]: slower, a real-time video of a 20 s run is a slide show of a
handful of frames (and a GIF's frame duration, 1000/fps ms, passes a minute at 0.016)."""


def frame_times(trace: Trace, fps: float, start: float | None = None,
                end: float | None = None) -> np.ndarray:
    """Times [s] of the video frames: start, start + 1/fps, ... up to end (real time)."""
    if len(trace) < 2:
        raise SlfmError(f"trace has {len(trace)} sample(s); need at least 2 to render")
    if not (isinstance(fps, int | float) and math.isfinite(fps) and MIN_FPS <= fps <= 240):
        raise SlfmError(f"fps must be in [{MIN_FPS:g}, 240], got {fps!r}")
    t0, t1 = float(trace.t[0]), float(trace.t[-1])
    start = t0 if start is None else float(start)
    end = t1 if end is None else float(end)
    if not t0 <= start < end <= t1 + 1e-9:
        raise SlfmError(f"need {t0:g} <= start < end <= {t1:g} s (the trace's span), "
                        f"got start = {start:g}, end = {end:g}")
    n = int(math.floor((end - start) * fps + 1e-9)) + 1
    return start + np.arange(n) / fps


def iter_frames(trace: Trace, times: np.ndarray, renderer: ArmRenderer,
                trail_seconds: float = 1.0) -> Iterator[np.ndarray]:
    """Yield one frame per time [s]: the arm posed from the trace, ghost, trail and text."""
    t = trace.t
    # Tip path on the trace's own samples (finer than the frames), for the trail.
    lo = np.searchsorted(t, times[0] - trail_seconds, side="left")
    hi = np.searchsorted(t, times[-1], side="right")
    sample_t = t[lo:hi]
    tips = np.array([renderer.pose(trace.qpos[:, k]) for k in range(lo, hi)])
    error = trace.error
    meta = trace.meta
    footer = " | ".join(str(meta[k]) for k in ("controller", "plant", "scenario")
                        if meta.get(k))
    if meta.get("status", "ok") != "ok":
        footer += f" | {meta['status']} at {float(t[-1]):.3g} s"
    for when in times:
        qpos = np.array([np.interp(when, t, row) for row in trace.qpos])
        past = np.linspace(max(when - trail_seconds, float(t[0])), when, TRAIL_POINTS)
        trail = None
        if sample_t.size >= 2 and past[-1] > past[0]:
            trail = np.stack([np.interp(past, sample_t, tips[:, j]) for j in range(3)], axis=1)
        e = float(np.interp(when, t, error))
        y_d = float(np.interp(when, t, trace.y_d))
        text = [("time", f"{when:6.2f} s"), ("error y - y_d", f"{e:+.4f} rad"),
                ("reference y_d", f"{y_d:+.3f} rad")]
        yield renderer.render(qpos, reference_angle=y_d, trail=trail, text=text,
                              footer=footer)


def render_frames(trace: Trace, times: Sequence[float] | np.ndarray, width: int = 640,
                  height: int = 480, camera: str = "top") -> np.ndarray:
    """Render the trace at the given times [s]; return (k, height, width, 3) uint8."""
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or times.size == 0:
        raise SlfmError("times must be a non-empty 1-D sequence")
    if times.min() < trace.t[0] - 1e-9 or times.max() > trace.t[-1] + 1e-9:
        raise SlfmError(f"times must lie in the trace's span [{trace.t[0]:g}, {trace.t[-1]:g}] s")
    model = model_for_trace(trace)
    with ArmRenderer(model, width, height, camera) as renderer:
        return np.stack(list(iter_frames(trace, times, renderer)))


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
    """Frame height [px]."""
    fps: float
    """Playback frame rate [1/s]."""
    seconds: float
    """Wall time spent rendering and encoding [s]."""
    backend: str
    """OpenGL backend used."""

    @property
    def frames_per_second(self) -> float:
        """Rendering (and encoding) speed [frames/s]."""
        return self.frames / self.seconds if self.seconds > 0 else float("inf")


def render_video(trace: Trace, path: str | Path, width: int = 640, height: int = 480,
                 fps: float = 30.0, camera: str = "top", start: float | None = None,
                 end: float | None = None, quality: float = 7.0,
                 trail_seconds: float = 1.0, samples: int | None = None) -> RenderStats:
    """Render the trace in real time to an H.264 MP4 or a GIF (by the path's suffix).

    Args:
        trace: The run to show.
        path: ``.mp4`` or ``.gif`` file; written to a temporary name and renamed at the end.
        width: Frame width [px] (even for MP4).
        height: Frame height [px] (even for MP4).
        fps: Frame rate [1/s]; frames are sampled from the trace at this rate.
        camera: ``top``, ``perspective``, another camera of the scene, or ``free``.
        start: First time shown [s] (default: the trace's start).
        end: Last time shown [s] (default: the trace's end).
        quality: H.264 quality, 0-10 (imageio's scale).
        trail_seconds: Length of the tip trail [s].
        samples: Anti-aliasing samples (see :class:`ArmRenderer`).
    """
    path = Path(path)
    kind = VIDEO_FORMATS.get(path.suffix.lower())
    if kind is None:
        raise SlfmError(f"video path must end in {' or '.join(VIDEO_FORMATS)}, got {str(path)!r}")
    width, height = check_frame_size(width, height)
    if kind == "mp4" and (width % 2 or height % 2):
        raise SlfmError(f"MP4 (H.264, yuv420p) needs an even width and height, "
                        f"got {width}x{height}")
    if not 0 <= quality <= 10:
        raise SlfmError(f"quality must be between 0 and 10, got {quality:g}")
    times = frame_times(trace, fps, start, end)
    model = model_for_trace(trace)
    import imageio.v2 as imageio

    began = time.perf_counter()
    with ArmRenderer(model, width, height, camera, samples=samples) as renderer, \
            atomic_path(path) as tmp:
        staged = tmp + path.suffix  # imageio picks the writer by the file's suffix
        try:
            if kind == "mp4":
                writer = imageio.get_writer(staged, format="FFMPEG", mode="I", fps=fps,
                                            codec="libx264", quality=quality,
                                            pixelformat="yuv420p", macro_block_size=2)
            else:
                writer = imageio.get_writer(staged, mode="I", duration=1000.0 / fps, loop=0)
            try:
                for frame in iter_frames(trace, times, renderer, trail_seconds):
                    writer.append_data(frame)
            finally:
                writer.close()
            os.replace(staged, tmp)
        finally:
            if os.path.exists(staged):
                os.remove(staged)
        backend = renderer.backend
    seconds = time.perf_counter() - began
    return RenderStats(path, len(times), width, height, float(fps), seconds, backend)
