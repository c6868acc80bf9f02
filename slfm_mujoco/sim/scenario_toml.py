"""A scenario written back as TOML with every default resolved (``slfm scenario show``).

:func:`resolved_tables` gives every table a run uses, each key at the value the run uses
(defaults of the plant, the simulation and every registered controller's gains filled in);
:func:`dumps` writes such tables as TOML. Loading the output with
:func:`~slfm_mujoco.sim.scenario.load_scenario` gives the same scenario: the round trip is
tested. ``q = "plant"`` in a gain table stays as written, since its value depends on the
plant a run uses.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from typing import Any

from slfm_mujoco.control import controllers
from slfm_mujoco.control.base import parse_gains
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.sim.scenario import Scenario


def _plain(value: Any) -> Any:
    """Tuples as lists, recursively (what TOML has)."""
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _init_fields(obj: Any) -> dict[str, Any]:
    return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)
            if f.init and getattr(obj, f.name) is not None}


def _gains(name: str, cls: type, table: Mapping[str, Any]) -> dict[str, Any]:
    """A controller's table with every gain at the value it gets."""
    gains_type = getattr(cls, "gains_type", None)
    if gains_type is None or not dataclasses.is_dataclass(gains_type):
        return dict(table)
    raw = dict(table)
    plant_order = raw.get("q") == "plant"
    if plant_order:
        raw["q"] = 1.0  # any valid order; written back as "plant" below
    out = _init_fields(parse_gains(gains_type, name, raw, {}))
    if plant_order:
        out["q"] = "plant"
    return out


def resolved_tables(scenario: Scenario) -> dict[str, Any]:
    """Every table of ``scenario`` with its defaults resolved, as plain TOML-able data."""
    plant = {**_init_fields(scenario.plant), "q": scenario.q,
             "disturbance": scenario.disturbance}
    tables: dict[str, Any] = {
        "name": scenario.name,
        "description": scenario.description,
        "plant": plant,
        "model": _init_fields(scenario.model),
        "reference": _init_fields(scenario.reference),
        "initial": {"x0": list(scenario.x0)},
        "constraints": _init_fields(scenario.constraints),
        "simulation": _init_fields(scenario.simulation),
    }
    registry = controllers()
    for name in [*registry, *(n for n in scenario.controllers if n not in registry)]:
        table = scenario.controllers.get(name, {})
        tables[name] = _gains(name, registry[name], table) if name in registry else dict(table)
    if scenario.paper:
        tables["paper"] = _plain(scenario.paper)
    return tables


def _value(value: Any, key: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise SlfmError(f"scenario key {key!r} is {value}, which TOML cannot hold")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # a TOML basic string is a JSON string
    if isinstance(value, list):
        return "[" + ", ".join(_value(v, key) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{k} = {_value(v, f'{key}.{k}')}" for k, v in value.items()) \
            + " }"
    raise SlfmError(f"scenario key {key!r} has a value TOML cannot hold: {value!r}")


def dumps(tables: Mapping[str, Any]) -> str:
    """TOML text of ``tables``: top-level keys first, then one ``[table]`` per mapping."""
    lines = [f"{k} = {_value(v, k)}" for k, v in tables.items() if not isinstance(v, Mapping)]
    for name, table in tables.items():
        if isinstance(table, Mapping):
            lines += ["", f"[{name}]"]
            lines += [f"{k} = {_value(v, f'{name}.{k}')}" for k, v in table.items()
                      if v is not None]
    return "\n".join(lines) + "\n"


__all__ = ["dumps", "resolved_tables"]
