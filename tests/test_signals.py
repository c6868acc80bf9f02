"""Ctrl-C always stops slfm (issue 32): bursts of signals at random moments, workers that die
with their parent.

A round starts a command, waits (on /proc, not on a clock) until its signal handler is up
(half the rounds: until it takes the lock of ``--out``, so that the moments do not all fall
in the imports of a loaded machine), then at a random moment within the command's span
sends a burst of 1-3 signals (SIGINT, SIGTERM, mixed; 0-10 ms apart) to the process or to
its process group (as a terminal's Ctrl-C does). Every process of the command must be gone
:data:`GONE_SECONDS` after the last signal, its exit 130 or 143 (0 if it had finished), no
traceback, and its ``--out`` absent, the previous run, the complete new one, or (resumable
jobs) a study that the same command resumes: each command's rounds rerun the same command
on the same ``--out``, and a study that completes must equal the uninterrupted one. A
staging directory or lock may be left beside ``--out`` only by a process stopped at once by
a second signal, and the next round removes it. ``python tests/test_signals.py 1000``
prints the figures per command (any other number: the default 50 rounds; then command
names: those only).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from processes import alive, descendants, handles_sigterm, wait_gone

CLI = "import sys; from slfm_mujoco.cli import entry; sys.argv[0] = 'slfm'; sys.exit(entry())"
GONE_SECONDS = 5.0
"""Every process of a command ends this long after its last signal [s] (issue 32)."""
START_SECONDS = 120.0
"""A command's handler is up within this long of its start, on a loaded machine [s]."""
HANG_SECONDS = 120.0
"""A round that runs this long past its last signal is reported as hung [s]."""

MC = [
    "montecarlo",
    "--plant",
    "integer",
    "--samples",
    "8",
    "--block",
    "1",
    "--seed",
    "5",
    "--set",
    "simulation.t_end=0.05",
    "--vary",
    "plant.k_s=normal(1,0.1)",
    "--workers",
    "2",
    "--quiet",
]
TUNE = [
    "tune",
    "--controller",
    "smc",
    "--scenario",
    "table1-tuned",
    "--plant",
    "integer",
    "--trials",
    "4",
    "--seed",
    "4",
    "--set",
    "simulation.t_end=0.05",
    "--quiet",
]


# -- what --out may hold after a round ----------------------------------------------------------


def _simulate_state(out: Path, straight: Path | None) -> str:
    from slfm_mujoco.sim.trace import METRICS_FILE, Trace

    trace = Trace.load(out)
    metrics = json.loads((out / METRICS_FILE).read_text())
    assert metrics["steps"] == len(trace), "trace and metrics of two runs"
    return {400: "previous", 600: "new"}[len(trace)]


def _writer_state(out: Path, straight: Path | None) -> str:
    from slfm_mujoco.sim.trace import METRICS_FILE, Trace

    trace = Trace.load(out)
    metrics = json.loads((out / METRICS_FILE).read_text())
    assert trace.meta["tag"] == metrics["tag"] == trace.u[0], "trace and metrics of two runs"
    return "previous" if metrics["tag"] == 0.0 else "new"


def _montecarlo_state(out: Path, straight: Path | None) -> str:
    if not (out / "summary.json").exists():  # written last: until then the blocks are kept
        assert (out / "study.json").is_file(), "a study directory without its study.json"
        return "resumable"
    if straight is None:
        return "new?"
    for name in ("samples.csv", "summary.json"):
        assert (out / name).read_bytes() == (straight / name).read_bytes(), f"{name} differs"
    return "new"


def _tune_state(out: Path, straight: Path | None) -> str:
    if not (out / "search.json").exists():
        assert (out / "tune.db").is_file(), "a tuning directory without its tune.db"
        return "resumable"
    if straight is None:
        return "new?"
    assert _search(out) == _search(straight), "the resumed tuning differs from a straight one"
    return "new"


def _search(out: Path) -> dict:
    report = json.loads((out / "search.json").read_text())
    report.pop("optuna")
    return {k: v for k, v in report.items() if "time" not in k}


def _study_state(out: Path, straight: Path | None) -> str:
    record = json.loads((out / "study.json").read_text())
    if "tables" not in record:
        return "resumable"
    if straight is None:
        return "new?"
    tables = json.loads((straight / "study.json").read_text())["tables"]
    assert json.dumps(record["tables"], sort_keys=True) == json.dumps(tables, sort_keys=True)
    return "new"


def _identify_state(out: Path, straight: Path | None) -> str:
    for name in ("identified.json", "scenario.toml", "fit.png"):
        assert (out / name).is_file(), f"{name} missing"
    if straight is None:
        return "new?"
    assert (out / "scenario.toml").read_text() == (straight / "scenario.toml").read_text()
    return "new"


def _reproduce_state(out: Path, straight: Path | None) -> str:
    raise AssertionError("a reproduce --out appeared, yet no round lets it finish")


# -- the commands ---------------------------------------------------------------------------


@dataclass
class Command:
    """A command of the stress test: ``argv`` (``--out`` is added), where signals land."""

    name: str
    argv: list[str]
    span: float
    """Signals land at a uniform moment in [0, span] after the handler is up or the lock
    taken [s]."""
    state: Callable[[Path, Path | None], str]
    """What ``--out`` holds (previous, new, resumable; ``new?``: finished, and no run straight
    to compare with yet), given that run straight; asserts it is whole."""
    previous: list[str] | None = None
    """A command whose run is the previous content of ``--out``; None: ``--out`` absent."""
    resumable: bool = False
    """The same command continues an interrupted run; a finished one starts afresh."""
    files: dict[str, str] = field(default_factory=dict)


def _writer_code() -> str:
    return textwrap.dedent(f"""
        import sys
        import numpy as np
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from slfm_mujoco.errors import SlfmError, Terminated, handle_signals
        from slfm_mujoco.sim.run_dir import write_run
        from slfm_mujoco.sim.trace import Trace
        handle_signals()  # as slfm's main() does

        class Result:
            def __init__(self, tag, n=200_000):
                self.trace = Trace(t=np.arange(n) * 1e-3, x=np.full((4, n), tag),
                    y_d=np.zeros(n), u=np.full(n, tag), kc=np.ones((4, n)),
                    qpos=np.zeros((2, n)), meta={{"tag": tag}})
                self.metrics = {{"tag": tag, "steps": n}}

        if sys.argv[1] == "once":
            write_run(sys.argv[2], Result(0.0, n=10))
            sys.exit(0)
        try:
            k = 0
            while True:
                k += 1
                write_run(sys.argv[2], Result(float(k % 2 + 1)))
        except KeyboardInterrupt:
            sys.exit(130)
        except Terminated:
            sys.exit(143)
    """)


def commands(recording: str) -> dict[str, Command]:
    """The commands of the stress test, by name; ``recording`` is identify's CSV text."""
    short = ["--plant", "integer", "--quiet", "--set"]
    return {
        "write_run": Command(
            "write_run", ["-c-writer", "loop"], 1.5, _writer_state, previous=["-c-writer", "once"]
        ),
        "simulate": Command(
            "simulate",
            ["simulate", *short, "simulation.t_end=0.3"],
            2.5,
            _simulate_state,
            previous=["simulate", *short, "simulation.t_end=0.2"],
        ),
        "montecarlo": Command("montecarlo", MC, 8.0, _montecarlo_state, resumable=True),
        "tune": Command("tune", TUNE, 4.0, _tune_state, resumable=True),
        "study": Command(
            "study",
            ["study", "order-sweep", "--budget", "quick", "--workers", "1", "--quiet"],
            8.0,
            _study_state,
            resumable=True,
        ),
        "identify": Command(
            "identify",
            ["identify", "rec.csv", "--fit", "plant.k_s"],
            3.0,
            _identify_state,
            files={"rec.csv": recording},
        ),
        "reproduce": Command(
            "reproduce",
            ["reproduce", "--quick", "--quiet", "--jobs", "2", "--set", "simulation.t_end=0.3"],
            15.0,
            _reproduce_state,
        ),
    }


def _argv(cmd: list[str], out: Path) -> list[str]:
    if cmd[0] == "-c-writer":
        return [sys.executable, "-c", _writer_code(), cmd[1], str(out)]
    return [sys.executable, "-c", CLI, *cmd, "--out", str(out)]


# -- one round ----------------------------------------------------------------------------------


@dataclass
class Round:
    """What one round did."""

    code: int | None
    state: str
    """absent, previous, new, resumable, or ``broken: why``."""
    gone_s: float | None
    """Seconds from the last signal until every process of the command ended (the parent
    first, then the others); None: one lived past :data:`GONE_SECONDS`."""
    stderr: str
    signals: list[str]
    leftovers: list[str]
    """Staging directories and locks beside ``--out`` that this round left."""


def _leftovers(parent: Path, out: Path) -> list[str]:
    return sorted(
        p.name for p in parent.iterdir() if p.name.startswith(f".{out.name}.") or ".part" in p.name
    )


def one_round(cmd: Command, root: Path, rng: np.random.Generator, straight: Path) -> Round:
    """Start ``cmd`` in ``root`` (``root/out``), interrupt it with a random burst, judge it."""
    out = root / "out"
    before = _leftovers(root, out)  # a stale lock or staging directory: this round's to remove
    proc = subprocess.Popen(
        _argv(cmd.argv, out),
        cwd=root,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    signals: list[str] = []
    try:
        deadline = time.monotonic() + START_SECONDS
        while not handles_sigterm(proc.pid) and proc.poll() is None:
            assert time.monotonic() < deadline, f"{cmd.name}: no handler after {START_SECONDS} s"
            time.sleep(0.002)
        if rng.random() < 0.5:  # half the rounds from the moment it writes (takes the lock)
            lock = root / f".{out.name}.lock"
            while not lock.exists() and proc.poll() is None:
                assert time.monotonic() < deadline, f"{cmd.name}: no lock in {START_SECONDS} s"
                time.sleep(0.002)
        time.sleep(float(rng.uniform(0.0, cmd.span)))
        tree = [proc.pid, *descendants(proc.pid)]
        for k in range(int(rng.integers(1, 4))):
            if k:
                time.sleep(float(rng.uniform(0.0, 0.010)))
            sig = signal.SIGINT if rng.random() < 0.5 else signal.SIGTERM
            group = rng.random() < 0.5
            try:
                if group:
                    os.killpg(proc.pid, sig)
                else:
                    proc.send_signal(sig)
            except ProcessLookupError:
                pass
            signals.append(f"{signal.Signals(sig).name}{'(group)' if group else ''}")
        last = time.monotonic()
        tree += descendants(proc.pid)
        try:
            _, err = proc.communicate(timeout=HANG_SECONDS)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
            return Round(None, "broken: hung", None, err, signals, [])
        gone = wait_gone(tree, max(0.0, GONE_SECONDS - (time.monotonic() - last)), tuple(tree[1:]))
        gone_s = None if gone is None else time.monotonic() - last
        if gone is None:  # report, then clean up for the next round
            for pid in tree:
                if alive(pid):
                    os.kill(pid, signal.SIGKILL)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    state = _state(cmd, out, straight if straight.exists() else None)
    left = [name for name in _leftovers(root, out) if name not in before]
    return Round(proc.returncode, state, gone_s, err, signals, left)


def _state(cmd: Command, out: Path, straight: Path | None) -> str:
    """What ``out`` holds; ``new?`` where it is finished and ``straight`` is not made yet."""
    if not out.exists():
        return "absent"
    if any(p.name.endswith(".part") for p in out.rglob("*")):
        return "broken: a .part file inside --out"
    try:
        return cmd.state(out, straight)
    except (AssertionError, OSError, ValueError, KeyError) as exc:
        return f"broken: {type(exc).__name__}: {exc}"


def judge(cmd: Command, r: Round) -> str:
    """Empty if the round was as issue 32 asks, else why not."""
    if r.gone_s is None or r.gone_s > GONE_SECONDS:
        return f"a process alive {GONE_SECONDS:g} s after the last signal ({r.gone_s} s)"
    if "Traceback" in r.stderr or "internal error" in r.stderr:
        return "traceback"
    if r.code not in (0, 130, 143):
        return f"exit {r.code}"
    if r.state.startswith("broken"):
        return r.state
    if r.code == 0 and r.state != "new":
        return f"exit 0 with --out {r.state}"
    if r.leftovers and "stopped at once" not in r.stderr:
        return f"left beside --out: {r.leftovers}"
    return ""


@dataclass
class Figures:
    """The counts of one command's rounds."""

    rounds: int = 0
    alive: int = 0
    tracebacks: int = 0
    broken: int = 0
    failures: list[str] = field(default_factory=list)
    codes: dict[int | None, int] = field(default_factory=dict)
    states: dict[str, int] = field(default_factory=dict)
    slowest_s: float = 0.0

    def line(self, name: str) -> str:
        """The figures of the closing note."""
        return (
            f"{name}: {self.rounds} rounds, {self.alive} alive after {GONE_SECONDS:g} s, "
            f"{self.tracebacks} tracebacks, {self.broken} half-written, exits {self.codes}, "
            f"--out {self.states}, slowest end {self.slowest_s:.2f} s after the last signal, "
            f"{len(self.failures)} failed rounds"
        )


def stress(cmd: Command, rounds: int, root: Path, seed: int) -> Figures:
    """``rounds`` rounds of ``cmd`` in ``root``; the figures."""
    rng = np.random.default_rng(seed)
    for rel, content in cmd.files.items():
        (root / rel).write_text(content)
    straight = root / "straight"
    figures = Figures()
    for k in range(rounds):
        out = root / "out"
        if cmd.previous is not None and (k == 0 or not out.exists()):
            first = subprocess.run(
                _argv(cmd.previous, out), cwd=root, capture_output=True, text=True
            )
            assert first.returncode == 0, first.stderr
        r = one_round(cmd, root, rng, straight)
        if r.state == "new?":  # a finished run: judged against one run straight (made once)
            if not straight.exists():
                done = subprocess.run(
                    _argv(cmd.argv, straight), cwd=root, capture_output=True, text=True
                )
                assert done.returncode == 0, done.stderr
            r.state = _state(cmd, out, straight)
        if cmd.resumable and r.state == "new":
            shutil.rmtree(out)  # the study finished and equals the straight one: afresh
        figures.rounds += 1
        figures.alive += r.gone_s is None or r.gone_s > GONE_SECONDS
        figures.tracebacks += "Traceback" in r.stderr or "internal error" in r.stderr
        figures.broken += r.state.startswith("broken")
        figures.codes[r.code] = figures.codes.get(r.code, 0) + 1
        figures.states[r.state] = figures.states.get(r.state, 0) + 1
        figures.slowest_s = max(figures.slowest_s, r.gone_s or 0.0)
        why = judge(cmd, r)
        if why:
            figures.failures.append(f"round {k} {r.signals}: {why}; stderr {r.stderr[-400:]!r}")
    return figures


def _recording() -> str:
    from test_hostile import good_recording

    return good_recording(200)


DEFAULT_ROUNDS = {
    "write_run": 44,
    "simulate": 1,
    "montecarlo": 1,
    "tune": 1,
    "identify": 1,
    "study": 1,
    "reproduce": 1,
}
"""The default run: 50 rounds over every command, all but one per command the cheap writer's."""
SLOW_ROUNDS = {
    "write_run": 400,
    "simulate": 250,
    "montecarlo": 120,
    "tune": 100,
    "identify": 80,
    "study": 30,
    "reproduce": 20,
}
"""The slow run: 1000 rounds; fewer of the commands whose rounds take longest."""


def _run(rounds: dict[str, int], tmp_path: Path, seed: int) -> dict[str, Figures]:
    found = {}
    for k, (name, cmd) in enumerate(commands(_recording()).items()):
        if name not in rounds:
            continue
        root = tmp_path / name
        root.mkdir()
        found[name] = stress(cmd, rounds[name], root, seed + k)
        print(found[name].line(name), flush=True)
    return found


def _check(found: dict[str, Figures]) -> None:
    failures = [f"{name} {f}" for name, fig in found.items() for f in fig.failures]
    assert not failures, (
        "\n".join(fig.line(n) for n, fig in found.items()) + "\n" + "\n".join(failures)
    )


def test_50_signal_bursts_stop_every_command_whole(tmp_path):
    _check(_run(DEFAULT_ROUNDS, tmp_path, seed=32))


@pytest.mark.slow
def test_1000_signal_bursts_stop_every_command_whole(tmp_path):
    _check(_run(SLOW_ROUNDS, tmp_path, seed=1032))


# -- workers die with their parent -----------------------------------------------------------


def test_montecarlo_workers_die_with_a_sigkilled_parent(tmp_path):
    """``slfm montecarlo --workers 2`` SIGKILLed: no process of it alive 5 s later."""
    out = tmp_path / "mc"
    proc = subprocess.Popen(
        [sys.executable, "-c", CLI, *MC, "--samples", "400", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + START_SECONDS
    try:
        # the workers and the resource tracker are up, and blocks are being written
        while len(descendants(proc.pid)) < 3 or not list((out / "blocks").glob("*.csv")):
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, f"no block written in {START_SECONDS} s"
            time.sleep(0.01)
        tree = descendants(proc.pid)
        proc.kill()
        proc.wait()
        gone = wait_gone(tree, GONE_SECONDS, tuple(tree))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    print(f"{len(tree)} processes of the killed study gone {gone} s after the SIGKILL")
    assert gone is not None, [p for p in tree if alive(p)]
    # every writer of the pipe is gone: what the workers printed while their parent died
    assert "Traceback" not in proc.stderr.read()


def _pipe_disposition() -> tuple[bool, bool, bool]:
    """In a worker: SIGINT ignored, SIGTERM and SIGPIPE at their defaults."""
    return (
        signal.getsignal(signal.SIGINT) is signal.SIG_IGN,
        signal.getsignal(signal.SIGTERM) is signal.SIG_DFL,
        signal.getsignal(signal.SIGPIPE) is signal.SIG_DFL,
    )


def test_a_worker_leaves_signals_to_its_parent_and_dies_on_a_broken_pipe():
    """A pool worker ignores SIGINT; SIGTERM and SIGPIPE end it silently (no traceback)."""
    from slfm_mujoco.workers import process_pool

    with process_pool(1) as pool:
        assert pool.submit(_pipe_disposition).result(timeout=START_SECONDS) == (True, True, True)


if __name__ == "__main__":
    import tempfile

    from processes import become_subreaper

    become_subreaper()
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    rounds = SLOW_ROUNDS if n == 1000 else DEFAULT_ROUNDS
    if len(sys.argv) > 2:  # those commands only, e.g. `1000 montecarlo tune`
        rounds = {name: rounds[name] for name in sys.argv[2:]}
    with tempfile.TemporaryDirectory() as tmp:
        found = _run(rounds, Path(tmp), seed=1032 if n == 1000 else 32)
    for name, fig in found.items():
        for failure in fig.failures:
            print(name, failure)
    sys.exit(0 if not any(f.failures for f in found.values()) else 1)


UNRAISABLE = textwrap.dedent("""
    import os, signal, sys, weakref
    from slfm_mujoco.errors import handle_signals
    handle_signals()

    class A:
        pass

    def callback(ref):  # Python ignores what a weakref callback raises
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(10_000):  # the handler runs here, inside the callback
            pass

    a = A()
    r = weakref.ref(a, callback)
    try:
        del a
        for _ in range(1_000_000):
            pass
        print("not interrupted")
    except KeyboardInterrupt:
        print("interrupted")
""")


def test_an_interrupt_raised_inside_an_ignored_callback_still_stops_the_command():
    """A Ctrl-C that lands in a weakref callback (exceptions ignored) is raised in the command.

    Seen in the 1000-round stress test: `slfm study` went on 6.6 s after a SIGINT whose
    KeyboardInterrupt a garbage-collected weakref callback had swallowed.
    """
    done = subprocess.run(
        [sys.executable, "-c", UNRAISABLE], capture_output=True, text=True, timeout=START_SECONDS
    )
    assert done.stdout.strip() == "interrupted", done.stdout + done.stderr
    assert "Exception ignored" not in done.stderr and "Traceback" not in done.stderr


MASKED = textwrap.dedent("""
    import os, signal, sys
    from slfm_mujoco.cli import main, simulate

    class Broken:  # a library object whose destructor fails on the state left behind
        def __del__(self):
            raise AttributeError("no attribute '_as_parameter_'")

    def run(args):  # a library that turns the interrupt into its own error (numba compiling)
        try:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(100_000):
                pass
        except KeyboardInterrupt:
            Broken()  # collected at once: its __del__ raises, Python ignores it
            raise RuntimeError("no compiled object yet") from None
        return 0

    simulate.run = run
    sys.exit(main(["simulate"]))
""")


def test_an_error_that_masks_an_interrupt_is_reported_as_the_interrupt():
    """Seen in the stress test on a cold numba cache: `internal error: RuntimeError: no
    compiled object yet` after a Ctrl-C during compilation (and llvmlite's ``__del__``
    failing); it is the interrupt, exit 130, one line."""
    done = subprocess.run(
        [sys.executable, "-c", MASKED], capture_output=True, text=True, timeout=START_SECONDS
    )
    assert done.returncode == 130, done.stderr
    assert done.stderr.strip() == "slfm simulate: interrupted", done.stderr
