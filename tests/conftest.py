"""Shared fixtures."""

import pytest

from slfm_mujoco import register_controller
from slfm_mujoco.control import CONTROLLERS


@pytest.fixture
def pd_plugin():
    """The example user controller (tests/example_pd.py) registered as ``pd`` for one test."""
    from example_pd import PdController

    register_controller("pd", PdController)
    yield PdController
    CONTROLLERS.pop("pd", None)
