"""slfm-mujoco: simulation and fractional-order adaptive control of a flexible link."""

from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.fractional.caputo import CaputoStepper, caputo_solve
from slfm_mujoco.plant.params import PlantParams

__all__ = ["CaputoStepper", "ParameterError", "PlantParams", "SlfmError", "caputo_solve"]
__version__ = "0.1.0"
