"""What a controller is asked to do: the reference y_d(t) and the state bounds k_c(t)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from slfm_mujoco.checks import check_finite, check_positive
from slfm_mujoco.errors import ParameterError

CAPUTO_CACHE = 8
"""Grids of D^q y_d kept by :meth:`Reference.caputo` (oldest dropped first)."""
_CAPUTO: dict[tuple, np.ndarray] = {}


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

        The values on a time grid are kept (the last few grids, :data:`CAPUTO_CACHE`):
        every run of a study tabulates the same grid, and its Mittag-Leffler functions
        cost more than a whole compiled run.
        """
        if q == 1.0:
            return self.value(t, 1)
        t = np.asarray(t, dtype=float)
        key = (self, float(q), t.shape, t.tobytes())
        if key not in _CAPUTO:
            if len(_CAPUTO) >= CAPUTO_CACHE:
                _CAPUTO.pop(next(iter(_CAPUTO)))
            from slfm_mujoco.fractional.exact import caputo_sine_series  # scipy.special

            _CAPUTO[key] = caputo_sine_series(t, q, self.amplitudes, self.frequencies)
            _CAPUTO[key].setflags(write=False)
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
