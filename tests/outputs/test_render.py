"""Offscreen videos by structure: frame shape, not blank, motion, file frame count and size."""

import os

import imageio.v2 as imageio
import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.outputs import labels as Lb
from slfm_mujoco.outputs import panel as P
from slfm_mujoco.outputs import render as R
from slfm_mujoco.outputs import video as V
from slfm_mujoco.sim.trace import Trace

W, H = 160, 120  # small frames keep the software renderer fast


def synthetic_trace(n=101, duration=1.0, plant="mujoco", nq=2, segments=None):
    """A Trace with the arm swinging through ~1.5 rad, in the closed loop's shapes."""
    t = np.linspace(0.0, duration, n)
    y_d = 1.5 * np.sin(2 * t)
    y = y_d + 0.05 * np.sin(9 * t)
    alpha = 0.04 * np.sin(7 * t)
    x = np.stack([y, np.gradient(y, t), alpha, np.gradient(alpha, t)])
    qpos = np.zeros((nq, n))
    qpos[0] = y - alpha
    qpos[1:] = alpha / (nq - 1)
    meta = {
        "scenario": "test",
        "plant": plant,
        "controller": "proposed",
        "params": {},
        "segments": segments,
        "status": "ok",
        "message": "",
    }
    return Trace(t=t, x=x, y_d=y_d, u=np.zeros(n), kc=np.ones((4, n)), qpos=qpos, meta=meta)


@pytest.fixture(scope="module")
def trace():
    return synthetic_trace()


def test_three_frames_show_the_arm_moving(trace):
    frames = V.render_frames(trace, [0.0, 0.4, 0.8], width=W, height=H)
    assert frames.shape == (3, H, W, 3) and frames.dtype == np.uint8
    for frame in frames:
        assert frame.std() > 10.0  # not blank
    for a, b in ((0, 1), (1, 2)):
        changed = np.any(frames[a] != frames[b], axis=-1).mean()
        assert changed > 0.005, f"frames {a} and {b} barely differ ({changed:.4f})"


def test_perspective_camera_differs_from_top(trace):
    top = V.render_frames(trace, [0.5], width=W, height=H, camera="top")[0]
    persp = V.render_frames(trace, [0.5], width=W, height=H, camera="perspective")[0]
    assert np.abs(top.astype(int) - persp).mean() > 5.0


def test_frame_times_are_real_time(trace):
    times = V.frame_times(trace, fps=30)
    assert len(times) == 31 and times[-1] == pytest.approx(1.0)
    np.testing.assert_allclose(np.diff(times), 1 / 30)
    assert len(V.frame_times(trace, fps=10, start=0.25, end=0.75)) == 6


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_video_has_expected_frames_and_size(tmp_path, trace, suffix):
    path = tmp_path / f"arm{suffix}"
    stats = V.render_video(trace, path, width=W, height=H, fps=10)
    assert stats.frames == 11 and stats.backend in R.GL_BACKENDS
    assert stats.frames_per_second > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # no temp left
    if suffix == ".mp4":
        reader = imageio.get_reader(path)
        try:
            assert reader.count_frames() == 11
            assert tuple(reader.get_meta_data()["size"]) == (W, H)
            assert reader.get_meta_data()["fps"] == pytest.approx(10)
        finally:
            reader.close()
    else:
        frames = imageio.mimread(path)
        assert len(frames) == 11 and frames[0].shape[:2] == (H, W)


def test_buffer_grows_for_large_frames(trace):
    model = R.model_for_trace(trace)
    width = int(model.vis.global_.offwidth) + 64
    with R.ArmRenderer(model, width=width, height=32) as renderer:
        frame = renderer.render(trace.qpos[:, 0])
    assert frame.shape == (32, width, 3)
    assert model.vis.global_.offwidth >= width


def test_beam_trace_renders_if_available():
    pytest.importorskip("slfm_mujoco.plant.beam")
    beam = synthetic_trace(plant="beam", nq=4, segments=3)
    frame = V.render_frames(beam, [0.5], width=W, height=H)[0]
    assert frame.shape == (H, W, 3) and frame.std() > 10.0


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"camera": "side"}, "unknown camera 'side'; available: top, perspective, free"),
        ({"camera": "top+side"}, "unknown camera 'side'; available: top, perspective, free"),
        ({"width": 5000}, "frame width must be between 16 and 4096 px, got 5000"),
        ({"height": 8}, "frame height must be between 16 and 4096 px, got 8"),
        ({"width": 161}, "MP4 (H.264, yuv420p) needs an even width and height, got 161x120"),
        ({"fps": 0}, "fps must be in [1, 240], got 0"),
        ({"fps": 0.001}, "fps must be in [1, 240], got 0.001"),
        ({"start": 0.5, "end": 0.2}, "need 0 <= start < end <= 1 s"),
        ({"quality": 11}, "quality must be between 0 and 10, got 11"),
        ({"samples": -1}, "samples must be an integer from 0 to 16, got -1"),
    ],
)
def test_bad_render_options(tmp_path, trace, kwargs, message):
    options = {"width": W, "height": H, **kwargs}
    with pytest.raises(SlfmError) as info:
        V.render_video(trace, tmp_path / "arm.mp4", **options)
    assert str(info.value).startswith(message) and "\n" not in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_bad_paths_and_traces(tmp_path, trace):
    with pytest.raises(SlfmError, match=r"video path must end in .mp4 or .gif"):
        V.render_video(trace, tmp_path / "arm.avi")
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(SlfmError, match="cannot write"):
        V.render_video(trace, blocker / "arm.mp4", width=W, height=H)
    wrong = synthetic_trace(nq=3)
    with pytest.raises(
        SlfmError,
        match=r"trace qpos has shape \(3, 101\), but the mujoco model "
        r"has nq = 2",
    ):
        V.render_frames(wrong, [0.0], width=W, height=H)
    odd = synthetic_trace(plant="rubber")
    with pytest.raises(SlfmError, match="cannot render plant 'rubber'"):
        V.render_frames(odd, [0.0], width=W, height=H)


def test_interrupted_video_leaves_no_file(tmp_path, trace, monkeypatch):
    def broken(*args, **kwargs):
        yield np.zeros((H, W, 3), np.uint8)
        raise KeyboardInterrupt

    monkeypatch.setattr(V, "iter_frames", broken)
    with pytest.raises(KeyboardInterrupt):
        V.render_video(trace, tmp_path / "arm.mp4", width=W, height=H)
    assert list(tmp_path.iterdir()) == []


def test_cli_render(tmp_path, capsys, trace):
    trace.save(tmp_path / "run")
    out = tmp_path / "arm.mp4"
    args = [
        "render",
        str(tmp_path / "run"),
        "--out",
        str(out),
        "--width",
        str(W),
        "--height",
        str(H),
        "--fps",
        "10",
        "--end",
        "0.5",
        "--samples",
        "0",
    ]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "6 frames, 160x120 at 10 fps" in text and "frames/s" in text
    assert out.stat().st_size > 0


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--camera", "side"], "unknown camera 'side'"),
        (["--width", "9999"], "frame width must be between"),
        (["--out", "RUN/blocked/arm.mp4"], "cannot write"),
    ],
)
def test_cli_render_bad_input_exits_2(tmp_path, capsys, trace, extra, message):
    trace.save(tmp_path / "run")
    (tmp_path / "run" / "blocked").write_text("")
    extra = [e.replace("RUN", str(tmp_path / "run")) for e in extra]
    assert main(["render", str(tmp_path / "run"), "--out", str(tmp_path / "a.mp4"), *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("slfm render: error: ") and message in err and err.count("\n") == 1


def test_cli_render_without_trace_exits_2(tmp_path, capsys):
    assert main(["render", str(tmp_path), "--out", str(tmp_path / "a.mp4")]) == 2
    assert "no trace.npz in run directory" in capsys.readouterr().err


def test_no_working_gl_backend_is_one_line_error(monkeypatch, trace):
    monkeypatch.setattr(R, "_chosen_backend", None)
    monkeypatch.setattr(R, "_backend_order", lambda: ("nonexistent",))
    with pytest.raises(
        SlfmError,
        match=r"^no OpenGL backend can render offscreen "
        r"\(nonexistent: .*\); install EGL",
    ):
        V.render_frames(trace, [0.0], width=W, height=H)


def test_unusable_user_gl_choice_is_named(monkeypatch):
    monkeypatch.setattr(R, "_chosen_backend", None)
    monkeypatch.setenv("MUJOCO_GL", "wgl")
    with pytest.raises(SlfmError, match="MUJOCO_GL='wgl' cannot render offscreen here"):
        R.create_gl_context(W, H)


# -- the bending link, by structure -------------------------------------------------------


def test_bent_link_is_clamped_at_the_hub_and_ends_at_the_tip_angle():
    theta, alpha, length = 0.4, 0.1, 0.5
    pts = R.bent_link(theta, alpha, length, n=200)
    np.testing.assert_allclose(pts[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(
        pts[-1], length * np.array([np.cos(theta + alpha), np.sin(theta + alpha)]), atol=1e-15
    )
    root = pts[1] - pts[0]
    assert abs(np.arctan2(root[1], root[0]) - theta) < 2e-3  # leaves the hub along θ
    # In the hub's frame the lateral offset is the cantilever shape w(ξ) = α L (3ξ² − ξ³)/2
    # to first order in α (the polar layout differs at O(α³)).
    c, s = np.cos(theta), np.sin(theta)
    lateral = -s * pts[:, 0] + c * pts[:, 1]
    xi = np.linspace(0, 1, 201)
    np.testing.assert_allclose(
        lateral, alpha * length * (3 * xi**2 - xi**3) / 2, atol=alpha**3 * length
    )


def top_projection(renderer, point, view_width, height):
    """Pixel (column, row) of a world point in the ``top`` camera: a pinhole model."""
    model, data = renderer.model, renderer.data
    cam = model.camera("top").id
    rot = data.cam_xmat[cam].reshape(3, 3)  # columns: camera x (right), y (up), z (back)
    pc = rot.T @ (np.asarray(point, float) - data.cam_xpos[cam])
    f = (height / 2) / np.tan(np.radians(model.cam_fovy[cam]) / 2)
    return np.array([view_width / 2 + f * pc[0] / -pc[2], height / 2 - f * pc[1] / -pc[2]])


def pixel_centres(mask):
    rows, cols = np.nonzero(mask)
    return np.stack([cols + 0.5, rows + 0.5], axis=1)


def link_mask(frame):
    r, g, b = (frame[..., i].astype(int) for i in range(3))  # the orange link material
    return (r > 120) & (g > 60) & (b < 90) & (r - b > 80) & (r > g + 30)


def tip_mask(frame):
    r, g, b = (frame[..., i].astype(int) for i in range(3))  # the red tip material
    return (r > 100) & (g < 60) & (b < 60)


POSE = np.array([0.4, 0.25])  # θ, α [rad]: a large deflection, so the bend spans pixels


@pytest.fixture(scope="module")
def top_frame(trace):
    model = R.model_for_trace(trace)
    with R.ArmRenderer(model, 640, 480, camera="top") as renderer:
        frame = renderer.render(POSE)
        project = lambda p: top_projection(renderer, p, 640, 480)  # noqa: E731
        yield frame, project, renderer.tip_radius


def test_rendered_link_bends_by_the_shape_midpoint_offset(top_frame):
    frame, project, length = top_frame
    theta, alpha = POSE
    hub, tip = (
        project([0, 0, 0]),
        project([length * np.cos(theta + alpha), length * np.sin(theta + alpha), 0]),
    )
    chord = (tip - hub) / np.linalg.norm(tip - hub)
    normal = np.array([-chord[1], chord[0]])
    # The drawn centre line (capsules at z = 0) projected, and its offset from the chord
    # where it crosses the chord's midpoint.
    line = np.array([project([*p, 0.0]) for p in R.bent_link(theta, alpha, length, n=400)])
    along = (line - hub) @ chord
    mid = 0.5 * np.linalg.norm(tip - hub)
    expected = float(np.interp(mid, along, (line - hub) @ normal))
    assert abs(expected) > 4.0  # a straight bar would be several pixels off
    px = pixel_centres(link_mask(frame))
    s, d = (px - hub) @ chord, (px - hub) @ normal
    band = np.abs(s - mid) < 2.0
    assert band.sum() > 10
    assert abs(float(np.mean(d[band])) - expected) < 1.5
    # The chord itself, away from the hub and the tip, holds no link pixel: the bar is gone.
    assert not np.any((np.abs(d) < 0.5) & (np.abs(s - mid) < 2.0))


def test_rendered_tip_marker_sits_at_the_tip_angle(top_frame):
    frame, project, length = top_frame
    y = POSE.sum()  # x1 = θ + α
    centroid = pixel_centres(tip_mask(frame)).mean(axis=0)
    expected = project([length * np.cos(y), length * np.sin(y), 0.0])
    assert np.linalg.norm(centroid - expected) < 1.5
    wrong = project([length * np.cos(POSE[0]), length * np.sin(POSE[0]), 0.0])
    assert np.linalg.norm(centroid - wrong) > 10  # θ alone is far off


def test_overlay_shows_hub_and_tip_angles(trace):
    class Recorder:
        arms = [type("Arm", (), {"pose": staticmethod(lambda q: np.zeros(3))})()]

        def render(self, qpos, **kwargs):
            self.text = dict(kwargs["text"])
            self.qpos = qpos
            return np.zeros((2, 2, 3), np.uint8)

    rec = Recorder()
    list(V.iter_frames(trace, np.array([0.3]), rec))
    theta = np.interp(0.3, trace.t, trace.qpos[0])
    y = np.interp(0.3, trace.t, trace.x[0])
    assert rec.text["hub angle theta"] == f"{theta:+.3f} rad"
    assert rec.text["tip angle y"] == f"{y:+.3f} rad"
    assert abs(y - theta - np.interp(0.3, trace.t, trace.x[2])) < 1e-3  # y = θ + α


def test_default_view_is_top_beside_perspective(trace):
    def frame(width, camera=R.DEFAULT_CAMERA):
        with R.ArmRenderer(R.model_for_trace(trace), width, H, camera) as renderer:
            return renderer.render(POSE).astype(int)  # no text: only the views

    both, top, persp = frame(2 * W), frame(W, "top"), frame(W, "perspective")
    assert both.shape == (H, 2 * W, 3)
    assert np.abs(both[:, :W] - top).mean() < 1.0
    assert np.abs(both[:, W:] - persp).mean() < 1.0
    assert np.abs(top - persp).mean() > 5.0


# -- comparisons ---------------------------------------------------------------------------


def run_of(controller, theta, duration=1.0):
    tr = synthetic_trace(duration=duration)
    tr.meta = {**tr.meta, "controller": controller}
    tr.qpos = np.zeros_like(tr.qpos)
    tr.qpos[0] = theta
    return tr


def test_comparison_draws_one_arm_per_run_in_its_colour():
    runs = [run_of("proposed", -1.2), run_of("dsc", 0.0), run_of("smc", 1.2)]
    model = R.model_for_trace(runs[0])
    models = [R.model_for_trace(r) for r in runs]
    with R.ArmRenderer(models, 640, 480, camera="top", colours=R.ARM_COLOURS[:3]) as renderer:
        frame = renderer.render([r.qpos[:, 0] for r in runs])
        project = lambda p: top_projection(renderer, p, 640, 480)  # noqa: E731
    assert model.nq == 2
    palette = np.array(R.ARM_COLOURS[:3])
    palette = palette / np.linalg.norm(palette, axis=1, keepdims=True)
    for k, theta in enumerate((-1.2, 0.0, 1.2)):
        col, row = project([0.3 * np.cos(theta), 0.3 * np.sin(theta), 0.0]).astype(int)
        patch = frame[row - 1 : row + 2, col - 1 : col + 2].reshape(-1, 3).astype(float)
        direction = patch.mean(axis=0) / np.linalg.norm(patch.mean(axis=0))
        assert int(np.argmax(palette @ direction)) == k


def test_comparison_video_frames_on_the_common_span(tmp_path):
    runs = [run_of("proposed", 0.0), run_of("dsc", 1.0, duration=0.6)]
    stats = V.render_video(runs, tmp_path / "cmp.mp4", width=W, height=H, fps=10)
    assert stats.arms == 2 and stats.labels == ("proposed", "dsc")
    assert stats.frames == 7 and stats.end == pytest.approx(0.6)  # [0, 0.6] s at 10 fps
    reader = imageio.get_reader(tmp_path / "cmp.mp4")
    try:
        assert reader.count_frames() == 7
    finally:
        reader.close()


def test_default_labels_name_what_differs():
    a, b = run_of("proposed", 0.0), run_of("dsc", 0.0)
    assert Lb.default_labels([a, b]) == ["proposed", "dsc"]
    assert Lb.default_labels([a, run_of("proposed", 1.0)]) == ["run 1", "run 2"]


def cursor_columns(panel_rgb):
    hit = np.all(panel_rgb == np.array(P.CURSOR_RGB, np.uint8), axis=-1)
    counts = hit.sum(axis=0)
    return np.flatnonzero(counts > 0.3 * panel_rgb.shape[0])


def spine_columns(panel_rgb):
    dark = panel_rgb.astype(int).sum(axis=-1) < 150
    return np.flatnonzero(dark.sum(axis=0) > 0.5 * panel_rgb.shape[0])


def test_panel_cursor_moves_with_time(trace):
    chart = P.StripChart([trace], ["run"], 400, 200, 0.0, 1.0, R.ARM_COLOURS)
    spines = spine_columns(chart.background)  # left and right spines of the two axes
    groups = np.split(spines, np.flatnonzero(np.diff(spines) > 2) + 1)
    left, right = groups[0].mean(), groups[1].mean()  # the y axes' frame
    for t in (0.0, 0.25, 0.8):
        cols = cursor_columns(chart.frame(t)[:, : int(right) + 3])
        assert cols.size == P.CURSOR_WIDTH
        assert abs(cols.mean() - (left + t * (right - left))) < 1.5


def test_panel_is_stacked_under_the_arm_in_each_frame(trace):
    frames = V.render_frames(trace, [0.2, 0.7], width=2 * W, height=H, panel=True)
    assert frames.shape == (2, H + P.panel_height(H), 2 * W, 3)
    first, second = (cursor_columns(f[H:]) for f in frames)
    assert first.size and second.size and second.mean() > first.mean() + 10


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: [run_of("a", 0.0), shifted(run_of("b", 0.0), 5.0)], "the runs share no time span"),
        (
            lambda: [run_of("a", 0.0), other_reference(run_of("b", 0.0))],
            "runs track different references: b's y_d differs from a's by up to",
        ),
        (lambda: [run_of(str(k), 0.0) for k in range(9)], "at most 8 runs fit in one video"),
    ],
)
def test_bad_comparisons_are_one_line_errors(tmp_path, make, message):
    with pytest.raises(SlfmError) as info:
        V.render_video(make(), tmp_path / "cmp.mp4", width=W, height=H)
    assert str(info.value).startswith(message) and "\n" not in str(info.value)
    assert list(tmp_path.iterdir()) == []


def shifted(tr, dt):
    tr.t = tr.t + dt
    return tr


def other_reference(tr):
    tr.y_d = tr.y_d + 0.1
    return tr


def test_cli_comparison_with_panel(tmp_path, capsys):
    run_of("proposed", 0.0).save(tmp_path / "a")
    run_of("dsc", 1.0, duration=0.5).save(tmp_path / "b")
    out = tmp_path / "cmp.mp4"
    assert (
        main(
            [
                "render",
                str(tmp_path / "a"),
                str(tmp_path / "b"),
                "--out",
                str(out),
                "--width",
                str(W),
                "--height",
                str(H),
                "--fps",
                "10",
                "--panel",
                "--samples",
                "0",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert f"6 frames, {W}x{H + P.panel_height(H)} at 10 fps" in text
    assert "2 runs (proposed, dsc)" in text and "common span [0, 0.5] s" in text


def test_cli_comparison_of_different_references_exits_2(tmp_path, capsys):
    run_of("proposed", 0.0).save(tmp_path / "a")
    other_reference(run_of("dsc", 0.0)).save(tmp_path / "b")
    assert (
        main(["render", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "c.mp4")])
        == 2
    )
    err = capsys.readouterr().err
    assert err.startswith("slfm render: error: runs track different references")
    assert err.count("\n") == 1 and not (tmp_path / "c.mp4").exists()


def test_comparison_of_a_lumped_and_a_beam_run_draws_both():
    pytest.importorskip("slfm_mujoco.plant.beam")
    lumped = synthetic_trace()
    beam = synthetic_trace(plant="beam", nq=4, segments=3)
    beam.meta["controller"] = "dsc"
    frames = V.render_frames([lumped, beam], [0.5], width=W, height=H)
    assert frames.shape == (1, H, W, 3) and frames[0].std() > 10.0
    assert Lb.default_labels([lumped, beam]) == ["proposed mujoco", "dsc beam 3"]


def test_a_failed_backend_leaves_pyopengl_platform_as_it_was(monkeypatch):
    def failing(name):
        os.environ["PYOPENGL_PLATFORM"] = name.rsplit(".", 1)[-1]  # as mujoco.egl does
        raise ImportError(f"no {name}")

    monkeypatch.setattr(R, "_chosen_backend", None)
    monkeypatch.setattr(R, "_backend_order", lambda: ("egl", "osmesa"))
    monkeypatch.setattr(R.importlib, "import_module", failing)
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    with pytest.raises(SlfmError, match=r"egl: no mujoco.egl; osmesa: no mujoco.osmesa"):
        R.create_gl_context(W, H)
    assert "PYOPENGL_PLATFORM" not in os.environ


# -- videos at the renderer's speed (issue 34) ------------------------------------------------


def test_stills_of_a_video_are_the_frames_render_frames_draws(tmp_path):
    runs = [run_of("proposed", 0.0), run_of("dsc", 1.0)]
    options = {"width": W, "height": H, "samples": 0, "panel": True}
    stats = V.render_video(runs, tmp_path / "cmp.mp4", fps=10, end=0.5, stills=[0.7], **options)
    # One renderer for the video and its poster; the poster's chart spans the whole runs.
    expected = V.render_frames(runs, [0.7], **options)
    assert stats.stills.shape == expected.shape == (1, H + P.panel_height(H), W, 3)
    np.testing.assert_array_equal(stats.stills, expected)
    assert V.render_video(runs, tmp_path / "b.mp4", fps=10, **options).stills.shape[0] == 0
    with pytest.raises(SlfmError, match=r"^stills must lie in the runs' common span \[0, 1\] s"):
        V.render_video(runs, tmp_path / "c.mp4", fps=10, stills=[2.0], **options)


class _Writer:
    """An imageio writer stand-in: records the thread of each frame, fails at ``fail_at``."""

    def __init__(self, fail_at=None):
        self.threads, self.fail_at, self.closed = [], fail_at, False

    def append_data(self, frame):
        import threading

        self.threads.append(threading.current_thread())
        if len(self.threads) == self.fail_at:
            raise OSError("[Errno 32] Broken pipe\n\nFFMPEG COMMAND:\nffmpeg -y ...\n")

    def close(self):
        self.closed = True


def test_frames_are_encoded_in_a_second_thread(tmp_path, trace, monkeypatch):
    import threading

    import imageio.v2 as imageio

    writer = _Writer()
    monkeypatch.setattr(imageio, "get_writer", lambda *a, **k: writer)
    stats = V.render_video(trace, tmp_path / "arm.mp4", width=W, height=H, fps=10)
    assert len(writer.threads) == stats.frames == 11 and writer.closed
    assert threading.main_thread() not in writer.threads


def test_an_encoder_error_is_one_line_and_leaves_no_file(tmp_path, trace, monkeypatch):
    import imageio.v2 as imageio

    writer = _Writer(fail_at=3)
    monkeypatch.setattr(imageio, "get_writer", lambda *a, **k: writer)
    path = tmp_path / "arm.mp4"
    with pytest.raises(SlfmError) as info:
        V.render_video(trace, path, width=W, height=H, fps=10)
    assert str(info.value) == f"cannot encode {path}: [Errno 32] Broken pipe"
    assert writer.closed and list(tmp_path.iterdir()) == []


def test_signals_are_not_held_while_a_video_renders(tmp_path, trace, monkeypatch):
    """A Ctrl-C stops a long video at once: only the final rename holds signals back."""
    from slfm_mujoco.errors import signals_are_held

    held = []
    frames = V.iter_frames

    def watched(*args, **kwargs):
        for frame in frames(*args, **kwargs):
            held.append(signals_are_held())
            yield frame

    monkeypatch.setattr(V, "iter_frames", watched)
    V.render_video(trace, tmp_path / "arm.mp4", width=W, height=H, fps=10)
    assert len(held) == 11 and not any(held)
    assert oct((tmp_path / "arm.mp4").stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


@pytest.mark.parametrize("software, samples", [(True, 0), (False, 4)])
def test_multisampling_is_off_by_default_only_with_a_software_opengl(
    trace, monkeypatch, software, samples
):
    monkeypatch.setattr(R, "software_gl", lambda: software)
    with R.ArmRenderer(R.model_for_trace(trace), W, H) as renderer:
        assert renderer.samples == samples
        quality = renderer.model.vis.quality
        assert quality.numslices == R.SLICES and quality.numstacks == R.STACKS
        assert quality.shadowsize == R.SHADOW_SIZE
    with R.ArmRenderer(R.model_for_trace(trace), W, H, samples=2) as renderer:
        assert renderer.samples == 2


def test_this_machine_software_opengl_is_recognised(trace):
    with R.ArmRenderer(R.model_for_trace(trace), W, H) as renderer:
        from OpenGL import GL

        name = GL.glGetString(GL.GL_RENDERER).decode().lower()
        assert R.software_gl() == any(w in name for w in R.SOFTWARE_GL)
        assert renderer.samples == (0 if R.software_gl() else 4)
