import math

import numpy as np
import pytest
import scipy.integrate
import scipy.special

from slfm_mujoco.errors import ParameterError
from slfm_mujoco.fractional import exact

Z = np.linspace(0.0, 8.0, 41)


def test_mittag_leffler_known_values():
    np.testing.assert_allclose(exact.mittag_leffler(-Z, 1.0), np.exp(-Z), rtol=1e-13)
    np.testing.assert_allclose(exact.mittag_leffler(Z / 4, 1.0), np.exp(Z / 4), rtol=1e-13)
    np.testing.assert_allclose(exact.mittag_leffler(-(Z**2), 2.0), np.cos(Z), atol=1e-13)
    # E_(1/2)(-z) = exp(z²) erfc(z) = erfcx(z)
    np.testing.assert_allclose(exact.mittag_leffler(-Z, 0.5), scipy.special.erfcx(Z), rtol=1e-13)
    # E_(2,2)(-z²) = sin(z)/z
    np.testing.assert_allclose(
        exact.mittag_leffler(-(Z[1:] ** 2), 2.0, 2.0), np.sin(Z[1:]) / Z[1:], atol=1e-13
    )


def test_mittag_leffler_shapes():
    assert isinstance(exact.mittag_leffler(-1.0, 0.5), float)
    assert exact.mittag_leffler(np.zeros((2, 3)), 0.7).shape == (2, 3)
    assert np.iscomplexobj(exact.mittag_leffler(np.array([1j]), 0.7))


def _caputo_quad(dfun, t, q):
    """D^q g(t) = 1/Γ(1-q) ∫_0^t (t-s)^(-q) g'(s) ds by quadrature with the algebraic weight."""
    val = scipy.integrate.quad(
        dfun, 0.0, t, weight="alg", wvar=(0.0, -q), epsabs=1e-13, epsrel=1e-12, limit=200
    )[0]
    return val / math.gamma(1.0 - q)


@pytest.mark.parametrize("q", [0.3, 0.5, 0.9])
@pytest.mark.parametrize("omega", [1.0, 2.0])
def test_caputo_sin_cos_against_quadrature(q, omega):
    for t in (0.3, 1.7, 6.0):
        ds = _caputo_quad(lambda s: omega * math.cos(omega * s), t, q)
        dc = _caputo_quad(lambda s: -omega * math.sin(omega * s), t, q)
        assert exact.caputo_sin(t, omega, q) == pytest.approx(ds, rel=1e-9, abs=1e-12)
        assert exact.caputo_cos(t, omega, q) == pytest.approx(dc, rel=1e-9, abs=1e-12)


def test_caputo_q1_is_ordinary_derivative():
    t = np.linspace(0, 10, 101)
    np.testing.assert_allclose(exact.caputo_sin(t, 2.0, 1.0), 2 * np.cos(2 * t), atol=1e-13)
    np.testing.assert_allclose(exact.caputo_cos(t, 2.0, 1.0), -2 * np.sin(2 * t), atol=1e-12)
    np.testing.assert_allclose(exact.caputo2_sin(t, 2.0, 1.0), -4 * np.sin(2 * t), atol=1e-12)
    np.testing.assert_allclose(
        exact.relaxation(t, 1.0, 3.0, 2.0), 2 * np.exp(-3 * t), rtol=1e-12, atol=1e-300
    )


@pytest.mark.parametrize("q", [0.3, 0.5, 0.8, 0.95])
def test_caputo2_sin_by_fractional_integration(q):
    # I^q [D^q D^q sin] = D^q sin - (D^q sin)(0) = D^q sin, checked by quadrature
    omega = 2.0
    for t in (0.5, 2.0, 5.0):
        val = scipy.integrate.quad(
            lambda s: exact.caputo2_sin(s, omega, q),
            0.0,
            t,
            weight="alg",
            wvar=(0.0, q - 1.0),
            epsabs=1e-13,
            epsrel=1e-11,
            limit=400,
        )[0] / math.gamma(q)
        assert val == pytest.approx(exact.caputo_sin(t, omega, q), rel=1e-8)


def test_caputo2_sin_singular_for_q_above_half():
    assert np.isinf(exact.caputo2_sin(0.0, 1.0, 0.8))
    assert exact.caputo2_sin(0.0, 1.0, 0.3) == 0.0
    t = 1e-8
    assert exact.caputo2_sin(t, 1.0, 0.8) == pytest.approx(
        t ** (1 - 1.6) / math.gamma(0.4), rel=1e-6
    )


def test_reference_series_of_the_paper():
    t = np.linspace(0, 20, 201)
    yd = exact.sine_series(t, (1.0, 1.0), (1.0, 2.0))
    np.testing.assert_allclose(yd, np.sin(t) + np.sin(2 * t))
    d = exact.caputo_sine_series(t, 0.9, (1.0, 1.0), (1.0, 2.0))
    np.testing.assert_allclose(d, exact.caputo_sin(t, 1.0, 0.9) + exact.caputo_sin(t, 2.0, 0.9))
    d2 = exact.caputo2_sine_series(t[1:], 0.9, (1.0, 1.0), (1.0, 2.0))
    assert d2.shape == (200,) and np.all(np.isfinite(d2))


def test_relaxation_and_dff_solution():
    assert exact.relaxation(0.0, 0.5, 10.0, 3.0) == pytest.approx(3.0)
    t = np.linspace(0, 1, 11)
    np.testing.assert_allclose(
        exact.dff_nonlinear_solution(t, 0.5), (t**4 - 1.5 * t**0.25) ** 2, atol=1e-14
    )
    # at the exact solution the forcing cancels: D^q y = 9/4 Γ(q+1) at t = 0
    assert exact.dff_nonlinear_rhs(0.0, np.zeros(1), 0.5)[0] == pytest.approx(
        2.25 * math.gamma(1.5)
    )


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: exact.relaxation(1.0, 1.2, 1.0), "q must be in (0, 1], got 1.2"),
        (lambda: exact.caputo_sin(-1.0, 1.0, 0.5), "t must be finite and >= 0"),
        (lambda: exact.mittag_leffler(1.0, -0.5), "alpha must be > 0, got -0.5"),
        (
            lambda: exact.caputo_sine_series(1.0, 0.5, (1.0,), (1.0, 2.0)),
            "amplitudes and omegas must be non-empty and of equal length, got 1 and 2",
        ),
    ],
)
def test_bad_input(call, message):
    with pytest.raises(ParameterError) as info:
        call()
    assert message in str(info.value)
