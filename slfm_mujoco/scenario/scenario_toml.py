"""Scenarios written as TOML: the package's one TOML writer.

:func:`scenario_toml` writes merged tables as a self-contained document (the
``scenario.toml`` of ``slfm tune`` and ``slfm identify``); :func:`resolved_tables` gives every
table a run uses, each key at the value the run uses (the checked tables of
:attr:`Scenario.tables` with their defaults, and every registered controller's gains), and
:func:`resolved_toml` writes them (``slfm scenario show``). Loading the output with
:func:`~slfm_mujoco.scenario.scenario.load_scenario` gives the same scenario: the round trip is
tested. ``q = "plant"`` in a gain table stays as written, since its value depends on the
plant a run uses.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from slfm_mujoco.control import controllers, resolve_alias
from slfm_mujoco.control.base import PLANT_ORDER_WORD, parse_gains
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.scenario.scenario import Scenario
from slfm_mujoco.scenario.tables import FREE_TABLES

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.match(key) else json.dumps(key)


def _toml_value(value: Any, where: str) -> str:
    if isinstance(value, np.generic):  # numpy scalars write as the Python numbers they are
        value = value.item()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        if not math.isfinite(value):
            raise SlfmError(f"cannot write {where} = {value!r} to TOML (not finite)")
        return repr(value)  # round-trips exactly
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v, where) for v in value) + "]"
    if isinstance(value, dict):
        return (
            "{ "
            + ", ".join(
                f"{_toml_key(k)} = {_toml_value(v, f'{where}.{k}')}" for k, v in value.items()
            )
            + " }"
        )
    raise SlfmError(f"cannot write {where} of type {type(value).__name__} to TOML")


def scenario_toml(data: dict[str, Any], header: str = "") -> str:
    """Merged scenario tables as a self-contained TOML document (no ``extends``).

    Top-level values first, then one ``[table]`` per dict; deeper dicts are inline tables.
    ``load_scenario`` of the text gives the scenario of ``data`` exactly (floats by repr).
    """
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    lines += [
        f"{_toml_key(k)} = {_toml_value(v, k)}" for k, v in data.items() if not isinstance(v, dict)
    ]
    for name, table in data.items():
        if isinstance(table, dict):
            lines += ["", f"[{_toml_key(name)}]"]
            lines += [f"{_toml_key(k)} = {_toml_value(v, f'{name}.{k}')}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def _plain(value: Any) -> Any:
    """Tuples as lists, recursively, and no None (TOML has neither)."""
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items() if v is not None}
    return value


def _gains(name: str, cls: type, table: Mapping[str, Any]) -> dict[str, Any]:
    """A controller's table with every gain at the value it gets."""
    gains_type = getattr(cls, "gains_type", None)
    if not (isinstance(gains_type, type) and dataclasses.is_dataclass(gains_type)):
        return dict(table)
    raw = dict(table)
    words = {k for k, v in raw.items() if v == PLANT_ORDER_WORD}
    raw.update({k: 1.0 for k in words})  # any valid order; written back as "plant" below
    gains = parse_gains(gains_type, name, raw, {})
    out = {f.name: getattr(gains, f.name) for f in dataclasses.fields(gains) if f.init}
    return {**out, **{k: PLANT_ORDER_WORD for k in words}}


def resolved_tables(scenario: Scenario) -> dict[str, Any]:
    """Every table of ``scenario`` with its defaults resolved, as plain TOML-able data."""
    tables: dict[str, Any] = {"name": scenario.name, "description": scenario.description}
    for name, table in scenario.tables.items():
        if name not in FREE_TABLES or table:
            tables[name] = table
    registry = controllers()
    for name in [*registry, *(n for n in scenario.controllers if n not in registry)]:
        table = scenario.controllers.get(name, {})
        if name not in registry:
            tables[name] = dict(table)
            continue
        built, rest = resolve_alias(name, table)
        tables[name] = _gains(built, registry[built], rest)
        if "output" in table:  # a deprecated alias, written as it was given
            tables[name] = {"output": table["output"], **tables[name]}
    return _plain(tables)


def resolved_toml(scenario: Scenario) -> str:
    """The TOML text of :func:`resolved_tables`."""
    return scenario_toml(resolved_tables(scenario))


__all__ = ["resolved_tables", "resolved_toml", "scenario_toml"]
