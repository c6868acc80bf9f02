"""Parameter validation: a one-line error naming the field and the allowed range."""

import math

import pytest

from slfm_mujoco.errors import ParameterError
from slfm_mujoco.plant.params import PlantParams


@pytest.mark.parametrize("field", ["j_eq", "j_l", "k_s", "link_length"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_positive_fields(field, value):
    with pytest.raises(ParameterError) as info:
        PlantParams(**{field: value})
    assert str(info.value) == f"{field} must be > 0, got {value:g}"


def test_damping_may_be_zero_not_negative():
    assert PlantParams(b_eq=0.0).b_eq == 0.0
    with pytest.raises(ParameterError, match=r"^b_eq must be >= 0, got -0.1$"):
        PlantParams(b_eq=-0.1)


@pytest.mark.parametrize("value", [math.nan, math.inf, "abc", None])
def test_non_finite(value):
    with pytest.raises(ParameterError, match=r"^k_s must be a finite number"):
        PlantParams(k_s=value)


def test_unknown_name():
    with pytest.raises(ParameterError) as info:
        PlantParams.from_mapping({"K_s": 1.0})
    msg = str(info.value)
    assert "\n" not in msg and "'K_s'" in msg and "k_s" in msg


def test_derived_frequencies_eq7():
    p = PlantParams()
    assert p.omega1 == pytest.approx(0.6153 / 0.0156)
    assert p.omega4 - p.omega2 == pytest.approx(p.k_s / p.j_l)  # ω4 − ω2 = K_s/J_l
