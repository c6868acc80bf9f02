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
F_c        ``friction``     hub's Coulomb (sliding) friction    N·m
F_s        ``breakaway``    hub's static friction; the hub      N·m
                            sticks while the drive is below
                            max(F_c, F_s) (``plant/friction.py``)
τ_b        ``hub_bias``     a constant torque on the hub (a     N·m
                            cable's pull, an amplifier offset)
ω1..ω4     properties   B_eq/J_eq, K_s/J_eq, 1/J_eq,
                        K_s(J_l+J_eq)/(J_l J_eq)                (eq. 7)
=========  ===========  ======================================  ==========
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from slfm_mujoco.schema import Field, check_table

INTEGRATOR_NAMES = ("euler", "rk4", "implicit", "implicitfast")
"""MuJoCo's integrators by name (``simulation.integrator``), here so that a scenario is
checked without importing MuJoCo; :data:`slfm_mujoco.plant.model.INTEGRATORS` maps them to
MuJoCo's enum."""

PLANT_FIELDS: dict[str, Field] = {
    "b_eq": Field(float, 0.6153, range=(0.0, 1e4), doc="B_eq, hub damping [N·m·s/rad]"),
    "j_eq": Field(float, 0.0156, range=(1e-8, 1e3), doc="J_eq, hub inertia [kg·m²]"),
    "j_l": Field(float, 0.0312, range=(1e-8, 1e3), doc="J_l, link inertia [kg·m²]"),
    "k_s": Field(float, 7.7886, range=(1e-6, 1e6), doc="K_s, link stiffness [N·m/rad]"),
    "link_length": Field(float, 0.5, range=(1e-3, 100.0), doc="L, link length [m]"),
    "friction": Field(
        float, 0.0, range=(0.0, 1e4), doc="F_c, hub's Coulomb (sliding) friction [N·m]"
    ),
    "breakaway": Field(
        float, 0.0, range=(0.0, 1e4), doc="F_s, hub's static breakaway friction [N·m]"
    ),
    "hub_bias": Field(float, 0.0, range=(-1e4, 1e4), doc="τ_b, a constant torque on the hub [N·m]"),
}
"""The checks of :class:`PlantParams`. The ranges are sanity bounds, each several orders of
magnitude around a laboratory link (Table 1: J ~ 0.02 kg·m², K_s ~ 8 N·m/rad, L ~ 0.5 m),
so that no value overflows the model (1e308) or makes it singular (1e-300). Inside them a
run that diverges is a result, not an input error."""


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
    friction: float = 0.0
    """F_c, the hub's Coulomb friction while it slides [N·m] (not in Table 1: 0)."""
    breakaway: float = 0.0
    """F_s, the hub's static friction [N·m]: at rest it sticks while the torque driving it
    is at most max(F_c, F_s) (0: the same as F_c). ``plant/friction.py`` has the law."""
    hub_bias: float = 0.0
    """τ_b, a constant torque on the hub [N·m] (not in Table 1: 0): what makes a real hub's
    stops asymmetric (a cable's pull, an amplifier's offset times C1)."""

    def __post_init__(self) -> None:
        for name, field in PLANT_FIELDS.items():
            object.__setattr__(self, name, field.check(name, getattr(self, name)))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> PlantParams:
        """Build from a mapping, rejecting unknown names with the list of known ones."""
        return cls(**check_table("", values, PLANT_FIELDS, fill_defaults=False))

    def replace(self, **changes: Any) -> PlantParams:
        """Return a copy with some fields changed (validated again)."""
        return PlantParams.from_mapping({**dataclasses.asdict(self), **changes})

    @property
    def has_friction(self) -> bool:
        """True when the hub has dry friction (F_c or F_s above 0)."""
        return self.friction > 0.0 or self.breakaway > 0.0

    @property
    def hub_load(self) -> bool:
        """True when the hub has dry friction or a bias torque (``plant/friction.py``)."""
        return self.has_friction or self.hub_bias != 0.0

    @property
    def static_friction(self) -> float:
        """max(F_c, F_s) [N·m]: the largest torque a resting hub holds."""
        return max(self.friction, self.breakaway)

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
