"""Open-loop traces and ``slfm reproduce`` by structure: shapes, files, report, bad input."""

import json
import re
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.reproduce import (
    COMPARISON_OPTIONS,
    COMPARISON_VIDEOS,
    REPORT_FILE,
    SUMMARY_FILE,
    VIDEO_FILE,
    reproduce,
)
from slfm_mujoco.sim.open_loop import OPEN_LOOP_PLANTS, open_loop_traces
from slfm_mujoco.sim.scenario import load_scenario

SHORT = {"simulation.t_end": 0.3}
"""Overrides that make every run of a test a fraction of a second."""


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("table1-tuned", {**SHORT, "plant.disturbance": False})


@pytest.fixture(scope="module")
def traces(scenario):
    return open_loop_traces(scenario)


def test_open_loop_shapes_and_meta(scenario, traces):
    n = scenario.simulation.n_control
    assert list(traces) == list(OPEN_LOOP_PLANTS)
    for name, tr in traces.items():
        assert tr.t.shape == (n,) and tr.x.shape == (4, n) and tr.u.shape == (n,)
        assert tr.kc.shape == (4, n) and tr.y_d.shape == (n,) and not tr.y_d.any()
        assert tr.qpos.shape[1] == n and tr.internals == {}
        assert tr.meta["plant"] == name and tr.meta["status"] == "ok"
        np.testing.assert_allclose(tr.x[:, 0], scenario.x0)
        np.testing.assert_allclose(tr.t[1], scenario.simulation.control_period)
    assert traces["beam"].meta["segments"] == 10 and traces["beam"].qpos.shape[0] == 11
    assert traces["fractional"].meta["q"] == scenario.q
    # The same torque into every plant.
    for tr in traces.values():
        np.testing.assert_array_equal(tr.u, traces["mujoco"].u)


def test_open_loop_mujoco_matches_integer_model(traces):
    diff = np.abs(traces["mujoco"].x - traces["integer"].x).max()
    assert diff < 1e-9
    # ... and the fractional model does not (q = 0.9 is a different plant).
    assert np.abs(traces["mujoco"].x - traces["fractional"].x).max() > 1e-4


def test_open_loop_duration_and_bad_input(scenario):
    out = open_loop_traces(scenario, ("integer",), duration=0.1)
    assert len(out["integer"]) == round(0.1 / scenario.simulation.control_period)
    with pytest.raises(SlfmError, match="unknown plant 'nope'"):
        open_loop_traces(scenario, ("nope",))
    with pytest.raises(SlfmError, match="shape"):
        open_loop_traces(scenario, ("integer",), torque=lambda t: np.zeros(3))


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    code = main(["reproduce", "--out", str(out), "--quick", "--quiet",
                 *[f"--set={k}={v}" for k, v in SHORT.items()]])
    return out, code


def test_reproduce_quick_writes_report(quick_run):
    out, code = quick_run
    assert code == 0
    report = (out / REPORT_FILE).read_text()
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    assert all((out / link).is_file() for link in links), "a report link points nowhere"
    pngs = {p.relative_to(out).as_posix() for p in out.rglob("*.png")}
    assert pngs and pngs <= set(links), f"figures missing from the report: {pngs - set(links)}"
    for expected in ("table1-tuned/figures/plants.png", "open-loop/figures/plants.png",
                     "table2-tuned/mujoco/figures/fig14_compare_error.png", "arm_frame.png",
                     "rig-table1/mujoco/figures/lqr/rig_torque.png",
                     "rig-quanser/figures/proposed/rig_states.png"):
        assert expected in links
    # Both Table 2s, beside the paper's, on both plants.
    assert report.count("| controller | RMSE of S1 [rad] | paper RMSE") == 4
    assert "0.04194" in report and "barrier_breach" in report
    assert f"]({VIDEO_FILE})" in report and (out / VIDEO_FILE).stat().st_size > 0
    assert "−K_s/J_l" in report and "z1(0) ≈ -" in report
    assert "| quanser-rig, lqr |" in report and "| table1-rig, proposed |" in report
    summary = json.loads((out / SUMMARY_FILE).read_text())
    assert all(s["ok"] for s in summary["stages"].values())
    # The comparison videos: one arm per run, every frame of the runs' common span.
    for name, (_, runs, _) in COMPARISON_VIDEOS.items():
        stage = summary["stages"][f"video-{name}"]
        assert f"]({name}.mp4)" in report and f"{name}_frame.png" in links
        span = SHORT["simulation.t_end"] - 5e-4  # the last control update of the runs
        fps = COMPARISON_OPTIONS["fps"]
        expected = int(span * fps) + 1
        assert stage["runs"] == list(runs) and stage["end"] == pytest.approx((expected - 1) / fps)
        reader = imageio.get_reader(out / f"{name}.mp4")
        try:
            assert reader.count_frames() == stage["frames"] == expected
        finally:
            reader.close()
    assert not list(out.rglob("*.part")), "a temporary file was left behind"


def test_reproduce_quick_records_printed_failure(quick_run):
    out, _ = quick_run
    metrics = json.loads((out / "table1-printed/fractional/metrics.json").read_text())
    assert metrics["status"] == "barrier_breach" and "t = 0.0000 s" in metrics["message"]


def test_reproduce_bad_out_exits_2(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert main(["reproduce", "--out", str(blocker / "sub"), "--quick"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("slfm reproduce: error: cannot write to --out") and "\n" not in err


def test_reproduce_bad_override_is_one_line(tmp_path):
    with pytest.raises(SlfmError,
                       match=r"^unknown key simulation.nope; known in \[simulation\]: t_end, "):
        reproduce(tmp_path / "x", overrides={"simulation.nope": 1}, progress=False)
    assert not (Path(tmp_path / "x") / REPORT_FILE).exists()
