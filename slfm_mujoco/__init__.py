"""slfm-mujoco: simulation and fractional-order adaptive control of a flexible link.

The names below load on first use, so that ``slfm`` starts by importing little more than
argparse: its ``main`` handles SIGINT and SIGTERM from its first line, and an interrupt
while the simulator loads is one line, not a traceback from inside scipy.
"""

import importlib

from slfm_mujoco.errors import ParameterError, SlfmError

_LAZY = {"CaputoStepper": "slfm_mujoco.fractional.caputo",
         "caputo_solve": "slfm_mujoco.fractional.caputo",
         "PlantParams": "slfm_mujoco.plant.params"}

__all__ = ["CaputoStepper", "ParameterError", "PlantParams", "SlfmError", "caputo_solve"]
__version__ = "0.1.0"


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'slfm_mujoco' has no attribute {name!r}")
