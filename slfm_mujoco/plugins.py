"""Plug-ins: the entry points of a group, loaded once into a registry (controllers, plants)."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from importlib.metadata import entry_points
from typing import Any


def load_entry_points(
    group: str, registry: dict[str, Any], register: Callable[[str, Any], Any], what: str
) -> None:
    """``register(name, object)`` each entry point of ``group`` not yet in ``registry``.

    A plug-in that fails to load warns (``what`` names its kind) and the others load: a
    broken plug-in must not take the command line down.
    """
    for ep in entry_points(group=group):
        if ep.name in registry:
            continue
        try:
            register(ep.name, ep.load())
        except Exception as exc:  # noqa: BLE001 - any failure of foreign code
            warnings.warn(
                f"{what} entry point {ep.name!r} ({ep.value}) not loaded: {exc}", stacklevel=3
            )
