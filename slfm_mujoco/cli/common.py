"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import json
import tomllib
from collections.abc import Sequence
from typing import Any

from slfm_mujoco.errors import SlfmError


def parse_assignments(items: Sequence[str] | None) -> dict[str, Any]:
    """Turn ``["k_s=5", "c=[1,2,3,4]"]`` into ``{"k_s": 5, "c": [1, 2, 3, 4]}`` (TOML values).

    A bare word that is not a TOML value is kept as a string.
    """
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise SlfmError(f"--set expects key=value, got {item!r}")
        try:
            value = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()
        out[key] = value
    return out


def plant_assignments(items: Sequence[str] | None) -> dict[str, Any]:
    """``--set plant.KEY=VALUE`` of the plant-only commands, as ``{KEY: value}``.

    The keys are those of ``slfm simulate --set`` (``plant.k_s=5``), so one spelling works
    everywhere; a key without the ``plant.`` prefix is refused with the spelling to use.
    """
    out = {}
    for key, value in parse_assignments(items).items():
        table, dot, name = key.partition(".")
        if table != "plant" or not dot or not name:
            raise SlfmError(f"--set takes plant.KEY=VALUE here (e.g. plant.k_s=5), got {key!r}")
        out[name] = value
    return out


def print_json(obj: Any) -> None:
    """Print ``obj`` as indented JSON with a trailing newline."""
    print(json.dumps(obj, indent=2, sort_keys=False, allow_nan=False))
