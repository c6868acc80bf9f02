"""The fractional reduced model (eq. 9, corrected) against the matrix Mittag-Leffler solution."""

import numpy as np
import pytest
from scipy.linalg import expm

from slfm_mujoco.errors import ParameterError
from slfm_mujoco.fractional.caputo import caputo_solve
from slfm_mujoco.fractional.exact import mittag_leffler
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.reduced import fractional_model, integer_model
from slfm_mujoco.plant.reduced_plants import IntegerPlant

X0 = np.array([0.2, 0.1, 0.15, 0.05])


def _matrix_mittag_leffler_solution(a, q, t):
    """x(t) = E_q(A t^q) x0 for D^q x = A x (A diagonalizable: V diag(E_q(λ t^q)) V⁻¹)."""
    lam, vec = np.linalg.eig(a)
    return np.real(vec @ np.diag(mittag_leffler(lam * t**q, q)) @ np.linalg.inv(vec) @ X0)


def _max_error(model, q, dt, t_end=2.0):
    sol = caputo_solve(lambda t, x: model.dynamics(t, x, 0.0), (0.0, t_end), X0, q, dt)
    picks = range(1, sol.t.size, max(1, sol.t.size // 100))
    return max(
        np.abs(sol.y[:, k] - _matrix_mittag_leffler_solution(model.a, q, sol.t[k])).max()
        for k in picks
    )


def test_free_response_converges_to_matrix_mittag_leffler():
    """PECE order min(2, 1 + q) = 1.9 for q = 0.9 (FRACTIONAL.md); halving dt twice."""
    model = fractional_model(q=0.9)
    errors = [_max_error(model, 0.9, dt) for dt in (1e-3, 5e-4, 2.5e-4)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] < 1e-4
    np.testing.assert_allclose(orders, 1.9, atol=0.15)


def test_order_one_is_the_integer_model():
    frac, integer = fractional_model(q=1.0), integer_model()
    np.testing.assert_array_equal(frac.a, integer.a)
    sol = caputo_solve(lambda t, x: frac.dynamics(t, x, 0.0), (0.0, 1.0), X0, 1.0, 1e-4)
    np.testing.assert_allclose(sol.y[:, -1], expm(integer.a * 1.0) @ X0, atol=1e-6)


def test_x2_row_equals_printed_x3_plus_f2():
    """Eq. 9 prints D^q x2 = x3 + f2(x3), f2 = (ω2 − ω4 − 1) x3: the same −K_s/J_l x3."""
    p = PlantParams()
    a = fractional_model(p).a
    assert a[1, 2] == pytest.approx(1.0 + (p.omega2 - p.omega4 - 1.0))
    assert a[1, 2] == pytest.approx(-p.k_s / p.j_l)
    assert fractional_model(p).b[3] == pytest.approx(-p.omega3)  # physical sign, not eq. 9's


def test_order_out_of_range():
    with pytest.raises(ParameterError, match=r"^q must be in \(0, 1\], got 1.5$"):
        fractional_model(q=1.5)


def test_integer_plant_reset_clears_the_disturbance():
    params = PlantParams()
    plant = IntegerPlant(params, 1e-3)
    plant.set_disturbance(np.array([0.0, 5.0, 0.0, -3.0]))
    plant.step(10)
    plant.reset(X0)
    plant.step(100)
    fresh = IntegerPlant(params, 1e-3)
    fresh.reset(X0)
    fresh.step(100)
    np.testing.assert_array_equal(plant.x, fresh.x)
