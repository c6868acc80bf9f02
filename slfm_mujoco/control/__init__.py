"""Controllers behind one interface, and the registry that feeds the CLI and the tests."""

from slfm_mujoco.control.base import Controller
from slfm_mujoco.control.dsc import DscController
from slfm_mujoco.control.lqr import LqrController
from slfm_mujoco.control.proposed import ProposedController
from slfm_mujoco.control.replay import ReplayController
from slfm_mujoco.control.smc import SmcController

CONTROLLERS: dict[str, type[Controller]] = {
    "proposed": ProposedController,
    "dsc": DscController,
    "smc": SmcController,
    "lqr": LqrController,
}
"""Controller classes by name (``--controller``); :class:`ReplayController` (open loop) is
not one of them, it needs a torque signal."""

__all__ = ["CONTROLLERS", "Controller", "DscController", "LqrController", "ProposedController",
           "ReplayController", "SmcController"]
