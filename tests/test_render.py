"""Offscreen videos by structure: frame shape, not blank, motion, file frame count and size."""

import imageio.v2 as imageio
import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.outputs import render as R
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
    meta = {"scenario": "test", "plant": plant, "controller": "proposed", "params": {},
            "segments": segments, "status": "ok", "message": ""}
    return Trace(t=t, x=x, y_d=y_d, u=np.zeros(n), kc=np.ones((4, n)), qpos=qpos, meta=meta)


@pytest.fixture(scope="module")
def trace():
    return synthetic_trace()


def test_three_frames_show_the_arm_moving(trace):
    frames = R.render_frames(trace, [0.0, 0.4, 0.8], width=W, height=H)
    assert frames.shape == (3, H, W, 3) and frames.dtype == np.uint8
    for frame in frames:
        assert frame.std() > 10.0  # not blank
    for a, b in ((0, 1), (1, 2)):
        changed = np.any(frames[a] != frames[b], axis=-1).mean()
        assert changed > 0.005, f"frames {a} and {b} barely differ ({changed:.4f})"


def test_perspective_camera_differs_from_top(trace):
    top = R.render_frames(trace, [0.5], width=W, height=H, camera="top")[0]
    persp = R.render_frames(trace, [0.5], width=W, height=H, camera="perspective")[0]
    assert np.abs(top.astype(int) - persp).mean() > 5.0


def test_frame_times_are_real_time(trace):
    times = R.frame_times(trace, fps=30)
    assert len(times) == 31 and times[-1] == pytest.approx(1.0)
    np.testing.assert_allclose(np.diff(times), 1 / 30)
    assert len(R.frame_times(trace, fps=10, start=0.25, end=0.75)) == 6


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_video_has_expected_frames_and_size(tmp_path, trace, suffix):
    path = tmp_path / f"arm{suffix}"
    stats = R.render_video(trace, path, width=W, height=H, fps=10)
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
    frame = R.render_frames(beam, [0.5], width=W, height=H)[0]
    assert frame.shape == (H, W, 3) and frame.std() > 10.0


@pytest.mark.parametrize("kwargs, message", [
    ({"camera": "side"}, "unknown camera 'side'; available: top, perspective, free"),
    ({"width": 5000}, "frame width must be between 16 and 4096 px, got 5000"),
    ({"height": 8}, "frame height must be between 16 and 4096 px, got 8"),
    ({"width": 161}, "MP4 (H.264, yuv420p) needs an even width and height, got 161x120"),
    ({"fps": 0}, "fps must be in [1, 240], got 0"),
    ({"fps": 0.001}, "fps must be in [1, 240], got 0.001"),
    ({"start": 0.5, "end": 0.2}, "need 0 <= start < end <= 1 s"),
    ({"quality": 11}, "quality must be between 0 and 10, got 11"),
    ({"samples": -1}, "samples must be an integer from 0 to 16, got -1"),
])
def test_bad_render_options(tmp_path, trace, kwargs, message):
    options = {"width": W, "height": H, **kwargs}
    with pytest.raises(SlfmError) as info:
        R.render_video(trace, tmp_path / "arm.mp4", **options)
    assert str(info.value).startswith(message) and "\n" not in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_bad_paths_and_traces(tmp_path, trace):
    with pytest.raises(SlfmError, match=r"video path must end in .mp4 or .gif"):
        R.render_video(trace, tmp_path / "arm.avi")
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(SlfmError, match="cannot write"):
        R.render_video(trace, blocker / "arm.mp4", width=W, height=H)
    wrong = synthetic_trace(nq=3)
    with pytest.raises(SlfmError, match=r"trace qpos has shape \(3, 101\), but the mujoco model "
                                        r"has nq = 2"):
        R.render_frames(wrong, [0.0], width=W, height=H)
    odd = synthetic_trace(plant="rubber")
    with pytest.raises(SlfmError, match="cannot render plant 'rubber'"):
        R.render_frames(odd, [0.0], width=W, height=H)


def test_interrupted_video_leaves_no_file(tmp_path, trace, monkeypatch):
    def broken(*args, **kwargs):
        yield np.zeros((H, W, 3), np.uint8)
        raise KeyboardInterrupt

    monkeypatch.setattr(R, "iter_frames", broken)
    with pytest.raises(KeyboardInterrupt):
        R.render_video(trace, tmp_path / "arm.mp4", width=W, height=H)
    assert list(tmp_path.iterdir()) == []


def test_cli_render(tmp_path, capsys, trace):
    trace.save(tmp_path / "run")
    out = tmp_path / "arm.mp4"
    args = ["render", str(tmp_path / "run"), "--out", str(out), "--width", str(W),
            "--height", str(H), "--fps", "10", "--end", "0.5", "--samples", "0"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "6 frames, 160x120 at 10 fps" in text and "frames/s" in text
    assert out.stat().st_size > 0


@pytest.mark.parametrize("extra, message", [
    (["--camera", "side"], "unknown camera 'side'"),
    (["--width", "9999"], "frame width must be between"),
    (["--out", "RUN/blocked/arm.mp4"], "cannot write"),
])
def test_cli_render_bad_input_exits_2(tmp_path, capsys, trace, extra, message):
    trace.save(tmp_path / "run")
    (tmp_path / "run" / "blocked").write_text("")
    extra = [e.replace("RUN", str(tmp_path / "run")) for e in extra]
    assert main(["render", str(tmp_path / "run"), "--out", str(tmp_path / "a.mp4"),
                 *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("slfm render: error: ") and message in err and err.count("\n") == 1


def test_cli_render_without_trace_exits_2(tmp_path, capsys):
    assert main(["render", str(tmp_path), "--out", str(tmp_path / "a.mp4")]) == 2
    assert "no trace.npz in run directory" in capsys.readouterr().err


def test_no_working_gl_backend_is_one_line_error(monkeypatch, trace):
    monkeypatch.setattr(R, "_chosen_backend", None)
    monkeypatch.setattr(R, "_backend_order", lambda: ("nonexistent",))
    with pytest.raises(SlfmError, match=r"^no OpenGL backend can render offscreen "
                                        r"\(nonexistent: .*\); install EGL"):
        R.render_frames(trace, [0.0], width=W, height=H)


def test_unusable_user_gl_choice_is_named(monkeypatch):
    monkeypatch.setattr(R, "_chosen_backend", None)
    monkeypatch.setenv("MUJOCO_GL", "wgl")
    with pytest.raises(SlfmError, match="MUJOCO_GL='wgl' cannot render offscreen here"):
        R.create_gl_context(W, H)
