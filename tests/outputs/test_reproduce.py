"""Open-loop traces and ``slfm reproduce`` by structure: shapes, files, report, bad input."""

import json
import re
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest
from conftest import SHORT, quick_reproduce

import slfm_mujoco
from slfm_mujoco.cli import main
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.outputs.report import GALLERY_FILE
from slfm_mujoco.reproduce import (
    BEAM_OUTPUT_DESIGNS,
    BEAM_OUTPUT_SCENARIOS,
    BEAM_VIDEO_FILE,
    BEAM_VIDEO_SECONDS,
    COMPARISON_OPTIONS,
    COMPARISON_VIDEOS,
    REPORT_FILE,
    SUMMARY_FILE,
    VIDEO_FILE,
    reproduce,
)
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.open_loop import OPEN_LOOP_PLANTS, open_loop_traces
from slfm_mujoco.sim.trace import METRICS_FILE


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


def _links(markdown: str) -> list[str]:
    """Targets of the Markdown links and images of ``markdown``."""
    return re.findall(r"\]\(([^)]+)\)", markdown)


def test_reproduce_quick_writes_report(quick_run):
    out, code = quick_run
    assert code == 0
    report = (out / REPORT_FILE).read_text()
    assert all((out / link).is_file() for link in _links(report)), "a link points nowhere"
    # Every figure is inline, in a gallery the report links, or linked from the stopped runs.
    reachable = set(_links(report))
    for gallery in [link for link in _links(report) if link.endswith(GALLERY_FILE)]:
        folder = Path(gallery).parent
        text = (out / gallery).read_text()
        assert all((out / folder / link).is_file() for link in _links(text))
        reachable |= {(folder / link).as_posix() for link in _links(text)}
    pngs = {p.relative_to(out).as_posix() for p in out.rglob("*.png")}
    assert pngs and pngs <= reachable, f"figures the report does not reach: {pngs - reachable}"
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    posters = re.findall(r"\[!\[[^\]]*\]\(([^)]+)\)\]\([^)]+\.mp4\)", report)
    figures = [i for i in images if i not in posters]
    assert len(figures) <= 12, "the per-run figures belong in the galleries (videos aside)"
    for expected in (
        "table1-tuned/figures/plants.png",
        "open-loop/figures/plants.png",
        "table2-tuned/mujoco/figures/fig14_compare_error.png",
        "table1-tuned/mujoco/figures/transient.png",
    ):
        assert expected in images
    assert "arm_frame.png" in posters
    for expected in (
        "rig-table1/mujoco/figures/lqr/rig_torque.png",
        "rig-quanser/figures/proposed/rig_states.png",
    ):
        assert expected in reachable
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
        assert f"]({name}.mp4)" in report and f"{name}_frame.png" in posters
        span = SHORT["simulation.t_end"] - 5e-4  # the last control update of the runs
        fps = COMPARISON_OPTIONS["fps"]
        expected = int(span * fps) + 1
        assert stage["runs"] == list(runs) and stage["end"] == pytest.approx((expected - 1) / fps)
        reader = imageio.get_reader(out / f"{name}.mp4")
        try:
            assert reader.count_frames() == stage["frames"] == expected
        finally:
            reader.close()
    # The beam: the four designs on y = θ + λ x3 (BEAM.md §12) and the video of the beam.
    for scen in BEAM_OUTPUT_SCENARIOS:
        for design in BEAM_OUTPUT_DESIGNS:
            m = json.loads((out / "beam-output" / scen / design / METRICS_FILE).read_text())
            # A baseline without a barrier may break a bound and still finish "ok": the
            # row says so from the run's own ratios (lqr_y on the rig, BEAM.md §12).
            held = "held" if max(m["constraint_ratio"]) < 1 else "violated"
            assert f"| {scen}, {design} | {m['status']} | {held} |" in report
    beam = summary["stages"]["video-beam"]
    assert f"]({BEAM_VIDEO_FILE})" in report and "beam_frame.png" in posters
    assert beam["end"] <= BEAM_VIDEO_SECONDS + 1e-9 and beam["frames"] > 1
    reader = imageio.get_reader(out / BEAM_VIDEO_FILE)
    try:
        frame = reader.get_data(0)
        assert reader.count_frames() == beam["frames"] and frame.ndim == 3 and frame.std() > 0
    finally:
        reader.close()
    assert not list(out.rglob("*.part")), "a temporary file was left behind"


def test_reproduce_report_leads_with_the_summary(quick_run):
    out, _ = quick_run
    first_screen = (out / REPORT_FILE).read_text().splitlines()[:40]
    assert "## Summary" in first_screen
    assert any(line.startswith("| tracking error < 0.02 rad |") for line in first_screen)
    assert any(line.startswith("| mujoco | proposed | ok |") for line in first_screen)
    assert any("peak \\|u\\| [N·m]" in line for line in first_screen)
    assert any(line.startswith("The details follow") for line in first_screen)


def test_reproduce_report_lists_every_stopped_run_once(quick_run):
    out, _ = quick_run
    report = (out / REPORT_FILE).read_text()
    stopped = {}
    for path in out.rglob(METRICS_FILE):
        m = json.loads(path.read_text())
        if m["status"] != "ok":
            stopped[path.parent.relative_to(out).as_posix()] = m
    assert stopped, "the printed designs stop"
    lines = report.splitlines()
    start = lines.index("| run | status | where and why | figure |") + 2
    rows = lines[start : lines.index("", start)]
    assert len(rows) == len(stopped)
    for m in stopped.values():
        reason = m["message"].replace("|", "\\|")
        assert any(reason in row and f"| {m['status']} |" in row for row in rows), reason
    assert len(re.findall(r"!\[stopped\]", report)) <= 1, "stopped runs are linked, not inlined"


def test_reproduce_report_has_no_internal_references(quick_run):
    out, _ = quick_run
    texts = [(out / REPORT_FILE).read_text(), *(p.read_text() for p in out.rglob(GALLERY_FILE))]
    for text in texts:
        assert not re.findall(r"issue \d|\(issue|EQUATIONS\.md|STYLE\.md|TODO", text)


def test_reproduce_records_provenance(quick_run):
    out, _ = quick_run
    m = json.loads((out / "table1-tuned/mujoco" / METRICS_FILE).read_text())
    prov = m["provenance"]
    import mujoco

    assert prov["mujoco"] == mujoco.__version__ and prov["numpy"] == np.__version__
    assert prov["slfm_mujoco"] == slfm_mujoco.__version__
    assert prov["command"].startswith("slfm reproduce --out ")
    assert "--quick" in prov["command"] and "seeds" in prov
    assert "| mujoco | " + mujoco.__version__ in (out / REPORT_FILE).read_text()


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
    with pytest.raises(
        SlfmError, match=r"^unknown key simulation.nope; known in \[simulation\]: t_end, "
    ):
        reproduce(tmp_path / "x", overrides={"simulation.nope": 1}, progress=False)
    assert not (Path(tmp_path / "x") / REPORT_FILE).exists()


@pytest.mark.parametrize("cores", [1, 2, 64])
def test_jobs_default_to_one_worker_per_core(monkeypatch, cores):
    import slfm_mujoco.reproduce as rep

    monkeypatch.setattr(rep, "cores", lambda: cores)
    assert rep.default_jobs() == min(cores, len(rep.stages()))  # one stage per worker at most


def _write_stage(out, overrides, name):
    """A stage for the scheduler tests: writes OUT/NAME, returns what it found before."""
    found = sorted(p.name for p in Path(out).iterdir())
    (Path(out) / name).write_text(str(overrides))
    if name == "boom":
        raise RuntimeError("this stage fails")
    return {"found": found}


@pytest.mark.parametrize("jobs", [1, 2])
def test_one_scheduler_for_any_jobs(tmp_path, jobs):
    from slfm_mujoco.reproduce import Stage, run_stages

    todo = [
        Stage("a", "a", _write_stage, ("a",)),
        Stage("b", "b", _write_stage, ("b",), after=("a",)),
        Stage("boom", "boom", _write_stage, ("boom",)),
        Stage("c", "c", _write_stage, ("c",), after=("b", "boom")),
    ]
    lines = []
    results = run_stages(todo, tmp_path, {"k": 1}, jobs, lines.append)
    assert set(results) == {"a", "b", "boom", "c"} and len(lines) == 4
    assert "a" in results["b"]["found"] and {"a", "b", "boom"} <= set(results["c"]["found"])
    assert (
        not results["boom"]["ok"] and results["boom"]["error"] == "RuntimeError: this stage fails"
    )
    assert all(results[n]["ok"] for n in "abc")
    with pytest.raises(SlfmError, match="stages wait on stages that never run: x"):
        run_stages(
            [Stage("x", "x", _write_stage, ("x",), after=("nope",))],
            tmp_path,
            {},
            jobs,
            lines.append,
        )


def test_the_report_embeds_the_offline_studies_and_copies_their_figures(tmp_path, monkeypatch):
    from slfm_mujoco.outputs import report

    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "order_sweep.md").write_text("| q | P |\n|---|---|\n| 0.5 | 1 |\n")
    (docs / "order_sweep.png").write_bytes(b"\x89PNG fake")
    monkeypatch.setattr(report, "STUDIES_DIR", docs)
    out = tmp_path / "out"
    out.mkdir()
    lines = report._studies_section(out)
    text = "\n".join(lines)
    assert "| 0.5 | 1 |" in text and "![order_sweep](studies/order_sweep.png)" in text
    assert (out / "studies" / "order_sweep.png").read_bytes() == b"\x89PNG fake"
    assert "slfm study fair-table2 --budget full" in text and "(not computed" in text


def test_the_committed_order_sweep_is_the_issues_grid_at_full_budget():
    """q from 0.5 to 1 by 0.05 on the rig and the fractional plant, >= 50 trials and 200
    Monte Carlo plants per order (issue 20), as recorded by ``slfm study order-sweep``."""
    import json

    from slfm_mujoco.outputs.report import STUDIES_DIR

    record = json.loads((STUDIES_DIR / "order_sweep.json").read_text())
    assert record["study"] == "order-sweep" and record["budget_name"] == "full"
    grid = [f"q{0.5 + 0.05 * k:.2f}" for k in range(11)]
    budget = record["budget"]
    assert all(budget["trials"][q] >= 50 and budget["samples"][q] >= 200 for q in grid)
    for setting in ("rig", "fractional"):
        rows = record["tables"][setting]
        assert sorted(rows) == grid, setting
        for q in grid:  # every feasible order ran its whole Monte Carlo set
            if rows[q]["feasible_trials"]:
                assert rows[q]["mc"]["samples"] == budget["samples"][q], (setting, q)
            assert rows[q]["equal_gains"]["samples"] == budget["samples"][q], (setting, q)
    searched = {d["name"] for d in record["space"]}  # issue 31: Γ and σ retuned per order
    assert {"Gamma[*]", "sigma[*]", "c[1]", "beta[1]"} <= searched


def test_the_committed_fair_table2_is_the_issues_budget_for_every_controller():
    """200 trials per controller and setting, 1000 held-out plants, the same for proposed,
    DSC, SMC and LQR (issue 20), as recorded by ``slfm study fair-table2``; the rig's
    applied torque never leaves its 5 N·m clamp."""
    import json

    from slfm_mujoco.outputs.report import STUDIES_DIR

    record = json.loads((STUDIES_DIR / "fair_table2.json").read_text())
    assert record["study"] == "fair-table2" and record["budget_name"] == "full"
    budget = record["budget"]
    compared = ("proposed", "dsc", "smc", "lqr")
    assert budget["heldout"] >= 1000 and all(budget["trials"][c] >= 200 for c in compared)
    for setting in ("mujoco", "rig"):
        rows = record["tables"]["settings"][setting]
        assert sorted(rows) == sorted(compared), setting
        for c in compared:
            if not rows[c]["feasible_trials"]:
                continue
            heldout = rows[c]["heldout"]
            assert heldout["samples"] == budget["heldout"], (setting, c)
            if c != "proposed" and rows["proposed"]["feasible_trials"]:
                # the pairs are the plants both finished: between the two bounds of counting
                mine, theirs = heldout["finished"], rows["proposed"]["heldout"]["finished"]
                n = rows[c]["paired_vs_proposed"]["n"]
                assert mine + theirs - budget["heldout"] <= n <= min(mine, theirs), (setting, c)
            if setting == "rig":
                assert rows[c]["nominal"]["peak_applied_torque"] <= 5.0 + 1e-9, c
                assert heldout["peak_applied_torque_max"] <= 5.0 + 1e-9, c


MEASURED = {"wall_time_s", "render_fps", "provenance", "overruns"}
"""Keys of the JSON files that measure or name the run (its times, workers and command line;
MPC's solver times, ``solver_*``, and deadline overruns, which the machine's load sets): the
rest must not depend on ``--jobs``."""


def _without_measured(value):
    if isinstance(value, dict):
        return {
            k: _without_measured(v)
            for k, v in value.items()
            if k not in MEASURED and not k.startswith("solver_")
        }
    if isinstance(value, list):
        return [_without_measured(v) for v in value]
    return value


RUN_LINES = re.compile(
    r"total wall time \*\*[\d.]+ s|rendered at [\d.]+ frames/s"
    r"|(?m:^\| [\w-]+ \| [\d.]+ \| ok \|$)|\(\d+ worker\(s\)\).*|slfm reproduce --out [^|]*"
)
"""What report.md says of the run itself: wall times, rendering speeds, workers, the command."""


def _frames(path):
    reader = imageio.get_reader(path)
    try:
        return [np.asarray(frame, dtype=np.int16) for frame in reader]
    finally:
        reader.close()


RENDER_NOISE = 1e-3
"""Share of a rendered frame's pixels that may differ by more than 8 of 255 levels between
two renderings of one trace: llvmpipe draws a few pixels of the beam differently from run
to run, in one process too (8 pixels of a 480x540 frame; main did so before issue 34), and
H.264 spreads them over the next frames (at most 0.04 % measured)."""


def _same_pictures(a, b):
    """Whether two videos or images show the same frames, to :data:`RENDER_NOISE`."""
    fa, fb = _frames(a), _frames(b)
    return len(fa) == len(fb) and all(
        x.shape == y.shape and (np.abs(x - y).max(axis=-1) > 8).mean() < RENDER_NOISE
        for x, y in zip(fa, fb, strict=True)
    )


@pytest.mark.slow
def test_jobs_1_writes_what_jobs_2_writes(quick_run, tmp_path):
    """The parallel schedule writes the serial one's outputs: the same files, the same bytes.

    Apart from what records the run (:data:`MEASURED`, the report's times) and the rendered
    videos and posters, which show the same frames (:data:`RENDER_NOISE`). Slow (a second
    ``reproduce --quick``, in one process): the default run keeps one.
    """
    parallel, code = quick_run
    serial, serial_code = quick_reproduce(tmp_path / "serial", 1)
    assert code == serial_code == 0

    def files(root):
        return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())

    assert files(serial) == files(parallel)
    stages = json.loads((serial / SUMMARY_FILE).read_text())["stages"]
    rendered = {s[k] for s in stages.values() for k in ("video", "frame") if k in s}
    assert len(rendered) == 2 * (2 + len(COMPARISON_VIDEOS))
    for name in files(serial):
        a, b = (serial / name).read_bytes(), (parallel / name).read_bytes()
        if name in rendered:
            assert _same_pictures(serial / name, parallel / name), name
        elif name.endswith(".json"):
            assert _without_measured(json.loads(a)) == _without_measured(json.loads(b)), name
        elif name not in (REPORT_FILE, "report.html"):
            assert a == b, f"{name} differs between --jobs 1 and --jobs 2"
    # report.md differs in what RUN_LINES match only (report.html renders the same text).
    texts = [RUN_LINES.sub("#", (root / REPORT_FILE).read_text()) for root in (serial, parallel)]
    assert texts[0] == texts[1]
