"""Offscreen videos of a saved run: the arm, a ghost of the reference, a tip trail, text.

Reads only a :class:`~slfm_mujoco.sim.trace.Trace`: the model is rebuilt from its ``meta``
(plant and parameters) and posed from its ``qpos``; nothing is simulated again. Frames are
sampled at the video's frame rate (qpos interpolated in time) so playback is real time.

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
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, cast

import mujoco
import numpy as np

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.outputs.labels import default_labels
from slfm_mujoco.outputs.panel import StripChart, panel_height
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
            shadow map capped at :data:`SHADOW_SIZE`, the lumped ``link_bar`` hidden, and,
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
        samples: Multisample anti-aliasing samples (default: the model's, 4); 0 renders
            ~2.4x faster with a software OpenGL, with jagged edges.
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
        self.model.vis.quality.shadowsize = min(int(self.model.vis.quality.shadowsize), SHADOW_SIZE)
        if samples is not None:
            if isinstance(samples, bool) or int(samples) != samples or not 0 <= samples <= 16:
                raise SlfmError(f"samples must be an integer from 0 to 16, got {samples!r}")
            self.model.vis.quality.offsamples = int(samples)
        self.arms = [
            self._make_arm(m, k, None if colours is None else colours[k])
            for k, m in enumerate(models)
        ]
        self.data = self.arms[0].data
        self.tip_radius = self.arms[0].length
        self.backend, self._gl = create_gl_context(self.width, self.height)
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


MIN_FPS = 1.0
"""Slowest frame rate [1/s]: slower, a real-time video of a 20 s run is a slide show of a
handful of frames (and a GIF's frame duration, 1000/fps ms, passes a minute at 0.016)."""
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
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or times.size == 0:
        raise SlfmError("times must be a non-empty 1-D sequence")
    traces = as_traces(traces)
    t0, t1 = common_span(traces)
    if times.min() < t0 - 1e-9 or times.max() > t1 + 1e-9:
        span = "the trace's span" if len(traces) == 1 else "the runs' common span"
        raise SlfmError(f"times must lie in {span} [{t0:g}, {t1:g}] s")
    traces, labels, times, models, colours = _setup(traces, times, 0, None, None, labels)
    chart = (
        StripChart(traces, labels, width, panel_height(height), t0, t1, colours or ARM_COLOURS)
        if panel
        else None
    )
    with ArmRenderer(models, width, height, camera, samples=samples, colours=colours) as renderer:
        return np.stack(list(iter_frames(traces, times, renderer, labels=labels, panel=chart)))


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

    @property
    def frames_per_second(self) -> float:
        """Rendering (and encoding) speed [frames/s]."""
        return self.frames / self.seconds if self.seconds > 0 else float("inf")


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
    import imageio.v2 as imageio

    began = time.perf_counter()
    with (
        ArmRenderer(models, width, height, camera, samples=samples, colours=colours) as renderer,
        atomic_path(path) as tmp,
    ):
        staged = tmp + path.suffix  # imageio picks the writer by the file's suffix
        try:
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
            try:
                for frame in iter_frames(traces, times, renderer, trail_seconds, labels, chart):
                    writer.append_data(frame)
            finally:
                writer.close()
            os.replace(staged, tmp)
        finally:
            if os.path.exists(staged):
                os.remove(staged)
        backend = renderer.backend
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
    )
