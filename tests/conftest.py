"""Shared fixtures."""

import pytest
from processes import become_subreaper, command, stray_children, wait_gone

from slfm_mujoco import register_controller
from slfm_mujoco.cli import main
from slfm_mujoco.control import CONTROLLERS

# Orphans of the processes the tests start are re-parented to the session, which can then
# list them at its end (tests/processes.py).
become_subreaper()
LEFT_SECONDS = 30
"""How long the session's children may take to end once the last test is done [s]."""

SHORT = {"simulation.t_end": 0.3}
"""Overrides that make every run of a test a fraction of a second."""


@pytest.fixture
def pd_plugin():
    """The example user controller (tests/example_pd.py) registered as ``pd`` for one test."""
    from example_pd import PdController

    register_controller("pd", PdController)
    yield PdController
    CONTROLLERS.pop("pd", None)


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory):
    """``slfm reproduce --quick`` with SHORT runs, once per session: (OUT, exit code).

    Shared by the report's tests (tests/outputs/test_reproduce.py) and the browser's
    (tests/outputs/test_report_html.py): it is the longest fixture of the default suite (about
    4 min on two shared cores); the browser adds seconds. Two workers, whatever the machine's
    cores: the stages run in parallel, and the slow test of ``--jobs 1`` compares.
    """
    return quick_reproduce(tmp_path_factory.mktemp("reproduce"), 2)


def quick_reproduce(out, jobs):
    """``slfm reproduce --quick`` of SHORT runs into ``out`` on ``jobs`` workers: (out, code)."""
    argv = ["reproduce", "--out", str(out), "--quick", "--quiet", "--jobs", str(jobs)]
    return out, main([*argv, *[f"--set={k}={v}" for k, v in SHORT.items()]])


@pytest.fixture(scope="session", autouse=True)
def no_process_left():
    """The session fails if a process it started (or an orphan of one) outlives it (issue 32)."""
    yield
    left = stray_children()
    if left and wait_gone(left, LEFT_SECONDS) is None:
        survivors = [f"{pid} {command(pid)[:200]}" for pid in stray_children()]
        pytest.fail(f"processes left by the test session: {survivors}")
