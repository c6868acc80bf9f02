"""What a controller is asked to do: the reference y_d(t) and the state bounds k_c(t)."""

from __future__ import annotations

import dataclasses
import functools
import importlib.metadata
import math

import numpy as np

from slfm_mujoco import disk_cache
from slfm_mujoco.checks import check_finite, check_positive
from slfm_mujoco.errors import ParameterError

CAPUTO_CACHE = 8
"""Grids of D^q y_d kept in memory by :meth:`Reference.caputo` (oldest dropped first)."""
_CAPUTO: dict[tuple, np.ndarray] = {}

CAPUTO_TABLE_VERSION = 1
"""The version of :func:`~slfm_mujoco.fractional.exact.caputo_sine_series`'s numbers, part
of the disk cache's key: raise it when the formula or its Mittag-Leffler function change."""

CAPUTO_DISK_MIN = 256
"""Fewest grid times whose D^q y_d table is kept on disk (a run's grid has thousands)."""


@functools.cache
def _mittag_leffler_version() -> str:
    """The installed ``pymittagleffler``'s version (its numbers are the table's)."""
    try:
        return importlib.metadata.version("pymittagleffler")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


@dataclasses.dataclass(frozen=True)
class Reference:
    """y_d(t) = Σ a_k sin(ω_k t) [rad]."""

    amplitudes: tuple[float, ...]
    frequencies: tuple[float, ...]
    """ω_k [rad/s]."""

    def __post_init__(self) -> None:
        if len(self.amplitudes) != len(self.frequencies) or not self.amplitudes:
            raise ParameterError(
                "reference.amplitudes and reference.frequencies must be "
                "non-empty lists of equal length"
            )
        for a in self.amplitudes:
            check_finite("reference.amplitudes", a)
        for w in self.frequencies:
            check_positive("reference.frequencies", w)

    @property
    def bound(self) -> float:
        """Σ |a_k|, a bound on |y_d| [rad]."""
        return float(sum(abs(a) for a in self.amplitudes))

    def caputo(self, t: float | np.ndarray, q: float) -> np.ndarray:
        """D^q y_d(t), the Caputo derivative of order q from t = 0 (exact, Mittag-Leffler).

        The values on a time grid are kept: in memory (the last few grids,
        :data:`CAPUTO_CACHE`), since every run of a study tabulates the same grid, and on
        disk across processes (:mod:`slfm_mujoco.disk_cache`, keyed by the amplitudes,
        frequencies, q, the grid's bytes and :data:`CAPUTO_TABLE_VERSION`): its
        Mittag-Leffler functions cost more than a whole compiled run.
        """
        if q == 1.0:
            return self.value(t, 1)
        t = np.asarray(t, dtype=float)
        key = (self, float(q), t.shape, t.tobytes())
        if key not in _CAPUTO:
            if len(_CAPUTO) >= CAPUTO_CACHE:
                _CAPUTO.pop(next(iter(_CAPUTO)))

            def table() -> np.ndarray:
                from slfm_mujoco.fractional.exact import caputo_sine_series  # scipy.special

                return np.asarray(caputo_sine_series(t, q, self.amplitudes, self.frequencies))

            if t.size < CAPUTO_DISK_MIN:  # a time off the grid: not worth a file
                values = table()
            else:
                name = disk_cache.digest(
                    "caputo_sine_series",
                    CAPUTO_TABLE_VERSION,
                    _mittag_leffler_version(),
                    tuple(map(float, self.amplitudes)),
                    tuple(map(float, self.frequencies)),
                    float(q),
                    arrays=(t,),
                )
                values = disk_cache.cached_array("caputo", name, t.shape, table)
            values.setflags(write=False)
            _CAPUTO[key] = values
        return _CAPUTO[key]

    def value(self, t: float | np.ndarray, order: int = 0) -> np.ndarray:
        """The ``order``-th integer derivative of y_d at t [rad/s^order]."""
        t = np.asarray(t, dtype=float)
        out = np.zeros_like(t)
        for a, w in zip(self.amplitudes, self.frequencies, strict=True):
            out = out + a * w**order * np.sin(w * t + order * math.pi / 2)
        return out


@dataclasses.dataclass(frozen=True)
class Constraints:
    """k_ci(t) = mean_i + amplitude_i sin(frequency t), bounds on |x_i| (Table 1)."""

    mean: tuple[float, float, float, float]
    amplitude: tuple[float, float, float, float]
    frequency: float = 1.0

    def __post_init__(self) -> None:
        if len(self.mean) != 4 or len(self.amplitude) != 4:
            raise ParameterError("constraints.mean and constraints.amplitude need 4 values")
        for m, a in zip(self.mean, self.amplitude, strict=True):
            check_positive("constraints.mean", m)
            if not 0 <= check_finite("constraints.amplitude", a) < m:
                raise ParameterError(
                    f"constraints.amplitude must be in [0, mean) so that k_ci > 0, got {a:g}"
                )
        check_finite("constraints.frequency", self.frequency)

    def kc(self, t: float) -> np.ndarray:
        """k_c(t), (4,)."""
        return np.asarray(self.mean) + np.asarray(self.amplitude) * math.sin(self.frequency * t)

    def kc_series(self, t: np.ndarray) -> np.ndarray:
        """k_c at every time of ``t`` (n,), shape (4, n)."""
        t = np.asarray(t, dtype=float)
        return (
            np.asarray(self.mean)[:, None]
            + np.asarray(self.amplitude)[:, None] * np.sin(self.frequency * t)[None, :]
        )
