"""The run directory as one unit (sim/run_dir.py): old run or new run, never a mix.

Requirements of issue 10 ("What to build", second item) and issue 9 item 3.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.sim.run_dir import MARKER, RunDirectory, check_out, save_run, write_run
from slfm_mujoco.sim.trace import METRICS_FILE, TRACE_FILE, Trace, atomic_path

WAIT_SECONDS = 120
"""Longest wait for an interrupted writer to end: it takes milliseconds, but the machine may
be loaded [s]."""


class _Result:
    """The two things :func:`save_run` reads from a RunResult."""

    def __init__(self, tag: float, n: int = 50) -> None:
        t = np.arange(n) * 1e-3
        self.trace = Trace(
            t=t,
            x=np.full((4, n), tag),
            y_d=np.zeros(n),
            u=np.full(n, tag),
            kc=np.ones((4, n)),
            qpos=np.zeros((2, n)),
            meta={"tag": tag},
        )
        self.metrics = {"tag": tag, "steps": n}


def _run_of(out: Path) -> float:
    """The tag of the run in ``out``; asserts trace and metrics belong to the same run."""
    trace = Trace.load(out)
    metrics = json.loads((out / METRICS_FILE).read_text())
    assert trace.meta["tag"] == metrics["tag"] == trace.u[0], "trace and metrics of two runs"
    assert metrics["steps"] == len(trace)
    return metrics["tag"]


def _leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name.endswith(".part"))


def test_write_then_replace(tmp_path):
    out = tmp_path / "run"
    write_run(out, _Result(1.0))
    assert _run_of(out) == 1.0 and (out / MARKER).is_file()
    (out / "stale.png").write_text("a file of the previous run")
    write_run(out, _Result(2.0))
    assert _run_of(out) == 2.0
    assert not (out / "stale.png").exists(), "the new run must not inherit the old one's files"
    assert _leftovers(tmp_path) == [] and not list(tmp_path.glob(".run.lock"))


def test_failure_inside_leaves_old_run(tmp_path):
    out = tmp_path / "run"
    write_run(out, _Result(1.0))
    with pytest.raises(RuntimeError), RunDirectory(out) as stage:
        save_run(stage, _Result(2.0))
        raise RuntimeError("the run failed after writing")
    assert _run_of(out) == 1.0 and _leftovers(tmp_path) == []


def test_second_writer_refused(tmp_path):
    out = tmp_path / "run"
    with RunDirectory(out):
        with pytest.raises(SlfmError, match="another slfm run is writing"), RunDirectory(out):
            pass
    write_run(out, _Result(3.0))  # the lock is released with the first writer
    assert _run_of(out) == 3.0


@pytest.mark.parametrize("bad", ["", "   "])
def test_empty_out_refused(bad):
    with pytest.raises(SlfmError, match="--out must be a directory path"):
        check_out(bad)


def test_foreign_directory_and_file_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(SlfmError, match="holds something other than a run"):
        check_out(tmp_path)
    with pytest.raises(SlfmError, match="not a directory"):
        check_out(tmp_path / "notes.txt")
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_root_refused():
    with pytest.raises(SlfmError, match="file system root"):
        check_out("/")


def test_atomic_path_target_is_directory(tmp_path):
    (tmp_path / "metrics.json").mkdir()
    with (
        pytest.raises(SlfmError, match="is a directory"),
        atomic_path(tmp_path / "metrics.json") as tmp,
    ):
        Path(tmp).write_text("{}")
    assert _leftovers(tmp_path) == []


def test_atomic_path_write_error_is_one_line(tmp_path):
    with pytest.raises(SlfmError, match="No space left"), atomic_path(tmp_path / "f") as tmp:
        Path(tmp).write_text("x")
        raise OSError(28, "No space left on device")
    assert list(tmp_path.iterdir()) == []


def test_trace_bytes_identical(tmp_path):
    """The same trace saved twice, a second apart, gives the same bytes (no time stamps)."""
    tr = _Result(1.5).trace
    tr.save(tmp_path / "a")
    time.sleep(1.1)
    tr.save(tmp_path / "b")
    assert (tmp_path / "a" / TRACE_FILE).read_bytes() == (tmp_path / "b" / TRACE_FILE).read_bytes()
    np.testing.assert_array_equal(Trace.load(tmp_path / "b").x, tr.x)


_WRITER = textwrap.dedent("""
    import signal, sys
    sys.path.insert(0, {tests!r})
    from test_run_dir import _Result
    from slfm_mujoco.errors import SlfmError, Terminated, handle_signals
    from slfm_mujoco.sim.run_dir import write_run
    handle_signals()  # as slfm's main() does
    tag = float(sys.argv[1])
    print("ready", flush=True)
    try:
        while True:
            try:
                # Full format: a run long enough to write that the checker's two reads
                # (trace, then metrics, by path) fall between two of its commits.
                write_run(sys.argv[2], _Result(tag, n=200_000), full_trace=True)
            except SlfmError:  # refused: the other writer holds the lock
                pass
    except (KeyboardInterrupt, Terminated):
        sys.exit(3)
""")


def _interrupted_writers(tmp_path: Path, rounds: int, seed: int) -> None:
    """Two writers into one ``out``, killed with SIGINT or SIGTERM at random moments."""
    rng = np.random.default_rng(seed)
    out = tmp_path / "run"
    write_run(out, _Result(0.0))
    code = _WRITER.format(tests=str(Path(__file__).parent))
    for k in range(rounds):
        tag = float(k % 2 + 1)
        proc = subprocess.Popen(
            [sys.executable, "-c", code, str(tag), str(out)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        assert proc.stdout.readline() == "ready\n"
        time.sleep(float(rng.uniform(0.0, 0.6)))
        proc.send_signal(signal.SIGINT if k % 2 else signal.SIGTERM)
        _, err = proc.communicate(timeout=WAIT_SECONDS)
        assert proc.returncode == 3 and err == "", err
        assert _run_of(out) in (0.0, 1.0, 2.0)
        assert _leftovers(tmp_path) == [], f"round {k}: staging left behind"


def test_interrupted_writer_leaves_one_run(tmp_path):
    _interrupted_writers(tmp_path, rounds=4, seed=0)


@pytest.mark.slow
def test_interrupted_writer_leaves_one_run_20_times(tmp_path):
    _interrupted_writers(tmp_path, rounds=20, seed=1)


def test_concurrent_writer_refused_then_one_run(tmp_path):
    out = tmp_path / "run"
    code = _WRITER.format(tests=str(Path(__file__).parent))
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "1.0", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout.readline() == "ready\n"
        refused = 0
        for _ in range(20):
            time.sleep(0.05)
            try:
                write_run(out, _Result(2.0))
            except SlfmError as exc:
                assert "another slfm run is writing" in str(exc)
                refused += 1
            if out.exists():
                assert _run_of(out) in (1.0, 2.0)
        assert refused > 0
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=WAIT_SECONDS)
    assert _run_of(out) in (1.0, 2.0) and _leftovers(tmp_path) == []
    assert os.listdir(tmp_path) == ["run"]


def test_two_simulate_runs_byte_identical(tmp_path):
    """Wall time lives in metrics.json, so the same run gives the same trace.npz bytes."""
    from slfm_mujoco.cli import main

    for name in ("a", "b"):
        assert (
            main(
                [
                    "simulate",
                    "--plant",
                    "integer",
                    "--quiet",
                    "--set",
                    "simulation.t_end=0.05",
                    "--out",
                    str(tmp_path / name),
                ]
            )
            == 0
        )
    a, b = (tmp_path / n / TRACE_FILE for n in ("a", "b"))
    assert a.read_bytes() == b.read_bytes()
    assert "wall_time_s" not in Trace.load(tmp_path / "a").meta
    assert json.loads((tmp_path / "a" / METRICS_FILE).read_text())["wall_time_s"] > 0


def test_metrics_of_empty_run_are_json():
    """A run stopped before its first sample is still a result that JSON can hold."""
    from slfm_mujoco.sim.metrics import compute_metrics

    empty = Trace(
        t=np.zeros(0),
        x=np.zeros((4, 0)),
        y_d=np.zeros(0),
        u=np.zeros(0),
        kc=np.ones((4, 0)),
        qpos=np.zeros((2, 0)),
        meta={"status": "diverged"},
    )
    m = compute_metrics(empty)
    json.dumps(m, allow_nan=False)
    assert m["constraint_ratio"] is None and m["constraints_satisfied"] is False


@pytest.mark.slow
def test_simulate_interrupted_20_times_leaves_one_complete_run(tmp_path):
    """Issue 10 acceptance: two ``slfm simulate`` runs into one --out, the second interrupted
    (SIGINT or SIGTERM) at a random moment, 20 times: the directory always holds one whole
    run, either the first (t_end 0.2 s) or the second (t_end 0.3 s)."""
    from processes import handles_sigterm  # (not at the top: the writer imports this module)

    rng = np.random.default_rng(10)
    out = tmp_path / "run"
    base = [
        sys.executable,
        "-c",
        "import sys; from slfm_mujoco.cli import entry; sys.argv[0] = 'slfm'; sys.exit(entry())",
        "simulate",
        "--plant",
        "integer",
        "--quiet",
        "--out",
        str(out),
    ]
    first = subprocess.run(
        [*base, "--set", "simulation.t_end=0.2"], capture_output=True, text=True, timeout=120
    )
    assert first.returncode == 0, first.stderr
    codes = []
    for k in range(20):
        proc = subprocess.Popen(
            [*base, "--set", "simulation.t_end=0.3"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        # Once main() handles signals: the interpreter's own start (before slfm is imported)
        # is the one moment where Python itself prints a KeyboardInterrupt traceback.
        deadline = time.monotonic() + WAIT_SECONDS
        while not handles_sigterm(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.002)
        time.sleep(float(rng.uniform(0.0, 3.7)))
        proc.send_signal(signal.SIGINT if k % 2 else signal.SIGTERM)
        _, err = proc.communicate(timeout=WAIT_SECONDS)
        codes.append(proc.returncode)
        assert proc.returncode in (0, 130, 143), err
        assert "Traceback" not in err and err.count("\n") <= 1, err
        trace = Trace.load(out)
        metrics = json.loads((out / METRICS_FILE).read_text())
        assert metrics["steps"] == len(trace) and metrics["t_end"] == pytest.approx(trace.t[-1])
        assert len(trace) in (400, 600)  # 0.2 s or 0.3 s at T_c = 0.5 ms
        assert _leftovers(tmp_path) == []
    print("exit codes of the 20 interrupted runs:", {c: codes.count(c) for c in sorted(set(codes))})
    assert {130, 143} & set(codes), f"no run was interrupted: {codes}"
