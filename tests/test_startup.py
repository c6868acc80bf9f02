"""Commands that start fast (issue 34 item 5): input is checked before the engine loads.

Help and every one-line error of bad input answer without importing numba, MuJoCo, the
slow parts of scipy or matplotlib (their wall times are in ``scripts/bench_commands.py``,
not here); the kernels wait for numba until the engine or a first call needs them
(``slfm_mujoco/jit.py``).
"""

from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = (
    "numba",
    "llvmlite",
    "mujoco",
    "scipy.signal",
    "scipy.optimize",
    "scipy.linalg",
    "scipy.sparse",
    "osqp",
    "matplotlib",
)
"""Modules a bad input must not wait for."""

PROBE = f"""
import sys
from slfm_mujoco.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as exc:
    code = exc.code
print("RESULT", code, *[m for m in {HEAVY!r} if m in sys.modules])
"""


def _probe(*argv: str) -> tuple[int, list[str]]:
    done = subprocess.run(
        [sys.executable, "-c", PROBE, *argv], capture_output=True, text=True, timeout=300
    )
    line = next(x for x in done.stdout.splitlines() if x.startswith("RESULT"))
    _, code, *loaded = line.split()
    return int(code), loaded


@pytest.mark.parametrize(
    ("argv", "code"),
    [
        (["--help"], 0),
        (["simulate", "--help"], 0),
        (["scenarios"], 0),
        (["scenario", "show", "table1-tuned"], 0),
        (["simulate", "--scenario", "nope"], 2),
        (["simulate", "--set", "plant.k_s=-1"], 2),
        (["simulate", "--set", "proposed.c=[1,2]"], 2),
        (["simulate", "--plant", "nope"], 2),
        (["simulate", "--controller", "nope"], 2),
        (["simulate", "--settle", "abc"], 2),
        (["compare", "--scenario", "nope"], 2),
        (["compare", "--controller", "nope"], 2),
        (["study", "nope"], 2),
        (["study", "robustness", "--budget", "huge"], 2),
        (["study", "margins", "--workers", "0"], 2),
        (["plot", "no/such/run"], 2),
        (["reproduce", "--jobs", "0"], 2),
        (["montecarlo", "--samples", "0"], 2),
    ],
)
def test_help_and_bad_input_load_no_engine(argv, code):
    assert _probe(*argv) == (code, [])


KERNELS = """
import sys
from slfm_mujoco import jit
from slfm_mujoco.control import kernel
from slfm_mujoco.plant import sensors
assert "numba" not in sys.modules and isinstance(sensors.quantize_value, jit.Kernel)
print(sensors.quantize_value(0.26, 0.1))  # a first call from Python loads numba
assert "numba" in sys.modules
assert not isinstance(sensors.quantize_value, jit.Kernel)  # the dispatcher in its place
assert not isinstance(kernel.nan_guard, jit.Kernel)
from slfm_mujoco.control import proposed  # imported after: a dispatcher at once
assert not isinstance(proposed.evaluate_kernel, jit.Kernel)
"""


def test_kernels_wait_for_numba_and_become_dispatchers():
    done = subprocess.run(
        [sys.executable, "-c", KERNELS], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert float(done.stdout) == pytest.approx(0.3)


def test_a_fractional_run_whose_tables_are_on_disk_loads_no_scipy_special(tmp_path):
    """The SOE kernels and the D^q y_d table are kept on disk (issue 34): a second process
    builds neither (no scipy.special, scipy.optimize), and its results are the first's."""
    import os

    env = {**os.environ, "SLFM_CACHE_DIR": str(tmp_path / "cache")}
    probe = PROBE.replace(f"{HEAVY!r}", "('scipy.special', 'scipy.optimize')")
    out = {}
    for run in ("first", "second"):
        out[run] = tmp_path / run
        argv = ["simulate", "--scenario", "table1-fo", "--plant", "fractional"]
        argv += ["--set", "simulation.t_end=0.2", "--out", str(out[run])]
        done = subprocess.run(
            [sys.executable, "-c", probe, *argv],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
        )
        line = next(x for x in done.stdout.splitlines() if x.startswith("RESULT"))
        _, code, *loaded = line.split()
        assert int(code) == 0
        assert (loaded != []) == (run == "first"), (run, loaded)
    first, second = (_metrics(out[run]) for run in ("first", "second"))
    assert first == second and first["status"] == "ok"


def _metrics(folder) -> dict:
    """metrics.json less what describes the run rather than its result."""
    import json

    m = json.loads((folder / "metrics.json").read_text())
    return {k: v for k, v in m.items() if k not in ("wall_time_s", "provenance")}


def test_each_studys_budget_names_are_its_modules():
    """``slfm study`` refuses a budget before the study loads: its names must be the module's."""
    from slfm_mujoco.cli.study import STUDIES

    for name, entry in STUDIES.items():
        assert tuple(entry.load().budgets) == entry.budgets, name
