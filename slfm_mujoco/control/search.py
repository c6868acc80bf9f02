"""The tuner's search space: one gain searched in [low, high] (``slfm tune``).

A controller declares its default space as ``Controller.search_space``, a tuple of
:class:`SearchDim`; :mod:`slfm_mujoco.studies.tune` searches it.
"""

from __future__ import annotations

import dataclasses
import math

from slfm_mujoco.errors import ParameterError


@dataclasses.dataclass(frozen=True)
class SearchDim:
    """One tuned gain, searched in [low, high].

    ``name`` is a field of the gains (``xi``), one entry of a vector field, 1-based as in
    the paper (``c[2]``), or every entry of a vector field tied to one value (``Gamma[*]``:
    the four Γ_i searched as one gain, as Table 1 gives them).
    """

    name: str
    low: float
    high: float
    log: bool = False
    """Sample log-uniformly (needs low > 0)."""
    integer: bool = False
    """Sample integers in [low, high] (a horizon), both bounds integers."""

    def __post_init__(self) -> None:
        for bound in (self.low, self.high):
            if not math.isfinite(bound):
                raise ParameterError(f"search bound of {self.name} must be finite, got {bound!r}")
        if self.low >= self.high:
            raise ParameterError(
                f"search bound of {self.name}: low must be < high, got "
                f"low = {self.low:g}, high = {self.high:g}"
            )
        if self.integer and not (float(self.low).is_integer() and float(self.high).is_integer()):
            raise ParameterError(
                f"integer search of {self.name} needs integer bounds, got "
                f"low = {self.low:g}, high = {self.high:g}"
            )
        if self.log and self.low <= 0:
            raise ParameterError(f"log search of {self.name} needs low > 0, got {self.low:g}")

    @property
    def tied(self) -> bool:
        """Every entry of a vector field set to the one value (``NAME[*]``)."""
        return self.name.endswith("[*]")

    @property
    def field(self) -> tuple[str, int | None]:
        """(gain field, 0-based index or None: a scalar, or every entry if :attr:`tied`)."""
        head, sep, tail = self.name.partition("[")
        if not sep or self.tied:
            return head, None
        if not tail.endswith("]") or not tail[:-1].isdigit() or int(tail[:-1]) < 1:
            raise ParameterError(
                f"bad gain name {self.name!r}: use NAME, NAME[i] (i >= 1) or NAME[*]"
            )
        return head, int(tail[:-1]) - 1
