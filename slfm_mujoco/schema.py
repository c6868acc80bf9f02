"""Declared tables of values: one check of types, lengths and ranges for every input.

A table (a scenario's ``[plant]``, a controller's gains, ``--set`` overrides, the options
of a subcommand) is declared as ``{key: Field(...)}``; :func:`check_table` turns what a
user wrote into plain Python values (floats, ints, bools, strings, tuples of floats) or
raises one :class:`~slfm_mujoco.errors.ParameterError` line that names the key, what is
allowed and what was given, with full precision (``plant.q must be in (0, 1], got
1.0000001``). Unknown keys are refused with the known ones and a "did you mean".

Rules, the same everywhere:

- a number is an int or a float, never a bool or a string (``t_end = "0.5"`` is an
  error); an int is accepted where a float is expected;
- a boolean is ``true`` or ``false`` only (``disturbance = "false"``, ``= 2`` are errors);
- a vector has its declared length; a single number stands for every entry only where
  the field says ``broadcast``;
- a range is closed or open at each end, as declared (``"(]"`` is 0 < x ≤ 1).

Fields of a frozen dataclass (a controller's gains) are derived from its type hints by
:func:`fields_from_dataclass`; the dataclass's ``__post_init__`` keeps its own range
checks.

Adding a scenario table (e.g. ``[rig]``) takes one call, in the module that owns the table,
at import time::

    from slfm_mujoco.schema import Field
    from slfm_mujoco.scenario.tables import register_table

    register_table("rig", {
        "latency": Field(float, 0.0, range=(0.0, 0.1), doc="sensor latency [s]"),
        "encoder_counts": Field(int, 4096, range=(1, 2**24), doc="counts per revolution"),
        "gains": Field(float, (1.0, 1.0), shape=2, broadcast=True, doc="..."),
    })

or, from a frozen dataclass, ``register_table("rig", fields_from_dataclass(RigParams))``.
From then on ``[rig]`` in a file and ``--set rig.latency=0.002`` are checked like every
other table (types, lengths, ranges, unknown keys with "did you mean"), and the run reads
the checked values, defaults filled, from ``scenario.tables["rig"]``. Give every field a
range with a physical or resource meaning and a ``doc`` with its unit. The module must be
imported before a scenario holding ``[rig]`` is loaded (import it where the table is used,
e.g. in the plant factory or the subcommand); until then ``[rig]`` is refused as unknown,
with the known tables listed.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import types
import typing
from collections.abc import Mapping
from typing import Any

from slfm_mujoco.errors import ParameterError

REQUIRED: Any = object()
"""Default of a field that must be given."""


def fmt(value: Any) -> str:
    """A value as the user should see it in an error: floats at full precision."""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(fmt(v) for v in value) + "]"
    return str(value)


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list | tuple):
        return "a list"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, int | float):
        return "a number"
    return f"a {type(value).__name__}"


def suggest(word: str, known: list[str] | tuple[str, ...]) -> str:
    """``"; did you mean 'x'?"`` for the closest known name, or ``""``."""
    close = difflib.get_close_matches(word, list(known), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def unknown_name(what: str, name: str, known: list[str] | tuple[str, ...]) -> ParameterError:
    """The one-line error for an unknown table or key, with the known names."""
    return ParameterError(
        f"unknown {what} {name!r}; known: {', '.join(known) or '(none)'}"
        f"{suggest(name.rsplit('.', 1)[-1], known)}"
    )


def unknown_key(table: str, key: str, known: list[str] | tuple[str, ...]) -> ParameterError:
    """The one-line error for ``table.key`` not among ``known`` (the table's keys)."""
    where = f"{table}.{key}" if table else repr(key)
    return ParameterError(
        f"unknown key {where}; known"
        f"{f' in [{table}]' if table else ''}: {', '.join(known)}"
        f"{suggest(key, known)}"
    )


@dataclasses.dataclass(frozen=True)
class Field:
    """One key of a table.

    Attributes:
        type: ``float``, ``int``, ``bool``, ``str``, or ``object`` (anything, unchecked).
        default: Value when the key is absent (:data:`REQUIRED`: it must be given).
        shape: None for a scalar; n for exactly n entries; ``(lo, hi)`` for lo..hi entries
            (hi None: no upper limit).
        range: (low, high) bounds of every number.
        bounds: ``"[]"``, ``"(]"``, ``"[)"`` or ``"()"``: which ends are included.
        choices: The allowed strings of a ``str`` field.
        words: Strings accepted in place of a number (``q = "plant"``).
        broadcast: A single number stands for every entry of a fixed-length vector.
        doc: One line for help texts: meaning and unit.
    """

    type: type = float
    default: Any = REQUIRED
    shape: int | tuple[int, int | None] | None = None
    range: tuple[float, float] = (-math.inf, math.inf)
    bounds: str = "[]"
    choices: tuple[str, ...] = ()
    words: tuple[str, ...] = ()
    broadcast: bool = False
    doc: str = ""

    def describe(self) -> str:
        """What the field accepts, for error messages (``a number in (0, 1]``)."""
        what = self._describe_item()
        if self.shape is None:
            return what + "".join(f" or {w!r}" for w in self.words)
        lo_n, hi_n = (self.shape, self.shape) if isinstance(self.shape, int) else self.shape
        count = (
            f"{lo_n}"
            if lo_n == hi_n
            else f"at least {lo_n}"
            if hi_n is None
            else f"{lo_n} to {hi_n}"
        )
        return f"a list of {count} values, each {what}"

    def _describe_item(self) -> str:
        if self.type is bool:
            return "true or false"
        if self.type is str:
            return "one of " + ", ".join(map(repr, self.choices)) if self.choices else "a string"
        what = "an integer" if self.type is int else "a number"
        lo, hi = self.range
        if math.isfinite(lo) or math.isfinite(hi):
            what += f" in {self.bounds[0]}{_num(lo)}, {_num(hi)}{self.bounds[1]}"
        else:
            what = "a finite " + what.split(" ", 1)[1]
        return what

    def check(self, name: str, value: Any) -> Any:
        """``value`` as a plain Python value, or a one-line ParameterError naming ``name``."""
        if self.type is object:
            return value
        if self.shape is None:
            return self._scalar(name, value)
        if self.broadcast and isinstance(self.shape, int) and _is_number(value):
            value = [value] * self.shape
        if not isinstance(value, list | tuple):
            raise ParameterError(
                f"{name} must be {self.describe()}, got {fmt(value)} ({_kind(value)})"
            )
        lo_n, hi_n = (self.shape, self.shape) if isinstance(self.shape, int) else self.shape
        if len(value) < lo_n or (hi_n is not None and len(value) > hi_n):
            raise ParameterError(
                f"{name} must be {self.describe()}, got {len(value)} value(s): {fmt(value)}"
            )
        return tuple(
            self._scalar(f"{name}[{i}]", v, self._describe_item()) for i, v in enumerate(value)
        )

    def _scalar(self, name: str, value: Any, described: str | None = None) -> Any:
        described = described or self.describe()
        if self.type is bool:
            if not isinstance(value, bool):
                raise ParameterError(
                    f"{name} must be true or false, got {fmt(value)} ({_kind(value)})"
                )
            return value
        if self.type is str:
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                raise ParameterError(
                    f"{name} must be {described}, got {fmt(value)}"
                    + (
                        suggest(value, self.choices)
                        if isinstance(value, str)
                        else f" ({_kind(value)})"
                    )
                )
            return value
        if isinstance(value, str) and value in self.words:
            return value
        if not _is_number(value):
            raise ParameterError(f"{name} must be {described}, got {fmt(value)} ({_kind(value)})")
        if self.type is int:
            if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
                raise ParameterError(f"{name} must be {described}, got {fmt(value)}")
            v: float | int = int(value)
        else:
            v = float(value)
            if not math.isfinite(v):
                raise ParameterError(f"{name} must be {described}, got {fmt(v)}")
        lo, hi = self.range
        low_ok = v >= lo if self.bounds[0] == "[" else v > lo
        high_ok = v <= hi if self.bounds[1] == "]" else v < hi
        if not (low_ok and high_ok):
            raise ParameterError(f"{name} must be {described}, got {fmt(v)}")
        return v


def _num(x: float) -> str:
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:g}"


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def check_table(
    table: str, values: Any, fields: Mapping[str, Field], fill_defaults: bool = True
) -> dict[str, Any]:
    """Check a table ``{key: value}`` against its declared ``fields``.

    Args:
        table: The table's name, as errors show it (``plant``; ``""`` for none).
        values: What the user wrote (a mapping; anything else is an error).
        fields: The declaration.
        fill_defaults: Add the default of every absent key (a missing required key is an
            error); False returns only the keys given.

    Returns:
        Key → checked value, in the declaration's order.
    """
    prefix = f"{table}." if table else ""
    if not isinstance(values, Mapping):
        raise ParameterError(
            f"[{table}] must be a table of keys, got {fmt(values)} ({_kind(values)})"
        )
    for key in values:
        if key not in fields:
            raise unknown_key(table, str(key), list(fields))
    out: dict[str, Any] = {}
    for key, field in fields.items():
        if key in values:
            out[key] = field.check(f"{prefix}{key}", values[key])
        elif fill_defaults:
            if field.default is REQUIRED:
                raise ParameterError(f"[{table}] is missing {prefix}{key} ({field.describe()})")
            out[key] = field.default
    return out


@functools.cache
def _type_hints(cls: type) -> dict[str, Any]:
    """``typing.get_type_hints(cls)``, once per class (a scenario reads every gains class)."""
    return typing.get_type_hints(cls)


def fields_from_dataclass(cls: type, **overrides: Field) -> dict[str, Field]:
    """The fields of a frozen dataclass, typed from its hints.

    Hints understood: ``float``, ``int``, ``bool``, ``str``, ``tuple[float, ...]``,
    ``tuple[float, float]`` (a fixed length; one number is broadcast) and ``X | None``;
    others are unchecked. Defaults come from the dataclass; ``overrides`` replace single
    fields. Ranges stay in the dataclass's ``__post_init__``.
    """
    hints = _type_hints(cls)
    out: dict[str, Field] = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        default = (
            f.default
            if f.default is not dataclasses.MISSING
            else f.default_factory()
            if f.default_factory is not dataclasses.MISSING
            else REQUIRED
        )
        out[f.name] = overrides.get(f.name) or _field_of_hint(
            hints[f.name], default, f.metadata.get("doc", "")
        )
    return out


def _field_of_hint(hint: Any, default: Any, doc: str) -> Field:
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        return _field_of_hint(args[0], default, doc) if len(args) == 1 else Field(object, default)
    if origin is tuple:
        items = typing.get_args(hint)
        item = items[0] if items else float
        if item not in (float, int):
            return Field(object, default, doc=doc)
        shape: int | tuple[int, None] = (
            (1, None) if len(items) == 2 and items[1] is Ellipsis else len(items)
        )
        return Field(item, default, shape=shape, broadcast=isinstance(shape, int), doc=doc)
    if hint in (float, int, bool, str):
        return Field(hint, default, doc=doc)
    return Field(object, default, doc=doc)
