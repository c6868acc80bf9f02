"""slfm-mujoco: simulation and fractional-order adaptive control of a flexible link.

The public API (everything else is reachable from the subpackages)::

    from slfm_mujoco import simulate, load_scenario, Controller, register_controller

    scenario = load_scenario("table1-tuned", {"plant.k_s": 5.0})
    result = simulate(scenario, plant="mujoco", controller="proposed")
    print(result.metrics["rmse"], result.metrics["status"])

Every name but the errors is imported on first use, so ``import slfm_mujoco.fractional``
stays free of MuJoCo, and ``slfm`` starts by importing little more than argparse: its
``main`` handles SIGINT and SIGTERM from its first line, so an interrupt while the
simulator loads is one line, not a traceback from inside scipy.
"""

from __future__ import annotations

import importlib
from typing import Any

from slfm_mujoco.errors import ParameterError, SlfmError

__version__ = "0.1.0"

_LAZY = {
    "CaputoStepper": "slfm_mujoco.fractional.caputo",
    "caputo_solve": "slfm_mujoco.fractional.caputo",
    "PlantParams": "slfm_mujoco.plant.params",
    "simulate": "slfm_mujoco.sim.closed_loop",
    "RunResult": "slfm_mujoco.sim.closed_loop",
    "compare": "slfm_mujoco.sim.compare",
    "load_scenario": "slfm_mujoco.scenario.scenario",
    "Scenario": "slfm_mujoco.scenario.scenario",
    "Trace": "slfm_mujoco.sim.trace",
    "register_plant": "slfm_mujoco.sim.plants",
    "Controller": "slfm_mujoco.control",
    "Task": "slfm_mujoco.control",
    "register_controller": "slfm_mujoco.control",
}
"""Public name → the module that defines it, imported when the name is first used."""


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'slfm_mujoco' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])


__all__ = [
    "CaputoStepper",
    "Controller",
    "ParameterError",
    "PlantParams",
    "RunResult",
    "Scenario",
    "SlfmError",
    "Task",
    "Trace",
    "caputo_solve",
    "compare",
    "load_scenario",
    "register_controller",
    "register_plant",
    "simulate",
]
