import math

import numpy as np
import pytest
import scipy.integrate

from slfm_mujoco.errors import ParameterError
from slfm_mujoco.fractional import kernels

QS = [0.1, 0.5, 0.9, 1.0]


@pytest.mark.parametrize("q", QS)
def test_interval_weights_first_interval_and_q1(q):
    left, right = kernels.interval_weights(q, 5)
    assert left[0] == pytest.approx(q) and right[0] == pytest.approx(1.0)
    if q == 1.0:
        np.testing.assert_allclose(left, 1.0)
        np.testing.assert_allclose(right, 1.0)


@pytest.mark.parametrize("q", QS)
def test_interval_weights_series_matches_closed_form(q):
    # the series is used from ell = 64 on; compare with the closed form where it still holds
    left, right = kernels.interval_weights(q, 100)
    e = np.arange(100.0)
    d1 = (e + 1) ** (q + 1) - e ** (q + 1)
    d0 = (e + 1) ** q - e**q
    np.testing.assert_allclose(left, q * d1 - (q + 1) * e * d0, rtol=1e-9)
    np.testing.assert_allclose(right, (q + 1) * (e + 1) * d0 - q * d1, rtol=1e-9)


@pytest.mark.parametrize("q", QS)
def test_interval_weights_are_exact_integrals(q):
    # L̃_ℓ Γ(q+2)^-1 = ∫_ℓ^(ℓ+1) u^(q-1) (u - ℓ) du / Γ(q), checked by quadrature
    left, right = kernels.interval_weights(q, 200)
    for ell in (0, 3, 70, 199):
        lq = scipy.integrate.quad(lambda u, e=ell: u ** (q - 1) * (u - e), ell, ell + 1)[0]
        rq = scipy.integrate.quad(lambda u, e=ell: u ** (q - 1) * (e + 1 - u), ell, ell + 1)[0]
        scale = math.gamma(q + 2) / math.gamma(q)
        assert left[ell] == pytest.approx(scale * lq, rel=1e-9)
        assert right[ell] == pytest.approx(scale * rq, rel=1e-9)


@pytest.mark.parametrize("q", QS)
def test_trapezoid_weights_dff_formula_and_sums(q):
    n = 7
    a = kernels.trapezoid_weights(q, n)
    j = np.arange(1, n)
    ref = np.empty(n + 1)
    ref[0] = (n - 1) ** (q + 1) - (n - 1 - q) * n**q
    ref[1:n] = (n - j + 1) ** (q + 1) + (n - j - 1) ** (q + 1) - 2 * (n - j) ** (q + 1)
    ref[n] = 1.0
    np.testing.assert_allclose(a, ref, rtol=1e-12)
    # exact for f = 1 and f = s: ∫ k(t_n - s) ds = t^q/Γ(q+1), ∫ k s ds = t^(q+1)/Γ(q+2)
    n = 5000
    a = kernels.trapezoid_weights(q, n)
    assert a.sum() == pytest.approx((q + 1) * n**q, rel=1e-12)
    assert a @ np.arange(n + 1.0) == pytest.approx(n ** (q + 1), rel=1e-11)


@pytest.mark.parametrize("q", QS)
def test_rectangle_weights_sum(q):
    b = kernels.rectangle_weights(q, 1000)
    assert b.sum() == pytest.approx(1000**q, rel=1e-12)
    assert b[-1] == 1.0


@pytest.mark.parametrize("q", [0.1, 0.5, 0.9, 0.99])
@pytest.mark.parametrize("tol", [1e-6, 1e-10, 1e-12])
def test_soe_kernel_reaches_tol(q, tol):
    s, w = kernels.soe_kernel(q, 0.032, 20.0, tol)
    assert kernels.soe_relative_error(q, s, w, 0.032, 20.0) <= tol
    # independent check on points between those of the construction grid
    t = np.linspace(0.032, 20.0, 3001)[1:]
    approx = (w[:, None] * np.exp(-np.outer(s, t))).sum(axis=0)
    exact = t ** (q - 1) / math.gamma(q)
    assert np.max(np.abs(approx - exact) / exact) <= 2 * tol
    assert np.all(s >= 0) and np.all(w > 0) and s.size < 120


def test_soe_kernel_q1_is_constant_mode():
    s, w = kernels.soe_kernel(1.0, 0.01, 5.0)
    np.testing.assert_array_equal(s, [0.0])
    np.testing.assert_array_equal(w, [1.0])


def test_soe_modes_grow_slowly_with_horizon():
    n = [kernels.soe_kernel(0.5, 0.032, t_max)[0].size for t_max in (2.0, 20.0, 200.0)]
    assert n[0] < n[1] < n[2] < 3 * n[0]


@pytest.mark.parametrize("z", [0.0, 1e-9, 1e-3, 0.4999, 0.5, 2.0, 50.0])
def test_soe_interval_coefficients(z):
    phi_l, phi_r = kernels.soe_interval_coefficients(np.array([z]))
    ql = scipy.integrate.quad(lambda v: v * math.exp(-z * v), 0, 1, epsabs=0, epsrel=1e-13)[0]
    qr = scipy.integrate.quad(lambda v: (1 - v) * math.exp(-z * v), 0, 1, epsabs=0, epsrel=1e-13)[0]
    assert phi_l[0] == pytest.approx(ql, rel=1e-13)
    assert phi_r[0] == pytest.approx(qr, rel=1e-13)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: kernels.interval_weights(1.5, 3), "q must be in (0, 1], got 1.5"),
        (lambda: kernels.interval_weights(0.0, 3), "q must be > 0, got 0"),
        (lambda: kernels.interval_weights(0.5, 0), "n must be >= 1, got 0"),
        (lambda: kernels.soe_kernel(0.5, 1.0, 0.5), "t_max must be > delta = 1, got 0.5"),
        (lambda: kernels.soe_kernel(0.5, 0.1, 1.0, 1e-16), "tol must be in [1e-13, 1e-2]"),
        (lambda: kernels.soe_kernel(0.5, -0.1, 1.0), "delta must be > 0, got -0.1"),
    ],
)
def test_bad_input(call, message):
    with pytest.raises(ParameterError) as info:
        call()
    assert message in str(info.value)
    assert "\n" not in str(info.value)
