"""Tests of the Caputo stepper.

Theoretical orders used below (h = step):

* Smooth case, D^q y ∈ C²[0, T]: the fractional Adams PECE method converges with order
  min(2, 1 + q) uniformly on [0, T] (Diethelm, Ford, Freed 2004, "Detailed error analysis
  for a fractional Adams method", Numer. Algorithms 36, 31–52). The DFF 2002 nonlinear test
  problem is of this kind.
* Relaxation D^q y = -λ y: y = E_q(-λ t^q) = 1 - λ t^q/Γ(q+1) + ..., so D^q y = -λ y is only
  Hölder(q) at t = 0 and not C². The product-trapezoid quadrature of such an integrand has
  error O(h^(1+q)) at any fixed t > 0 (interpolation error O(h^q) on the first interval of
  length h, plus Σ h³ s^(q-2) = O(h^(1+q)) elsewhere), while near t = h it is O(h^(2q)); the
  reduction of the uniform order for D^q y ∉ C² is the case treated in DFF 2004 §3 (we did
  not have the paper's text at hand to quote its theorem). So we measure the max error on
  t ∈ [1, 20], away from the initial layer, and expect min(2, 1 + q): 1.5, 1.9, 2.0 for
  q = 0.5, 0.9, 1.0. (The max error over all of [0, 20] converges with about 2q.)
"""

import math

import numpy as np
import pytest

from slfm_mujoco.errors import Divergence, SlfmError
from slfm_mujoco.fractional import exact
from slfm_mujoco.fractional.caputo import (
    METHODS,
    CaputoResult,
    CaputoStepper,
    MixedStepper,
    caputo_solve,
)

# (q, λ) -> step sizes in the asymptotic range (λ h^q small enough)
RELAXATION_STEPS = {
    (0.5, 1.0): (0.01, 0.005),
    (0.5, 10.0): (2e-4, 1e-4),
    (0.9, 1.0): (0.01, 0.005),
    (0.9, 10.0): (1e-3, 5e-4),
    (1.0, 1.0): (0.01, 0.005),
    (1.0, 10.0): (1e-3, 5e-4),
}


def _order(errors):
    return math.log2(errors[0] / errors[1])


@pytest.mark.parametrize(("q", "lam"), list(RELAXATION_STEPS))
def test_relaxation_error_and_order(q, lam):
    errors = []
    for dt in RELAXATION_STEPS[(q, lam)]:
        res = caputo_solve(lambda t, y: -lam * y, (0.0, 20.0), [1.0], q, dt)
        stride = max(1, round(0.01 / dt))
        t = res.t[::stride]
        err = np.abs(res.y[0, ::stride] - exact.relaxation(t, q, lam))
        errors.append(err[t >= 1.0].max())
    expected = min(2.0, 1.0 + q)
    observed = _order(errors)
    assert errors[1] < 1e-4, f"error on [1, 20] = {errors[1]:.3g}"
    assert abs(observed - expected) <= 0.15, f"order {observed:.3f}, theory {expected}"


@pytest.mark.parametrize("q", [0.5, 0.9])
def test_dff_nonlinear_problem_order(q):
    # Diethelm, Ford, Freed 2002 §5 (also Garrappa 2018 survey): D^q y ∈ C², order 1 + q
    errors = []
    for n in (80, 160):
        res = caputo_solve(
            lambda t, y: exact.dff_nonlinear_rhs(t, y, q),
            (0.0, 1.0),
            [0.0],
            q,
            1.0 / n,
            method="full",
        )
        errors.append(np.abs(res.y[0] - exact.dff_nonlinear_solution(res.t, q)).max())
    assert errors[1] < 1e-3
    assert abs(_order(errors) - (1.0 + q)) <= 0.15, f"order {_order(errors):.3f}"


@pytest.mark.parametrize("q", [0.3, 0.7])
def test_dff_linear_problem(q):
    # DFF 2002 §5: D^q y = 2 t^(2-q)/Γ(3-q) - t^(1-q)/Γ(2-q) - y + t² - t, y = t² - t
    def fun(t, y):
        return (
            2 * t ** (2 - q) / math.gamma(3 - q) - t ** (1 - q) / math.gamma(2 - q) - y + t**2 - t
        )

    errors = []
    for n in (100, 200):
        res = caputo_solve(fun, (0.0, 1.0), [0.0], q, 1.0 / n)
        errors.append(np.abs(res.y[0] - (res.t**2 - res.t)).max())
    assert errors[1] < 5e-3
    # D^q y has a t^(1-q) term (not C²): convergence, at a reduced order
    assert _order(errors) > 0.9


@pytest.mark.parametrize("q", [0.5, 0.9])
def test_sine_tracking_problem(q):
    # D^q y = D^q sin(t) + sin(t) - y, y(0) = 0: y = sin t; uses the exact D^q sin
    def fun(t, y):
        return exact.caputo_sin(t, 1.0, q) + math.sin(t) - y

    res = caputo_solve(fun, (0.0, 10.0), [0.0], q, 0.005)
    err = np.abs(res.y[0] - np.sin(res.t))
    # D^q sin ~ t^(1-q) is not smooth at 0: the error is largest in the first steps
    assert err.max() < 5e-3 and err[res.t >= 1.0].max() < 1e-3


def _oscillator(q):
    a = np.array([[-0.1, 1.0, 0.0], [-1.0, -0.1, 0.0], [0.0, 0.5, -2.0]])

    def fun(t, y):
        return a @ y + np.array([math.sin(3 * t), 0.0, math.cos(t)])

    return fun


@pytest.mark.parametrize(
    "q",
    # 0.5 and 0.9 run by default in test_fast_matches_full_with_advance (the same stepper)
    [
        0.3,
        pytest.param(0.5, marks=pytest.mark.slow),
        pytest.param(0.9, marks=pytest.mark.slow),
        1.0,
    ],
)
def test_fast_matches_full_over_2e4_steps(q):
    fun = _oscillator(q)
    y0 = [1.0, 0.0, -0.5]
    full = caputo_solve(fun, (0.0, 20.0), y0, q, 1e-3, method="full")
    fast = caputo_solve(fun, (0.0, 20.0), y0, q, 1e-3, method="fast")
    assert full.y.shape == (3, 20001)
    rel = np.abs(fast.y - full.y).max() / np.abs(full.y).max()
    assert rel <= 1e-8, f"fast vs full: {rel:.3g}"


@pytest.mark.parametrize("q", [0.5, 0.9])
def test_fast_matches_full_with_advance(q):
    fun = _oscillator(q)
    steppers = [
        CaputoStepper(None, 0.0, [1.0, 0.0, -0.5], q, 1e-3, method=m, t_end=20.0)
        for m in ("full", "fast")
    ]
    ys = [[], []]
    for _ in range(20000):
        for k, st in enumerate(steppers):
            ys[k].append(st.advance(fun(st.t, st.y)))
    full, fast = np.array(ys[0]), np.array(ys[1])
    assert np.abs(fast - full).max() / np.abs(full).max() <= 1e-8


def test_q1_step_is_heun_and_advance_is_ab2():
    fun = _oscillator(1.0)
    h = 0.01
    y_heun = np.array([1.0, 0.0, -0.5])
    y_ab = y_heun.copy()
    f_prev = None
    for method in ("full", "fast"):
        pece = CaputoStepper(fun, 0.0, y_heun, 1.0, h, method=method, t_end=5.0)
        expl = CaputoStepper(None, 0.0, y_heun, 1.0, h, method=method, t_end=5.0)
        yh, ya, f_prev = y_heun.copy(), y_ab.copy(), None
        for n in range(500):
            t = n * h
            fh = fun(t, yh)
            yp = yh + h * fh
            yh = yh + h / 2 * (fh + fun(t + h, yp))
            fa = fun(t, ya)
            ya = ya + h * fa if f_prev is None else ya + h * (1.5 * fa - 0.5 * f_prev)
            f_prev = fa
            np.testing.assert_allclose(pece.step(), yh, rtol=0, atol=1e-12)
            np.testing.assert_allclose(expl.advance(fun(expl.t, expl.y)), ya, rtol=0, atol=1e-12)


@pytest.mark.parametrize("q", [0.5, 0.9])
def test_advance_order_on_smooth_problem(q):
    # explicit step: product trapezoid history + rectangle on the last interval, O(h^(1+q))
    errors = []
    for n in (160, 320):
        st = CaputoStepper(None, 0.0, [0.0], q, 1.0 / n, method="full")
        err = 0.0
        for _ in range(n):
            y = st.advance(exact.dff_nonlinear_rhs(st.t, st.y, q))
            err = max(err, abs(y[0] - exact.dff_nonlinear_solution(st.t, q)))
        errors.append(err)
    assert abs(_order(errors) - (1.0 + q)) <= 0.15, f"order {_order(errors):.3f}"


def test_stepper_state_copies_and_reset():
    st = CaputoStepper(lambda t, y: -y, 1.0, [2.0, 3.0], 0.7, 0.1, t_end=3.0)
    assert st.t == 1.0 and st.n_steps == 0
    y = st.y
    y[0] = 99.0
    assert st.y[0] == 2.0
    first = [st.step() for _ in range(5)]
    assert st.n_steps == 5 and st.t == pytest.approx(1.5) and st.nfev == 10
    st.reset()
    assert st.n_steps == 0 and st.t == 1.0 and np.array_equal(st.y, [2.0, 3.0])
    np.testing.assert_array_equal([st.step() for _ in range(5)], first)


def test_solve_result():
    res = caputo_solve(lambda t, y: -y, (0.0, 1.0), [1.0, 2.0], 0.5, 0.03)
    assert isinstance(res, CaputoResult)
    assert res.t[0] == 0.0 and res.t[-1] == pytest.approx(1.0)
    assert res.y.shape == (2, res.t.size) and res.dt <= 0.03
    np.testing.assert_allclose(res.y[1], 2 * res.y[0])
    assert res.n_modes > 0 and res.method == "fast"
    assert set(METHODS) == {"full", "fast"}


def _raises(call, message):
    with pytest.raises(SlfmError) as info:
        call()
    assert message in str(info.value), str(info.value)
    assert "\n" not in str(info.value)


def neg(t, y):
    return -y


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: caputo_solve(neg, (0, 1), [1.0], 1.5, 0.1), "q must be in (0, 1], got 1.5"),
        (lambda: caputo_solve(neg, (0, 1), [1.0], 0.0, 0.1), "q must be > 0, got 0"),
        (lambda: caputo_solve(neg, (0, 1), [1.0], -0.5, 0.1), "q must be > 0, got -0.5"),
        (lambda: caputo_solve(neg, (0, 1), [1.0], 0.5, 0.0), "dt must be > 0, got 0"),
        (lambda: caputo_solve(neg, (0, 1), [1.0], 0.5, -1e-3), "dt must be > 0, got -0.001"),
        (lambda: caputo_solve(neg, (0, 1), [np.nan], 0.5, 0.1), "y0 must be finite"),
        (lambda: caputo_solve(neg, (0, 1), [1.0, np.inf], 0.5, 0.1), "y0 must be finite"),
        (
            lambda: caputo_solve(lambda t, y: np.ones(3), (0, 1), [1.0, 2.0], 0.5, 0.1),
            "fun must return shape (2,), got (3,)",
        ),
        (
            lambda: caputo_solve(lambda t, y: y * np.inf, (0, 1), [1.0], 0.5, 0.1),
            "fun returned a non-finite value at t = 0",
        ),
        (
            lambda: caputo_solve(neg, (0, 1), [1.0], 0.5, 0.1, method="rk4"),
            "method must be one of 'full', 'fast', got 'rk4'",
        ),
        (
            lambda: caputo_solve(neg, (1, 0), [1.0], 0.5, 0.1),
            "t_span[1] must be > t_span[0] = 1, got 0",
        ),
        (
            lambda: caputo_solve(neg, (0, 1), [1.0], 0.5, 0.1, foo=1),
            "unknown option(s) ['foo']; allowed: tol, n_exact, block",
        ),
        (
            lambda: caputo_solve(neg, (0, 1), [1.0], 0.5, 0.1, n_exact=0),
            "n_exact must be an integer >= 1, got 0",
        ),
        (lambda: CaputoStepper(neg, 0.0, [1.0], 0.5, 0.1), "t_end is required for method"),
        (
            lambda: CaputoStepper(None, 0.0, [1.0], 0.5, 0.1, method="full").advance([1.0, 2.0]),
            "f_n must have shape (1,), got (2,)",
        ),
        (lambda: CaputoStepper(None, 0.0, [1.0], 0.5, 0.1, method="full").step(), "fun is None"),
    ],
)
def test_bad_input(call, message):
    _raises(call, message)


def test_fast_refuses_to_step_past_t_end():
    st = CaputoStepper(None, 0.0, [1.0], 0.5, 0.1, t_end=0.3)
    for _ in range(3):
        st.advance([0.0])
    _raises(lambda: st.advance([0.0]), "t_end = 0.3 reached")


def test_non_finite_derivative_is_a_divergence_not_bad_input():
    """A run whose derivative blows up has diverged (a result); its inputs were fine."""
    stepper = CaputoStepper(None, 0.0, [1.0], 0.5, 0.1, method="full", t_end=1.0)
    with pytest.raises(Divergence, match="non-finite derivative f_n at t = 0"):
        stepper.advance([np.inf])
    with pytest.raises(Divergence):
        caputo_solve(lambda t, y: y * np.inf, (0, 1), [1.0], 0.5, 0.1)


def test_mixed_stepper_relaxes_each_component_with_its_own_order():
    """D^{α_k} y_k = −λ y_k with α = (1, 0.6, 1, 0.85): y_k = E_{α_k}(−λ t^{α_k})."""
    orders, lam, h = np.array([1.0, 0.6, 1.0, 0.85]), 2.0, 1e-3
    st = MixedStepper(0.0, np.ones(4), orders, h, method="fast", t_end=5.0)
    assert len(st.groups) == 3
    for _ in range(4000):
        y = st.advance(-lam * st.y)
    exact_y = [float(exact.relaxation(4.0, q, lam)) for q in orders]
    assert y == pytest.approx(exact_y, rel=1e-4)
    assert y[1] > y[3] > y[0]  # the slow Mittag-Leffler tails: lower order decays slower


def test_mixed_stepper_of_one_order_is_the_caputo_stepper():
    fun = _oscillator(0.7)
    mixed = MixedStepper(0.0, [1.0, 0.0, -0.5], 0.7, 1e-3, method="fast", t_end=2.0)
    plain = CaputoStepper(None, 0.0, [1.0, 0.0, -0.5], 0.7, 1e-3, method="fast", t_end=2.0)
    for _ in range(1000):
        np.testing.assert_array_equal(
            mixed.advance(fun(0.0, mixed.y)), plain.advance(fun(0.0, plain.y))
        )


def _relax_mixed(orders, lam, h, t_end, solve):
    st = MixedStepper(0.0, np.ones(len(orders)), orders, h, method="fast", t_end=t_end + h)
    out = [st.y]
    for _ in range(round(t_end / h)):
        out.append(st.advance(-lam * st.y, solve))
        if not np.isfinite(out[-1]).all() or np.abs(out[-1]).max() > 1e6:
            break
    return np.array(out)


def test_linearly_implicit_step_is_stable_where_the_explicit_one_is_not():
    """D^α y = −λ y with λ h^α ≫ 1: bounded, and on the Mittag-Leffler tail E_α(−λ t^α)."""
    orders, lam, h = np.array([1.0, 0.6]), 3000.0, 1e-3  # λ h^α = 3, 47
    explicit = _relax_mixed(orders, lam, h, 0.5, None)
    assert np.abs(explicit).max() > 1e3  # the explicit step blows up
    implicit = _relax_mixed(orders, lam, h, 0.5, lambda d, c0: d / (1.0 + c0 * lam))
    assert implicit.shape[0] == 501 and np.abs(implicit).max() <= 1.0
    t = h * np.arange(501)
    assert np.abs(implicit[t >= 0.1, 0]).max() < 1e-12  # e^{-300} = 0 to rounding
    errors = []  # relative error on the tail ~ t^{-0.6}/(λ Γ(0.4)), far from 0
    for step in (h, h / 2):
        y = _relax_mixed(orders[1:], lam, step, 0.5, lambda d, c0: d / (1.0 + c0 * lam))
        t = step * np.arange(y.shape[0])
        late = t >= 0.1 - 1e-12
        errors.append(np.abs(y[late, 0] / exact.relaxation(t[late], 0.6, lam) - 1).max())
    assert errors[0] < 0.1
    assert _order(errors) > 1.6 - 0.3  # converging at about min(2, 1 + α) already


@pytest.mark.parametrize("q", [0.5, 0.9])
def test_linearly_implicit_step_converges_with_the_order_of_the_explicit_one(q):
    """Same order min(2, 1+q) as the explicit rule, against the Mittag-Leffler solution."""
    lam, errors = 10.0, []
    for h in RELAXATION_STEPS[(q, lam)]:
        y = _relax_mixed(np.array([q]), lam, h, 20.0, lambda d, c0: d / (1.0 + c0 * lam))
        t = h * np.arange(y.shape[0])
        stride = max(1, round(0.01 / h))
        err = np.abs(y[::stride, 0] - exact.relaxation(t[::stride], q, lam))
        errors.append(err[t[::stride] >= 1.0].max())
    assert errors[1] < 1e-4
    assert abs(_order(errors) - min(2.0, 1.0 + q)) <= 0.15
