"""Flat vectors of named fields: a kernel's parameters, packed states and signals.

A :class:`Layout` is declared once as ``(name, length)`` pairs, in order; the offsets the
compiled kernels index by (module-level integers, which numba reads as constants),
:meth:`Layout.pack`, the slices and the ``(name, first, end)`` signal tables are generated
from it, as MuJoCo generates its ``mjData`` field offsets from one list (``mjxmacro.h``).
The last field may have length ``None``: the rest of the vector, of a length set per
controller (the RBF weights and centres, ι nodes each).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from slfm_mujoco.errors import SlfmError


class Layout:
    """Named fields of a flat vector, in order; only the last may have length None (the rest)."""

    def __init__(self, *fields: tuple[str, int | None]) -> None:
        self.fields = fields
        self._start: dict[str, int] = {}
        self._length: dict[str, int | None] = {}
        start = 0
        for i, (name, length) in enumerate(fields):
            if name in self._start or (length is None and i != len(fields) - 1):
                raise SlfmError(f"layout field {name!r} repeated, or open-ended but not last")
            self._start[name], self._length[name] = start, length
            start += length or 0
        self.size = start
        """Length of the fixed fields; the whole vector when no field is open-ended."""

    def offset(self, *names: str) -> tuple[int, ...]:
        """First index of each named field."""
        return tuple(self._start[n] for n in names)

    def slice(self, name: str) -> slice:
        """The field ``name``'s slice (to the end for an open-ended one)."""
        length = self._length[name]
        start = self._start[name]
        return slice(start, None if length is None else start + length)

    def pack(self, **values: Any) -> np.ndarray:
        """One vector of every field's values, in layout order; each checked for its length.

        Raises:
            SlfmError: A field is missing, unknown or of the wrong length.
        """
        if set(values) != set(self._start):
            raise SlfmError(f"pack needs exactly {', '.join(self._start)}; got {', '.join(values)}")
        parts = []
        for name, length in self.fields:
            part = np.atleast_1d(np.asarray(values[name], dtype=float)).ravel()
            if length is not None and part.size != length:
                raise SlfmError(f"field {name!r} needs {length} values, got {part.size}")
            parts.append(part)
        return np.concatenate(parts)

    def signals(self) -> tuple[tuple[str, int, int], ...]:
        """(name, first, end) of each field: the signal table of :func:`kernel_rows`."""
        if any(length is None for _, length in self.fields):
            raise SlfmError("a signal layout has no open-ended field")
        start = self._start
        return tuple((name, start[name], start[name] + (n or 0)) for name, n in self.fields)
