"""Kernel weights for Caputo product integration: exact interval weights and sum-of-exponentials.

A Caputo equation D^q y = f(t, y), 0 < q <= 1, y(0) = y0, is the Volterra equation

    y(t) = y0 + ∫_0^t k(t - s) f(s, y(s)) ds,      k(t) = t^(q-1) / Γ(q).

Product integration replaces f by an interpolant on the grid t_j = j h and integrates the
kernel exactly. This module holds the pure functions the stepper in
:mod:`slfm_mujoco.fractional.caputo` needs:

* :func:`rectangle_weights`, :func:`trapezoid_weights`: the classical weights of the
  fractional Adams–Bashforth–Moulton method (Diethelm, Ford, Freed 2002, eqs. 3.3 and 3.4).
* :func:`interval_weights`: the same trapezoid weights split per interval, which is what the
  stepper accumulates; :func:`trapezoid_weights` is their sum per node.
* :func:`soe_kernel`: nodes s_k and weights w_k with k(t) ≈ Σ_k w_k exp(-s_k t) on
  [δ, T] to a requested relative accuracy (the "fast" history of Jiang, Zhang, Zhang, Zhang
  2017, Commun. Comput. Phys. 21, 650–678, built here from the integral representation
  t^(q-1)/Γ(q) = sin(πq)/π ∫_0^∞ s^(-q) exp(-s t) ds).
* :func:`soe_interval_coefficients`: the exact integral of exp(-s (h - τ)) against the two
  hat functions of one interval, which updates each exponential mode by one step.

All weights returned here are in units of h^q / Γ(q + 2) unless stated otherwise.

=============  =========================  =============================================
symbol         name                       meaning
=============  =========================  =============================================
q              ``q``                      Caputo order, 0 < q <= 1
ℓ              ``ell``                    interval index counted back from the target:
                                          interval ℓ is [t_(n-ℓ), t_(n+1-ℓ)] for t_(n+1)
L̃_ℓ, R̃_ℓ       ``left``, ``right``        weight of the interval's left/right node
s_k, w_k       ``nodes``, ``weights``     exponents [1/s] and weights of the SOE
δ, T           ``delta``, ``t_max``       interval [s] on which the SOE is accurate
=============  =========================  =============================================
"""

from __future__ import annotations

import math
from importlib import metadata

import numpy as np

from slfm_mujoco import disk_cache
from slfm_mujoco.checks import check_positive
from slfm_mujoco.errors import ParameterError

SOE_VERSION = 1
"""Version of :func:`soe_kernel`'s construction, part of its disk-cache key: raise it when
the construction changes."""
_SOE: dict[tuple[float, float, float, float], tuple[np.ndarray, np.ndarray]] = {}
"""The SOEs built in this process, by (q, δ, T, tol)."""

# Beyond this interval index the closed forms lose ~ℓ·eps to cancellation; a binomial
# series in x = 1/ℓ is used instead (x <= 1/64, 14 terms: truncation below 1e-22 relative).
_SERIES_FROM = 64
_SERIES_TERMS = 14


def check_order(q: float) -> float:
    """Return ``q`` as a float, or raise a one-line error unless 0 < q <= 1."""
    v = check_positive("q", q)
    if v > 1.0:
        raise ParameterError(f"q must be in (0, 1], got {v:g}")
    return v


def _binomial_tail(p: float, x: np.ndarray) -> np.ndarray:
    """Return the coefficients C(p, k) x^k, k = 2.._SERIES_TERMS+1, stacked as (terms, len(x))."""
    out = np.empty((_SERIES_TERMS, x.size))
    c = p * (p - 1.0) / 2.0
    xk = x * x
    for i in range(_SERIES_TERMS):
        k = i + 2
        out[i] = c * xk
        c *= (p - k) / (k + 1)
        xk = xk * x
    return out


def interval_weights(q: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Product-trapezoid weights of each interval, split by its two nodes.

    For the target t_(n+1), interval ℓ = [t_(n-ℓ), t_(n+1-ℓ)] contributes
    h^q/Γ(q+2) · (L̃_ℓ f_(n-ℓ) + R̃_ℓ f_(n+1-ℓ)) with

        L̃_ℓ = q ((ℓ+1)^(q+1) - ℓ^(q+1)) - (q+1) ℓ ((ℓ+1)^q - ℓ^q),
        R̃_ℓ = (q+1)(ℓ+1)((ℓ+1)^q - ℓ^q) - q ((ℓ+1)^(q+1) - ℓ^(q+1)),

    the exact integrals of k(t_(n+1) - s) against the two hat functions of the interval.
    L̃_0 = q, R̃_0 = 1, and for q = 1 every weight is 1 (the trapezoid rule).

    Args:
        q: Caputo order, 0 < q <= 1.
        n: Number of intervals, n >= 1 (ℓ = 0 .. n-1).

    Returns:
        ``(left, right)``, each of shape (n,), in units of h^q/Γ(q+2).
    """
    q = check_order(q)
    if n < 1:
        raise ParameterError(f"n must be >= 1, got {n}")
    ell = np.arange(n, dtype=float)
    left = np.empty(n)
    right = np.empty(n)
    small = ell < _SERIES_FROM
    e = ell[small]
    d1 = (e + 1.0) ** (q + 1.0) - e ** (q + 1.0)
    d0 = (e + 1.0) ** q - e**q
    left[small] = q * d1 - (q + 1.0) * e * d0
    right[small] = (q + 1.0) * (e + 1.0) * d0 - q * d1
    if np.any(~small):
        e = ell[~small]
        x = 1.0 / e
        # (1+x)^(q+1) - 1 - (q+1)x and (1+x)^q - 1 - q x, whose first-order terms cancel
        # exactly in L̃ and R̃ (see the docstring); only k >= 2 survives.
        t1 = _binomial_tail(q + 1.0, x)[::-1].sum(axis=0)
        t0 = _binomial_tail(q, x)[::-1].sum(axis=0)
        scale = e ** (q + 1.0)
        left[~small] = scale * (q * t1 - (q + 1.0) * t0)
        right[~small] = scale * t1
    return left, right


def trapezoid_weights(q: float, n: int) -> np.ndarray:
    """Node weights a_(j,n) of the fractional product trapezoid (corrector) rule.

    ∫_0^(t_n) k(t_n - s) f(s) ds ≈ h^q/Γ(q+2) Σ_(j=0..n) a_(j,n) f_j with
    (Diethelm, Ford, Freed 2002, eq. 3.3, with their n+1 written n here)
    a_(0,n) = (n-1)^(q+1) - (n-1-q) n^q, a_(n,n) = 1 and
    a_(j,n) = (n-j+1)^(q+1) + (n-j-1)^(q+1) - 2 (n-j)^(q+1) otherwise.

    Args:
        q: Caputo order, 0 < q <= 1.
        n: Number of intervals, n >= 1.

    Returns:
        Weights of shape (n + 1,), j = 0 .. n, in units of h^q/Γ(q+2).
    """
    left, right = interval_weights(q, n)
    a = np.zeros(n + 1)
    # node j = n - ℓ is the left node of interval ℓ and the right node of interval ℓ - 1
    a[:n][::-1] += left
    a[1:][::-1] += right
    return a


def rectangle_weights(q: float, n: int) -> np.ndarray:
    """Node weights b_(j,n) of the fractional product rectangle (predictor) rule.

    ∫_0^(t_n) k(t_n - s) f(s) ds ≈ h^q/Γ(q+1) Σ_(j=0..n-1) b_(j,n) f_j with
    b_(j,n) = (n-j)^q - (n-1-j)^q (Diethelm, Ford, Freed 2002, eq. 3.4).

    Args:
        q: Caputo order, 0 < q <= 1.
        n: Number of intervals, n >= 1.

    Returns:
        Weights of shape (n,), j = 0 .. n-1, in units of h^q/Γ(q+1).
    """
    q = check_order(q)
    if n < 1:
        raise ParameterError(f"n must be >= 1, got {n}")
    m = np.arange(n, 1, -1, dtype=float)  # n - j for j < n - 1
    b = np.ones(n)
    b[:-1] = m**q * -np.expm1(q * np.log1p(-1.0 / m))
    return b


def soe_kernel(
    q: float, delta: float, t_max: float, tol: float = 1e-12
) -> tuple[np.ndarray, np.ndarray]:
    """Sum of exponentials for k(t) = t^(q-1)/Γ(q) on [δ, T] to relative accuracy ``tol``.

    Construction (after Jiang et al. 2017, §3, with the exponential substitution of
    Baffet and Hesthaven 2017 for the large exponents):

    1. k(t) = sin(πq)/π ∫_0^∞ s^(-q) exp(-s t) ds.
    2. On [0, s_lo], s_lo = 1/T, the integrand is smooth in s for t <= T apart from the
       weight s^(-q): Gauss–Jacobi quadrature with that weight.
    3. On [s_lo, ∞), s = s_lo + exp(x - e^(-x)) gives an integrand that decays
       doubly-exponentially at both ends in x: trapezoid rule in x, truncated where
       exp(-δ s) and the offset s - s_lo are negligible.
    4. The Gauss–Jacobi size and the trapezoid step are refined, each against the exact
       value of its part (an incomplete gamma function), until each is within tol/4 on a
       dense logarithmic grid of [δ, T]; modes whose largest contribution on [δ, T] is
       below tol/100 of the kernel are pruned, and the total is checked against ``tol``.

    For q = 1 the kernel is the constant 1 and the result is the single mode (s, w) = (0, 1).

    Args:
        q: Caputo order, 0 < q <= 1.
        delta: Start δ > 0 of the interval [s].
        t_max: End T > δ of the interval [s].
        tol: Requested max relative error on [δ, T], in [1e-13, 1e-2].

    Returns:
        ``(nodes, weights)``: s_k [1/s] and w_k [s^(q-1)], each of shape (n_modes,),
        read-only: built once per (q, δ, T, tol) and process, and kept on disk across
        processes (:mod:`slfm_mujoco.disk_cache`, folder ``soe``; the key holds
        :data:`SOE_VERSION` and scipy's version), so that a process whose SOEs are on disk
        loads no scipy for them.

    Raises:
        ParameterError: A parameter outside its range, or the accuracy not reached.
    """
    q = check_order(q)
    delta = check_positive("delta", delta)
    t_max = check_positive("t_max", t_max)
    tol = check_positive("tol", tol)
    if t_max <= delta:
        raise ParameterError(f"t_max must be > delta = {delta:g}, got {t_max:g}")
    if not 1e-13 <= tol <= 1e-2:
        raise ParameterError(f"tol must be in [1e-13, 1e-2], got {tol:g}")
    if q == 1.0:
        return np.zeros(1), np.ones(1)
    key = (q, delta, t_max, tol)
    if key not in _SOE:
        name = disk_cache.digest("soe_kernel", SOE_VERSION, metadata.version("scipy"), *key)
        table = disk_cache.cached_array(
            "soe", name, (2, None), lambda: np.stack(_soe_build(q, delta, t_max, tol))
        )
        table.setflags(write=False)
        _SOE[key] = (table[0], table[1])
    return _SOE[key]


def _soe_build(q: float, delta: float, t_max: float, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`soe_kernel`'s construction (its steps 1-4) for valid arguments, 0 < q < 1."""
    import scipy.special  # here, not at import: a kept SOE needs none of scipy (issue 34)

    t_check = np.geomspace(delta, t_max, max(400, int(100 * math.log(t_max / delta))))
    exact = t_check ** (q - 1.0) / math.gamma(q)
    c = math.sin(math.pi * q) / math.pi
    s_j = 1.0 / t_max

    # Part 1: ∫_0^s_J s^(-q) exp(-s t) ds = t^(q-1) Γ(1-q) P(1-q, s_J t), by Gauss–Jacobi.
    part1 = exact * scipy.special.gammainc(1.0 - q, s_j * t_check)
    for n_gj in range(4, 41):
        xg, wg = scipy.special.roots_jacobi(n_gj, 0.0, -q)
        s_gj = 0.5 * s_j * (xg + 1.0)
        w_gj = c * (0.5 * s_j) ** (1.0 - q) * wg
        approx = _soe_eval(s_gj, w_gj, t_check)
        if np.max(np.abs(approx - part1) / exact) <= tol / 4.0:
            break
    else:
        raise ParameterError(f"tol = {tol:g} not reached by the SOE (Jacobi part); raise tol")

    # Part 2: s = s_J + exp(x - e^(-x)) decays double-exponentially at both ends of x, so
    # the trapezoid rule converges exponentially; truncate where the offset is < tol s_J
    # (low end) and where exp(-δ s) < tol (high end).
    part2 = exact - part1
    x_lo = _solve_double_exp(math.log(1e-3 * tol * s_j))
    x_hi = _solve_double_exp(math.log((math.log(10.0 / tol) + 2.0) / delta))
    hx = 0.5
    for _ in range(60):
        m = max(2, math.ceil((x_hi - x_lo) / hx))
        x = np.linspace(x_lo, x_hi, m + 1)
        off = np.exp(x - np.exp(-x))
        s_tr = s_j + off
        w_tr = c * ((x_hi - x_lo) / m) * s_tr ** (-q) * off * (1.0 + np.exp(-x))
        approx = _soe_eval(s_tr, w_tr, t_check)
        if np.max(np.abs(approx - part2) / exact) <= tol / 4.0:
            break
        hx *= 0.9
    else:
        raise ParameterError(f"tol = {tol:g} not reached by the SOE (trapezoid part); raise tol")

    nodes = np.concatenate([s_gj, s_tr])
    weights = np.concatenate([w_gj, w_tr])
    contrib = weights[:, None] * np.exp(-nodes[:, None] * t_check[None, :])
    keep = np.max(contrib / exact, axis=1) > 1e-2 * tol
    nodes, weights = nodes[keep], weights[keep]
    err = np.max(np.abs(_soe_eval(nodes, weights, t_check) - exact) / exact)
    if err > tol:
        raise ParameterError(f"tol = {tol:g} not reached by the SOE (got {err:.2g}); raise tol")
    return nodes, weights


def soe_relative_error(
    q: float, nodes: np.ndarray, weights: np.ndarray, delta: float, t_max: float
) -> float:
    """Max relative error of Σ w_k exp(-s_k t) against t^(q-1)/Γ(q) on a grid of [δ, T]."""
    t = np.geomspace(delta, t_max, max(400, int(100 * math.log(t_max / delta))))
    exact = t ** (q - 1.0) / math.gamma(q)
    return float(np.max(np.abs(_soe_eval(nodes, weights, t) - exact) / exact))


def _soe_eval(nodes: np.ndarray, weights: np.ndarray, t: np.ndarray) -> np.ndarray:
    return (weights[:, None] * np.exp(-nodes[:, None] * t[None, :])).sum(axis=0)


def _solve_double_exp(v: float) -> float:
    """Return x with x - exp(-x) = v (the map is increasing)."""
    import scipy.optimize

    return float(scipy.optimize.brentq(lambda x: x - math.exp(-x) - v, -60.0, 80.0))


def soe_interval_coefficients(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Integrals of exp(-z v) against the two hat functions of the unit interval.

    phi_left(z) = ∫_0^1 v exp(-z v) dv and phi_right(z) = ∫_0^1 (1 - v) exp(-z v) dv, where
    v is the distance from the interval's right end in units of h. With z = s h, one step of
    mode s gains h (phi_left f_left + phi_right f_right) from an interval whose right end is
    at the evaluation point. Small z uses the Taylor series (the closed forms cancel).

    Args:
        z: Values z = s h >= 0, any shape.

    Returns:
        ``(phi_left, phi_right)``, each of the shape of ``z``.
    """
    z = np.asarray(z, dtype=float)
    phi_l = np.empty_like(z)
    phi_r = np.empty_like(z)
    small = z < 0.5
    big = ~small
    zb = z[big]
    em = np.exp(-zb)
    phi_l[big] = (1.0 - em * (1.0 + zb)) / zb**2
    phi_r[big] = (zb - 1.0 + em) / zb**2
    zs = z[small]
    term = np.ones_like(zs)  # (-z)^k / k!
    sl = np.zeros_like(zs)
    sr = np.zeros_like(zs)
    for k in range(24):
        sl += term / (k + 2)
        sr += term / ((k + 1) * (k + 2))
        term = term * (-zs) / (k + 1)
    phi_l[small] = sl
    phi_r[small] = sr
    return phi_l, phi_r
