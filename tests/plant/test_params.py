"""Parameter validation: a one-line error naming the field and the allowed range."""

import math

import pytest

from slfm_mujoco.errors import ParameterError
from slfm_mujoco.plant.params import PLANT_FIELDS, PlantParams


@pytest.mark.parametrize("field", ["j_eq", "j_l", "k_s", "link_length"])
@pytest.mark.parametrize("value", [0.0, -1.0, 1e308, 1e-300])
def test_positive_fields_have_sane_ranges(field, value):
    lo, hi = PLANT_FIELDS[field].range
    with pytest.raises(ParameterError) as info:
        PlantParams(**{field: value})
    assert str(info.value) == f"{field} must be a number in [{lo:g}, {hi:g}], got {value!r}"


def test_damping_may_be_zero_not_negative():
    assert PlantParams(b_eq=0.0).b_eq == 0.0
    with pytest.raises(ParameterError, match=r"^b_eq must be a number in \[0, 10000\], got -0.1$"):
        PlantParams(b_eq=-0.1)


@pytest.mark.parametrize("value", [math.nan, math.inf, "abc", None, True])
def test_not_a_finite_number(value):
    with pytest.raises(ParameterError, match=r"^k_s must be a number in \[1e-06, 1e\+06\], got "):
        PlantParams(k_s=value)


def test_full_precision_in_errors():
    with pytest.raises(ParameterError, match=r"got 1000.0000001$"):
        PlantParams(j_l=1000.0000001)


def test_unknown_name():
    with pytest.raises(ParameterError) as info:
        PlantParams.from_mapping({"K_s": 1.0})
    msg = str(info.value)
    assert "\n" not in msg and "'K_s'" in msg and "k_s" in msg


def test_derived_frequencies_eq7():
    p = PlantParams()
    assert p.omega1 == pytest.approx(0.6153 / 0.0156)
    assert p.omega4 - p.omega2 == pytest.approx(p.k_s / p.j_l)  # ω4 − ω2 = K_s/J_l
