"""The offscreen arm renderer: the arm bent by α, a ghost of the reference, a tip trail, text.

:class:`ArmRenderer` draws frames of one or several arms posed from joint positions; the
model is rebuilt from a trace's ``meta`` (:func:`model_for_trace`), so nothing is simulated
again. Videos and frames of saved runs are :mod:`slfm_mujoco.outputs.video`.

The OpenGL backend is chosen when the first frame is drawn, and ``MUJOCO_GL`` is never set:
if the user set it to ``egl``, ``osmesa`` or ``glfw`` only that one is tried; otherwise
``egl`` (headless, no display needed), then ``osmesa``, then ``glfw``. ``mujoco.egl`` and
``mujoco.osmesa`` set ``PYOPENGL_PLATFORM`` when they load; a backend that fails has it
restored, so that the next one can load.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import os
from collections.abc import Sequence
from typing import cast

import mujoco
import numpy as np

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.sim.trace import Trace

GL_BACKENDS = ("egl", "osmesa", "glfw")
"""Offscreen OpenGL backends, in the order they are tried."""

MAX_FRAME_SIZE = 4096
"""Largest width or height [px] accepted; the offscreen buffer is grown up to it."""

VIDEO_FORMATS = {".mp4": "mp4", ".gif": "gif"}

REFERENCE_RGBA = (0.1, 0.8, 0.3, 0.45)
TRAIL_RGBA = (0.9, 0.15, 0.15, 0.9)
TRAIL_RADIUS = 0.006
"""Radius of the tip trail's capsules [m]."""
SHADOW_SIZE = 512
"""Shadow map size [px]; MuJoCo's 4096 costs ~5x the frame time with a software OpenGL, and
1024 1.27x that of 512, which draws the same shadows to a few pixels of a 640x480 frame."""
SLICES = 16
"""Most slices (around the axis) of a drawn capsule, cylinder or sphere; MuJoCo's 28 cost
1.9x the frame time with a software OpenGL (the trail and the link are 46 capsules an arm),
and 16 keep the largest round geom, the hub seen from the top, within 1 px of a circle at
640x480 (``scripts/bench_render.py --settings``, DESIGN.md "Videos")."""
STACKS = 8
"""Most stacks (along the axis) of a drawn capsule or sphere; MuJoCo's default is 16."""
SOFTWARE_GL = ("llvmpipe", "softpipe", "swrast", "software rasterizer")
"""Words of a software OpenGL's renderer string: where multisampling costs over 2x the frame
time (2.3x at 4 samples), so that :class:`ArmRenderer` turns it off by default."""
TRAIL_POINTS = 30
"""Points in the tip trail."""
GHOST_DROP = 0.03
"""Depth of the reference ghost below the links [m]: drawn under them, and wider, it shows
as a green rim where an arm tracks y_d and apart where it does not, and never hides an arm."""
GHOST_HALF_WIDTH = 0.016
"""Half-width of the ghost bar [m], wider than the drawn link (:data:`LINK_RADIUS`)."""

_chosen_backend: str | None = None


def _backend_order() -> tuple[str, ...]:
    if _chosen_backend is not None:
        return (_chosen_backend,)
    user = os.environ.get("MUJOCO_GL", "").strip().lower()
    if user:
        if user not in GL_BACKENDS:
            raise SlfmError(
                f"MUJOCO_GL={user!r} cannot render offscreen here; "
                f"use one of {', '.join(GL_BACKENDS)} or unset it"
            )
        return (user,)
    return GL_BACKENDS


def create_gl_context(width: int, height: int):
    """Return (backend name, current GL context) from the first backend that works."""
    global _chosen_backend
    errors = []
    for name in _backend_order():
        platform = os.environ.get("PYOPENGL_PLATFORM")
        try:
            module = importlib.import_module(f"mujoco.{name}")
            ctx = module.GLContext(width, height)
            ctx.make_current()
        except Exception as exc:  # each backend fails in its own way (ImportError, RuntimeError)
            first = " ".join(str(exc).split())[:120] or type(exc).__name__
            errors.append(f"{name}: {first}")
            if platform is None:
                os.environ.pop("PYOPENGL_PLATFORM", None)
            continue
        _chosen_backend = name
        return name, ctx
    raise SlfmError(
        "no OpenGL backend can render offscreen ("
        + "; ".join(errors)
        + "); install EGL (libegl1) or OSMesa (libosmesa6), or set MUJOCO_GL"
    )


def software_gl() -> bool:
    """Whether the current OpenGL context is a software rasterizer (:data:`SOFTWARE_GL`).

    False where the renderer string cannot be read (no PyOpenGL): a GPU is assumed.
    """
    try:
        from OpenGL import GL

        name = GL.glGetString(GL.GL_RENDERER)
    except Exception:  # PyOpenGL missing or the query failing: assume a GPU
        return False
    text = name.decode(errors="replace").lower() if isinstance(name, bytes) else ""
    return any(word in text for word in SOFTWARE_GL)


def plant_model(plant: str, params: PlantParams, segments: int | None = None) -> mujoco.MjModel:
    """The MuJoCo model that draws a plant of kind ``plant`` with parameters ``params``.

    The lumped model for plants ``mujoco``, ``integer`` and ``fractional`` (whose qpos is
    (θ, α)); :func:`slfm_mujoco.plant.beam.build_beam_spec` with ``segments`` (default 10)
    for ``beam``, calibrated from the lumped parameters as
    :class:`~slfm_mujoco.plant.beam.BeamPlant` does by default.
    """
    from slfm_mujoco.plant.model import build_model

    if plant == "beam":
        try:
            beam = importlib.import_module("slfm_mujoco.plant.beam")
        except ImportError:
            raise SlfmError(
                "trace is of plant 'beam' but slfm_mujoco.plant.beam is not available "
                "in this installation"
            ) from None
        # The spec, not build_beam_model: drawing needs no stable time step.
        spec = beam.build_beam_spec(plant_params=params, segments=int(segments or 10))
        try:
            return spec.compile()
        except Exception as exc:
            raise SlfmError(
                f"cannot compile the beam model: {' '.join(str(exc).split())}"
            ) from None
    if plant in ("mujoco", "integer", "fractional"):
        return build_model(params)
    raise SlfmError(f"cannot render plant {plant!r}; known: mujoco, integer, fractional, beam")


def model_for_trace(trace: Trace) -> mujoco.MjModel:
    """Rebuild the MuJoCo model the trace's qpos belongs to, from ``trace.meta``.

    :func:`plant_model` of ``meta["plant"]``, ``meta["params"]`` and ``meta["segments"]``.
    """
    meta = trace.meta
    plant = meta.get("plant", "mujoco")
    model = plant_model(
        plant, PlantParams.from_mapping(meta.get("params") or {}), meta.get("segments")
    )
    if trace.qpos.ndim != 2 or trace.qpos.shape[0] != model.nq:
        raise SlfmError(
            f"trace qpos has shape {trace.qpos.shape}, but the {plant} model has nq = {model.nq}"
        )
    return model


def check_frame_size(width: int, height: int) -> tuple[int, int]:
    """Return (width, height) as ints, or raise unless 16 ≤ each ≤ MAX_FRAME_SIZE."""
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or int(value) != value:
            raise SlfmError(f"frame {name} must be an integer, got {value!r}")
        if not 16 <= int(value) <= MAX_FRAME_SIZE:
            raise SlfmError(f"frame {name} must be between 16 and {MAX_FRAME_SIZE} px, got {value}")
    return int(width), int(height)


LINK_CAPSULES = 16
"""Capsules in the drawn bending link of a lumped plant."""
LINK_RADIUS = 0.01
"""Radius of the drawn link's capsules [m] (the MJCF bar is 16 mm x 24 mm)."""
HIDDEN_GROUP = 5
"""Geom group the MJCF's rigid ``link_bar`` is moved to (and hidden) when the bending link
is drawn in its place."""
ARM_LIFT = 0.005
"""Height step between the arms of a comparison [m], so that coincident links do not z-fight
(the later run is drawn above)."""
ARM_COLOURS = (
    (0.85, 0.55, 0.15),  # orange, the link material of models/slfm.xml
    (0.15, 0.45, 0.9),  # blue
    (0.65, 0.35, 0.85),  # purple
    (0.95, 0.9, 0.2),  # yellow
    (0.9, 0.45, 0.75),  # pink
    (0.1, 0.75, 0.8),  # cyan
    (0.6, 0.4, 0.25),  # brown
    (0.85, 0.85, 0.85),  # light grey
)
"""One colour per arm of a comparison (RGB 0-1); green and red are the reference ghost's
and the tip trail's. At most this many runs are compared."""
DEFAULT_CAMERA = "top+perspective"
"""The top view and the 3/4 perspective view side by side."""


def bent_link(theta: float, alpha: float, length: float, n: int = LINK_CAPSULES) -> np.ndarray:
    """Centre line of a lumped link drawn deformed by α: (n + 1, 2) points [m] in the plane.

    The lumped plant knows the tip's angular deflection α, not the link's shape. The drawing
    uses the static shape of an Euler–Bernoulli cantilever under a tip force,
    w(ξ) = α L (3ξ² − ξ³)/2 with ξ = s/L: the shape of the beam whose static calibration
    K_s = 3 EI/L (:meth:`slfm_mujoco.plant.beam.BeamParams.from_plant`, BEAM.md) gives the
    lumped stiffness, and the shape the spring K_s α stands for. It is clamped at the hub
    (w(0) = w′(0) = 0, so the link leaves the hub along θ) and has w(1) = α L.

    Point ξ is laid out at radius ξL and angle θ + w(ξ)/(ξL) = θ + α (3ξ − ξ²)/2 (the
    small-deflection shape in polar form), so the tip lies exactly at radius L and angle
    θ + α = y (eq. 8), where MuJoCo's ``tip`` site and the trace's x1 put it; a Cartesian
    offset w would put it at θ + atan α.

    Args:
        theta: Hub angle θ [rad].
        alpha: Tip deflection α [rad].
        length: Link length L [m].
        n: Number of straight pieces.
    """
    xi = np.linspace(0.0, 1.0, n + 1)
    angle = theta + alpha * (3.0 * xi - xi**2) / 2.0
    return length * xi[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)


def parse_cameras(model: mujoco.MjModel, camera: str) -> list[mujoco.MjvCamera]:
    """MjvCameras for ``camera``: a camera name, ``free``, or names joined by ``+``."""
    names = [c.strip() for c in str(camera).split("+")]
    out = []
    for name in names:
        cam = mujoco.MjvCamera()
        if name == "free":
            mujoco.mjv_defaultFreeCamera(model, cam)
        else:
            cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
            if cam_id < 0:
                known = [model.camera(i).name for i in range(model.ncam)] + ["free"]
                raise SlfmError(
                    f"unknown camera {name!r}; available: {', '.join(known)} "
                    "(or several joined by +)"
                )
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = cam_id
        out.append(cam)
    return out


@dataclasses.dataclass
class _Arm:
    """One posed model in the scene."""

    model: mujoco.MjModel
    data: mujoco.MjData
    tip: int
    """Site id of ``tip`` (−1: the last body stands for it)."""
    length: float
    """Hub-to-tip distance at rest [m]."""
    bends: bool
    """A lumped model: its link is drawn by :func:`bent_link`."""
    rgba: np.ndarray
    lift: float
    """Height offset [m] of this arm's geoms."""

    def pose(self, qpos: np.ndarray) -> np.ndarray:
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        if self.tip >= 0:
            return self.data.site_xpos[self.tip].copy()
        return self.data.xpos[-1].copy()


class ArmRenderer:
    """Offscreen renderer of one or several SLFM models in one scene.

    Draws each arm (a lumped link bent by α with :func:`bent_link`, the beam by its own
    joints), a translucent ghost of the reference, tip trails, and text.

    Args:
        model: The compiled model, or one model per arm (the first gives the floor, lights
            and cameras). Changed in place: offscreen buffer grown to the frame if needed,
            shadow map capped at :data:`SHADOW_SIZE`, round geoms at :data:`SLICES` and
            :data:`STACKS`, multisampling set (``samples``), the lumped ``link_bar`` hidden, and,
            with ``colours``, the ``link`` and ``tip`` materials recoloured.
        width: Frame width [px].
        height: Frame height [px].
        camera: A camera of the model (``top``, ``perspective``, ...), ``free`` for the
            default free camera, or several joined by ``+`` (side by side, equal widths).
        max_trail: Most trail segments drawn per arm.
        reflection: Draw the floor's reflection. Off by default: with a software OpenGL
            (Mesa llvmpipe) it costs ~6x the frame time, for little information.
        shadows: Draw shadows; by default on, except in the ``top`` view, where the
            trail's shadow would read as a second trail.
        samples: Multisample anti-aliasing samples; default: none with a software OpenGL
            (:func:`software_gl`: ~2x faster, edges 1 px jagged), else the model's (4).
        colours: One RGB (0-1) per arm; default: the model's own materials.

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(
        self,
        model: mujoco.MjModel | Sequence[mujoco.MjModel],
        width: int = 640,
        height: int = 480,
        camera: str = DEFAULT_CAMERA,
        max_trail: int = 200,
        reflection: bool = False,
        shadows: bool | None = None,
        samples: int | None = None,
        colours: Sequence[Sequence[float]] | None = None,
    ) -> None:
        self.width, self.height = check_frame_size(width, height)
        models = [model] if isinstance(model, mujoco.MjModel) else list(model)
        if colours is not None and len(colours) != len(models):
            raise SlfmError(f"need one colour per arm: {len(models)} arms, {len(colours)} colours")
        self.model = models[0]
        self._cameras = parse_cameras(self.model, camera)
        names = [c.strip() for c in str(camera).split("+")]
        vis = self.model.vis.global_
        vis.offwidth = max(int(vis.offwidth), self.width)
        vis.offheight = max(int(vis.offheight), self.height)
        quality = self.model.vis.quality
        quality.shadowsize = min(int(quality.shadowsize), SHADOW_SIZE)
        quality.numslices = min(int(quality.numslices), SLICES)
        quality.numstacks = min(int(quality.numstacks), STACKS)
        if samples is not None:
            if isinstance(samples, bool) or int(samples) != samples or not 0 <= samples <= 16:
                raise SlfmError(f"samples must be an integer from 0 to 16, got {samples!r}")
        self.arms = [
            self._make_arm(m, k, None if colours is None else colours[k])
            for k, m in enumerate(models)
        ]
        self.data = self.arms[0].data
        self.tip_radius = self.arms[0].length
        self.backend, self._gl = create_gl_context(self.width, self.height)
        if samples is not None:
            quality.offsamples = int(samples)
        elif software_gl():
            quality.offsamples = 0
        self.samples = int(quality.offsamples)  # what the frames are drawn with
        scale = int(min(300, max(100, 50 * round(3 * self.height / 480))))
        self._con = mujoco.MjrContext(self.model, scale)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        extra = sum(m.ngeom for m in models[1:]) + len(models) * (max_trail + LINK_CAPSULES)
        self._scene = mujoco.MjvScene(self.model, maxgeom=self.model.ngeom + extra + 16)
        self._shadows = [bool(shadows) if shadows is not None else name != "top" for name in names]
        self._reflection = bool(reflection)
        self._option = mujoco.MjvOption()
        self._option.geomgroup[HIDDEN_GROUP] = 0
        self._arm_option = mujoco.MjvOption()  # other arms: their visual geoms (group 2) only
        for group in range(len(self._arm_option.geomgroup)):
            self._arm_option.geomgroup[group] = int(group == 2)
        self._arm_option.sitegroup[:] = 0
        self._perturb = mujoco.MjvPerturb()
        self._viewport = mujoco.MjrRect(0, 0, self.width, self.height)
        edges = np.linspace(0, self.width, len(self._cameras) + 1).round().astype(int)
        self._views = [
            mujoco.MjrRect(int(a), 0, int(b - a), self.height)
            for a, b in zip(edges[:-1], edges[1:], strict=True)
        ]
        self._rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def _make_arm(self, model: mujoco.MjModel, k: int, colour: Sequence[float] | None) -> _Arm:
        bar = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "link_bar")
        if bar >= 0:
            model.geom_group[bar] = HIDDEN_GROUP
        link_mat = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, "link")
        if colour is not None:
            rgb = np.asarray(colour, dtype=np.float32)
            for name, shade in (("link", 1.0), ("tip", 0.6)):
                mat = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, name)
                if mat >= 0:
                    model.mat_rgba[mat, :3] = rgb * shade
        rgba = (
            model.mat_rgba[link_mat].copy()
            if link_mat >= 0
            else np.array([*ARM_COLOURS[0], 1.0], dtype=np.float32)
        )
        arm = _Arm(
            model,
            mujoco.MjData(model),
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip"),
            0.0,
            bar >= 0,
            rgba,
            k * ARM_LIFT,
        )
        arm.length = float(np.linalg.norm(arm.pose(np.zeros(model.nq))[:2]))
        return arm

    def tip_position(self) -> np.ndarray:
        """World position of the first arm's tip [m] at its current pose."""
        arm = self.arms[0]
        return arm.pose(arm.data.qpos.copy())

    def pose(self, qpos: np.ndarray | Sequence[np.ndarray]) -> np.ndarray:
        """Pose every arm (one qpos (nq,) each, or one qpos for a single arm).

        Returns the tip positions [m], (3,) for one arm, (arms, 3) for several.
        """
        one = len(self.arms) == 1 and np.ndim(qpos) == 1
        per_arm = [np.asarray(qpos)] if one else list(qpos)
        if len(per_arm) != len(self.arms):
            raise SlfmError(f"need one qpos per arm: {len(self.arms)} arms, got {len(per_arm)}")
        tips = np.array([arm.pose(q) for arm, q in zip(self.arms, per_arm, strict=True)])
        mujoco.mj_camlight(self.model, self.data)  # camera poses are not part of kinematics
        return tips[0] if len(self.arms) == 1 else tips

    def render(
        self,
        qpos: np.ndarray | Sequence[np.ndarray],
        reference_angle: float | None = None,
        trail: np.ndarray | Sequence[np.ndarray | None] | None = None,
        text: Sequence[tuple[str, str]] = (),
        footer: str = "",
        legend: Sequence[str] = (),
    ) -> np.ndarray:
        """Render one frame (height, width, 3) uint8.

        Args:
            qpos: Joint positions (nq,) of the one arm, or one array per arm.
            reference_angle: y_d [rad]: a translucent ghost link at this angle.
            trail: Recent tip positions (k, 3) [m], oldest first, drawn as a fading line;
                one per arm (or None) when there are several arms.
            text: (label, value) rows written in the top-left corner.
            footer: One line written in the bottom-left corner.
            legend: One line per arm, written top-right in the arm's colour.
        """
        self.pose(qpos)
        trails = cast(
            list[np.ndarray | None],
            [trail] if len(self.arms) == 1 else list(trail or [None] * len(self.arms)),
        )
        for view, camera, shadows in zip(self._views, self._cameras, self._shadows, strict=True):
            self._build_scene(camera, reference_angle, trails)
            self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self._reflection
            self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
            mujoco.mjr_render(view, self._scene, self._con)
        self._overlay(text, footer, legend, reference_angle is not None or trail is not None)
        mujoco.mjr_readPixels(self._rgb, None, self._viewport, self._con)
        return np.flipud(self._rgb).copy()

    def _build_scene(
        self,
        camera: mujoco.MjvCamera,
        reference_angle: float | None,
        trails: Sequence[np.ndarray | None],
    ) -> None:
        scn = self._scene
        mujoco.mjv_updateScene(
            self.model,
            self.data,
            self._option,
            self._perturb,
            camera,
            mujoco.mjtCatBit.mjCAT_ALL,
            scn,
        )
        for arm in self.arms[1:]:
            first = scn.ngeom
            mujoco.mjv_addGeoms(
                arm.model,
                arm.data,
                self._arm_option,
                self._perturb,
                mujoco.mjtCatBit.mjCAT_ALL,
                scn,
            )
            for i in range(first, scn.ngeom):
                scn.geoms[i].pos[2] += arm.lift
        for arm in self.arms:
            if arm.bends:
                theta, alpha = arm.data.qpos[0], arm.data.qpos[1]
                self._add_chain(
                    bent_link(theta, alpha, arm.length),
                    arm.lift,
                    LINK_RADIUS,
                    [arm.rgba] * LINK_CAPSULES,
                )
        colours = (
            [np.array(TRAIL_RGBA, dtype=np.float32)]
            if len(self.arms) == 1
            else [np.array([*arm.rgba[:3], 0.9], dtype=np.float32) for arm in self.arms]
        )
        for points, rgba, arm in zip(trails, colours, self.arms, strict=False):
            if points is not None and len(points) > 1:
                points = np.asarray(points, dtype=float)
                n = len(points) - 1
                fade = [
                    np.array([*rgba[:3], rgba[3] * (k + 1) / n], dtype=np.float32) for k in range(n)
                ]
                self._add_chain(points[:, :2], points[0, 2] + arm.lift, TRAIL_RADIUS, fade)
        if reference_angle is not None:
            self._add_ghost(float(reference_angle))

    def _overlay(
        self,
        text: Sequence[tuple[str, str]],
        footer: str,
        legend: Sequence[str],
        ghost_or_trail: bool,
    ) -> None:
        font, full = mujoco.mjtFont.mjFONT_NORMAL, self._viewport
        if text:
            mujoco.mjr_overlay(
                font,
                mujoco.mjtGridPos.mjGRID_TOPLEFT,
                full,
                "\n".join(k for k, _ in text),
                "\n".join(v for _, v in text),
                self._con,
            )
        if footer:
            mujoco.mjr_overlay(
                font, mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, full, footer, "", self._con
            )
        if ghost_or_trail:
            mujoco.mjr_overlay(
                font,
                mujoco.mjtGridPos.mjGRID_BOTTOMRIGHT,
                full,
                "green\nred" if len(self.arms) == 1 else "green",
                "reference y_d\ntip path" if len(self.arms) == 1 else "reference y_d",
                self._con,
            )
        if legend:
            self._legend(legend, text)

    def _text_width(self, line: str) -> int:
        return sum(int(self._con.charWidth[ord(c)]) for c in line if ord(c) < 127)

    def _legend(self, lines: Sequence[str], text: Sequence[tuple[str, str]] = ()) -> None:
        """Lines in the top-right corner, each in its arm's colour, on a dark box.

        Where the box would cover the top-left ``text`` block (a narrow frame), it goes
        under that block instead.
        """
        con, pad = self._con, 4
        step = int(round(1.25 * con.charHeight))
        wide = max(self._text_width(line) for line in lines)
        top = 0  # rows from the top edge [px]
        if text:
            # mjr_overlay: label and value columns, a few character widths of margin.
            text_wide = (
                max(self._text_width(k) for k, _ in text)
                + max(self._text_width(v) for _, v in text)
                + 6 * con.charWidth[ord("0")]
            )
            if text_wide + wide + 2 * pad > self.width:
                top = int(round(1.35 * con.charHeight * len(text))) + 2 * pad
        left = max(0, self.width - wide - 2 * pad) if top == 0 else 0
        box = mujoco.MjrRect(
            left,
            max(0, self.height - top - step * len(lines) - 2 * pad),
            min(self.width, wide + 2 * pad),
            min(self.height, step * len(lines) + 2 * pad),
        )
        mujoco.mjr_rectangle(box, 0.0, 0.0, 0.0, 0.6)
        mujoco.mjr_rectangle(self._viewport, 0.0, 0.0, 0.0, 0.0)  # mjr_text: whole frame
        for k, (line, arm) in enumerate(zip(lines, self.arms, strict=False)):
            y = self.height - top - pad - (k + 1) * step + 0.25 * step
            mujoco.mjr_text(
                mujoco.mjtFont.mjFONT_NORMAL,
                line,
                con,
                (box.left + pad) / self.width,
                y / self.height,
                *(float(c) for c in arm.rgba[:3]),
            )

    def _new_geom(self) -> mujoco.MjvGeom | None:
        scn = self._scene
        if scn.ngeom >= scn.maxgeom:
            return None
        scn.ngeom += 1
        return scn.geoms[scn.ngeom - 1]

    def _add_chain(
        self, points: np.ndarray, z: float, radius: float, colours: Sequence[np.ndarray]
    ) -> None:
        """Capsules from points[k] to points[k + 1] ((m, 2) [m], in the plane at height z)."""
        for k, rgba in enumerate(colours):
            geom = self._new_geom()
            if geom is None:
                return
            mujoco.mjv_initGeom(
                geom,
                mujoco.mjtGeom.mjGEOM_CAPSULE,
                np.zeros(3),
                np.zeros(3),
                np.eye(3).reshape(-1),
                np.asarray(rgba, dtype=np.float32),
            )
            mujoco.mjv_connector(
                geom,
                mujoco.mjtGeom.mjGEOM_CAPSULE,
                radius,
                np.array([*points[k], z]),
                np.array([*points[k + 1], z]),
            )

    def _add_ghost(self, angle: float) -> None:
        r = self.tip_radius
        c, s = math.cos(angle), math.sin(angle)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).reshape(-1)
        rgba = np.array(REFERENCE_RGBA, dtype=np.float32)
        lift = -GHOST_DROP
        bar = self._new_geom()
        if bar is not None:
            mujoco.mjv_initGeom(
                bar,
                mujoco.mjtGeom.mjGEOM_BOX,
                np.array([r / 2, GHOST_HALF_WIDTH, 0.004]),
                np.array([c * r / 2, s * r / 2, lift]),
                rot,
                rgba,
            )
        ball = self._new_geom()
        if ball is not None:
            mujoco.mjv_initGeom(
                ball,
                mujoco.mjtGeom.mjGEOM_SPHERE,
                np.array([0.024, 0, 0]),
                np.array([c * r, s * r, lift]),
                np.eye(3).reshape(-1),
                rgba,
            )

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
