"""Closed-form Caputo solutions and derivatives, through the Mittag-Leffler function.

The Mittag-Leffler function E_(α,β)(z) = Σ_k z^k / Γ(α k + β) is taken from
``pymittagleffler`` (Garrappa's algorithm, about 1e-15 accurate; checked in
``tests/fractional/test_exact.py`` against E_1(z) = exp z, E_2(-z²) = cos z and
E_(1/2)(-z) = exp(z²) erfc z; its nan at z = 0 for (α, β) = (2, 2) is replaced by the
value 1/Γ(β)). All Caputo derivatives here start at t = 0.

Derivations, with D^q t^p = Γ(p+1)/Γ(p+1-q) t^(p-q) for p > 0 and D^q 1 = 0:

* sin ωt = Σ_k (-1)^k (ωt)^(2k+1)/(2k+1)!, hence
  D^q sin ωt = Σ_k (-1)^k ω^(2k+1) t^(2k+1-q)/Γ(2k+2-q) = ω t^(1-q) E_(2,2-q)(-ω²t²).
* cos ωt - 1 = Σ_(k>=1) (-1)^k (ωt)^(2k)/(2k)!, hence
  D^q cos ωt = -ω² t^(2-q) E_(2,3-q)(-ω²t²).
* Applying D^q once more to the series of D^q sin ωt (every power 2k+1-q > 0 for q < 1):
  D^q D^q sin ωt = Σ_k (-1)^k ω^(2k+1) t^(2k+1-2q)/Γ(2k+2-2q) = ω t^(1-2q) E_(2,2-2q)(-ω²t²).
  For q = 1 the k = 0 term is the derivative of a constant, 1/Γ(0) = 0, and the formula
  gives -ω² sin ωt. For q > 1/2 it is unbounded at t = 0, like ω t^(1-2q)/Γ(2-2q):
  the sequential derivative is the Riemann–Liouville D^(2q), not the Caputo one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pymittagleffler
import scipy.special

from slfm_mujoco.checks import check_finite, check_positive
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.fractional.kernels import check_order


def mittag_leffler(z: Any, alpha: float, beta: float = 1.0) -> np.ndarray | float:
    """Two-parameter Mittag-Leffler function E_(α,β)(z), vectorized.

    Args:
        z: Argument(s), real or complex, any shape.
        alpha: α > 0.
        beta: β (real).

    Returns:
        E_(α,β)(z) with the shape of ``z``; real (float) where ``z`` is real.
    """
    alpha = check_positive("alpha", alpha)
    beta = check_finite("beta", beta)
    z = np.asarray(z)
    is_real = not np.iscomplexobj(z)
    zc = np.atleast_1d(z).astype(complex).ravel()
    out = np.asarray(pymittagleffler.mittag_leffler(zc, alpha, beta))
    # pymittagleffler 0.3 returns nan at z = 0 for (α, β) = (2, 2); the value is 1/Γ(β)
    out = np.where(zc == 0, scipy.special.rgamma(beta), out).reshape(z.shape)
    if is_real:
        out = out.real
    return out if out.ndim else out[()]


def _times(t: Any) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if np.any(t < 0) or not np.all(np.isfinite(t)):
        raise ParameterError("t must be finite and >= 0 (derivatives start at t = 0)")
    return t


def relaxation(t: Any, q: float, lam: float, y0: float = 1.0) -> np.ndarray:
    """Solution y0 E_q(-λ t^q) of D^q y = -λ y, y(0) = y0.

    Args:
        t: Times [s], >= 0, any shape.
        q: Caputo order, 0 < q <= 1.
        lam: Rate λ [1/s^q].
        y0: Initial value.

    Returns:
        y(t), shape of ``t``.
    """
    t = _times(t)
    q = check_order(q)
    lam = check_finite("lam", lam)
    return np.asarray(check_finite("y0", y0) * mittag_leffler(-lam * t**q, q, 1.0))


def caputo_sin(t: Any, omega: float, q: float) -> np.ndarray:
    """D^q sin(ωt) = ω t^(1-q) E_(2,2-q)(-ω² t²).

    Args:
        t: Times [s], >= 0.
        omega: Angular frequency ω [rad/s].
        q: Caputo order, 0 < q <= 1.

    Returns:
        The derivative [1/s^q], shape of ``t``.
    """
    t = _times(t)
    q = check_order(q)
    omega = check_finite("omega", omega)
    return omega * t ** (1.0 - q) * mittag_leffler(-(omega**2) * t**2, 2.0, 2.0 - q)


def caputo_cos(t: Any, omega: float, q: float) -> np.ndarray:
    """D^q cos(ωt) = -ω² t^(2-q) E_(2,3-q)(-ω² t²).

    Args:
        t: Times [s], >= 0.
        omega: Angular frequency ω [rad/s].
        q: Caputo order, 0 < q <= 1.

    Returns:
        The derivative [1/s^q], shape of ``t``.
    """
    t = _times(t)
    q = check_order(q)
    omega = check_finite("omega", omega)
    return -(omega**2) * t ** (2.0 - q) * mittag_leffler(-(omega**2) * t**2, 2.0, 3.0 - q)


def caputo2_sin(t: Any, omega: float, q: float) -> np.ndarray:
    """Sequential derivative D^q D^q sin(ωt) = ω t^(1-2q) E_(2,2-2q)(-ω² t²).

    Unbounded at t = 0 for q > 1/2 (see the module docstring); at t = 0 it returns the
    limit: 0 for q < 1/2, ω for q = 1/2, inf for 1/2 < q < 1, 0 for q = 1.

    Args:
        t: Times [s], >= 0.
        omega: Angular frequency ω [rad/s].
        q: Caputo order, 0 < q <= 1.

    Returns:
        The derivative [1/s^(2q)], shape of ``t``.
    """
    t = _times(t)
    q = check_order(q)
    omega = check_finite("omega", omega)
    if q == 1.0:
        return -(omega**2) * np.sin(omega * t)
    with np.errstate(divide="ignore"):
        power = t ** (1.0 - 2.0 * q)
    return omega * power * mittag_leffler(-(omega**2) * t**2, 2.0, 2.0 - 2.0 * q)


def _series(
    fn: Any, t: Any, q: float, amplitudes: Sequence[float], omegas: Sequence[float]
) -> np.ndarray:
    if len(amplitudes) != len(omegas) or len(omegas) == 0:
        raise ParameterError(
            f"amplitudes and omegas must be non-empty and of equal length, "
            f"got {len(amplitudes)} and {len(omegas)}"
        )
    pairs = zip(amplitudes, omegas, strict=True)
    return sum(check_finite("amplitude", a) * fn(t, w, q) for a, w in pairs)


def sine_series(t: Any, amplitudes: Sequence[float], omegas: Sequence[float]) -> np.ndarray:
    """Reference signal Σ_i a_i sin(ω_i t) (the paper's y_d = sin t + sin 2t: a = ω = (1, 2))."""
    t = np.asarray(t, dtype=float)
    return sum(a * np.sin(w * t) for a, w in zip(amplitudes, omegas, strict=True))


def caputo_sine_series(
    t: Any, q: float, amplitudes: Sequence[float], omegas: Sequence[float]
) -> np.ndarray:
    """D^q Σ_i a_i sin(ω_i t), by :func:`caputo_sin` term by term (D^q is linear)."""
    return _series(caputo_sin, t, q, amplitudes, omegas)


def caputo2_sine_series(
    t: Any, q: float, amplitudes: Sequence[float], omegas: Sequence[float]
) -> np.ndarray:
    """D^q D^q Σ_i a_i sin(ω_i t), by :func:`caputo2_sin` term by term."""
    return _series(caputo2_sin, t, q, amplitudes, omegas)


def dff_nonlinear_solution(t: Any, q: float) -> np.ndarray:
    """Exact y = t^8 - 3 t^(4+q/2) + 9/4 t^q of :func:`dff_nonlinear_rhs`."""
    t = _times(t)
    return t**8 - 3.0 * t ** (4.0 + q / 2.0) + 2.25 * t**q


def dff_nonlinear_rhs(t: float, y: np.ndarray, q: float) -> np.ndarray:
    """Right-hand side of the nonlinear test of Diethelm, Ford, Freed 2002 (§5).

    Also in Garrappa 2018, Mathematics 6, 16. With y^(3/2) taken as |y|^(3/2) (the exact
    solution is (t^4 - 3/2 t^(q/2))² >= 0):

    D^q y = 40320/Γ(9-q) t^(8-q) - 3 Γ(5+q/2)/Γ(5-q/2) t^(4-q/2) + 9/4 Γ(q+1)
            + (3/2 t^(q/2) - t^4)^3 - y^(3/2),      y(0) = 0.
    """
    forcing = (
        40320.0 / math.gamma(9.0 - q) * t ** (8.0 - q)
        - 3.0 * math.gamma(5.0 + q / 2.0) / math.gamma(5.0 - q / 2.0) * t ** (4.0 - q / 2.0)
        + 2.25 * math.gamma(q + 1.0)
        + (1.5 * t ** (q / 2.0) - t**4) ** 3
    )
    return forcing - np.abs(y) ** 1.5
