"""Plant parameters: the one source of truth for the MJCF model and the reduced models.

Notation as in the paper (Liu, Lai, Dian 2026, Table 1 and eqs. 6-7):

=========  ===========  ======================================  ==========
symbol     field        meaning                                 unit
=========  ===========  ======================================  ==========
B_eq       ``b_eq``     viscous damping of the hub              N·m·s/rad
J_eq       ``j_eq``     hub (motor + gear) inertia              kg·m²
J_l        ``j_l``      link inertia about the hub axis         kg·m²
K_s        ``k_s``      link stiffness (tip deflection)         N·m/rad
L          ``link_length``  link length, for drawing only       m
ω1..ω4     properties   B_eq/J_eq, K_s/J_eq, 1/J_eq,
                        K_s(J_l+J_eq)/(J_l J_eq)                (eq. 7)
=========  ===========  ======================================  ==========
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from slfm_mujoco.checks import check_nonnegative, check_positive
from slfm_mujoco.errors import ParameterError


@dataclasses.dataclass(frozen=True)
class PlantParams:
    """Lumped SLFM plant (Table 1 defaults). Validated on construction."""

    b_eq: float = 0.6153
    """B_eq, hub viscous damping [N·m·s/rad] (Table 1 prints the unit as N·m)."""
    j_eq: float = 0.0156
    """J_eq, hub inertia about the vertical axis [kg·m²]."""
    j_l: float = 0.0312
    """J_l, link inertia about the hub axis [kg·m²]."""
    k_s: float = 7.7886
    """K_s, link stiffness [N·m/rad]."""
    link_length: float = 0.5
    """L, link length [m]; only sets where the tip is drawn (not in Table 1)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "b_eq", check_nonnegative("b_eq", self.b_eq))
        for name in ("j_eq", "j_l", "k_s", "link_length"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> PlantParams:
        """Build from a mapping, rejecting unknown names with the list of known ones."""
        known = [f.name for f in dataclasses.fields(cls)]
        for key in values:
            if key not in known:
                raise ParameterError(
                    f"unknown plant parameter {key!r}; allowed: {', '.join(known)}"
                )
        return cls(**dict(values))

    def replace(self, **changes: Any) -> PlantParams:
        """Return a copy with some fields changed (validated again)."""
        return PlantParams.from_mapping({**dataclasses.asdict(self), **changes})

    @property
    def omega1(self) -> float:
        """ω1 = B_eq/J_eq [1/s] (eq. 7)."""
        return self.b_eq / self.j_eq

    @property
    def omega2(self) -> float:
        """ω2 = K_s/J_eq [1/s²] (eq. 7)."""
        return self.k_s / self.j_eq

    @property
    def omega3(self) -> float:
        """ω3 = 1/J_eq [1/(kg·m²)] (eq. 7)."""
        return 1.0 / self.j_eq

    @property
    def omega4(self) -> float:
        """ω4 = K_s (J_l + J_eq)/(J_l J_eq) [1/s²] (eq. 7)."""
        return self.k_s * (self.j_l + self.j_eq) / (self.j_l * self.j_eq)

    @property
    def drift_row(self) -> tuple[float, float, float, float]:
        """(0, ω1, −ω4, −ω1): the drift f4(x) = ω1(x2 − x4) − ω4 x3 as a row (eq. 7-8)."""
        return (0.0, self.omega1, -self.omega4, -self.omega1)

    def f4(self, x: Any) -> float:
        """The drift of the fourth state, ω1(x2 − x4) − ω4 x3 [rad/s²] (eq. 7)."""
        return self.omega1 * (x[1] - x[3]) - self.omega4 * x[2]

    @property
    def link_gain(self) -> float:
        """K_s/J_l [1/s²]: ẋ2 = −(K_s/J_l) x3, the true virtual-control gain (eq. 8)."""
        return self.k_s / self.j_l
