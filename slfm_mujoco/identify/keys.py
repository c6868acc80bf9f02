"""A fit key's value on a scenario: read (:func:`scenario_value`), replaced (:func:`with_values`).

The keys are ``plant.NAME`` and ``rig.NAME`` (:data:`slfm_mujoco.identify.fit.FIT_KEYS`); the fit
(:mod:`slfm_mujoco.identify.fit`) and the closed-loop replay (:mod:`slfm_mujoco.identify.replay`)
both set them.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from slfm_mujoco.scenario.scenario import Scenario


def scenario_value(scenario: Scenario, key: str) -> float:
    """The scenario's value of ``plant.KEY`` or ``rig.KEY``."""
    table, _, name = key.partition(".")
    return float(getattr(scenario.plant if table == "plant" else scenario.rig, name))


def with_values(scenario: Scenario, values: dict[str, float]) -> tuple[Any, Any]:
    """(PlantParams, RigParams) of ``scenario`` with the keys of ``values`` replaced."""
    plant = {k.partition(".")[2]: v for k, v in values.items() if k.startswith("plant.")}
    rig: dict[str, Any] = {
        k.partition(".")[2]: v for k, v in values.items() if k.startswith("rig.")
    }
    return scenario.plant.replace(**plant), dataclasses.replace(scenario.rig, **rig)
