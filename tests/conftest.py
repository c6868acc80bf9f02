"""Shared fixtures."""

import pytest

from slfm_mujoco import register_controller
from slfm_mujoco.cli import main
from slfm_mujoco.control import CONTROLLERS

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
    4 min on two shared cores); the browser adds seconds.
    """
    out = tmp_path_factory.mktemp("reproduce")
    code = main(
        [
            "reproduce",
            "--out",
            str(out),
            "--quick",
            "--quiet",
            *[f"--set={k}={v}" for k, v in SHORT.items()],
        ]
    )
    return out, code
