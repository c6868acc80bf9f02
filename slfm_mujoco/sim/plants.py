"""The plant registry: each ``--plant`` kind built from a scenario.

Every plant offers the interface :class:`~slfm_mujoco.plant.interface.Plant`:
``timestep``, ``time``, ``reset(x0)``, ``set_torque(u)``, ``set_disturbance(d)``,
``step(n)``, ``x``, ``qpos``, ``warnings()``, and ``engine_arrays()``, ``engine_sync(steps)``
for the compiled loop, which steps every run.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.plugins import load_entry_points

if TYPE_CHECKING:  # the plants load with the first one built: MuJoCo, scipy, numba
    from slfm_mujoco.plant.beam import BeamPlant
    from slfm_mujoco.plant.mujoco_plant import MujocoPlant
    from slfm_mujoco.plant.reduced_plants import FractionalPlant, IntegerPlant
    from slfm_mujoco.scenario.scenario import Scenario


def _mujoco(scenario: Scenario) -> MujocoPlant:
    from slfm_mujoco.plant.mujoco_plant import MujocoPlant

    sim = scenario.simulation
    return MujocoPlant(scenario.plant, timestep=sim.dt, integrator=sim.integrator, rig=scenario.rig)


def _integer(scenario: Scenario) -> IntegerPlant:
    from slfm_mujoco.plant.reduced_plants import IntegerPlant

    return IntegerPlant(scenario.plant, scenario.simulation.dt)


def _fractional(scenario: Scenario) -> FractionalPlant:
    from slfm_mujoco.plant.reduced_plants import FractionalPlant

    sim = scenario.simulation
    return FractionalPlant(scenario.plant, scenario.q, sim.dt, sim.t_end, sim.method)


def _beam(scenario: Scenario, segments: int | None = None) -> BeamPlant:
    # The scenario's dt unless it is above the beam's default stable step for N (BEAM.md);
    # then that step, with a warning naming it.
    # A damped beam (rig.link_damping > 0) is integrated by implicitfast: its stiffness-
    # proportional hinge damping makes the high modes stiff, which MuJoCo's implicit
    # integrators treat implicitly (BEAM.md, "Structural damping").
    from slfm_mujoco.plant.beam import BeamPlant, check_segments, default_timestep

    sim, rig = scenario.simulation, scenario.rig
    integrator = "implicitfast" if rig.link_damping > 0 else sim.integrator
    n = check_segments(10 if segments is None else segments)
    stable = default_timestep(n, plant_params=scenario.plant, integrator=integrator, rig=rig)
    dt = sim.dt
    if dt > stable:
        warnings.warn(
            f"simulation.dt = {dt:g} s is above the stable step of the {n}-segment "
            f"beam ({stable:g} s, BEAM.md); using {stable:g} s",
            stacklevel=2,
        )
        dt = stable
    substeps = sim.control_period / dt
    if abs(substeps - round(substeps)) > 1e-9 * substeps:
        raise SlfmError(
            f"beam step {dt:g} s does not divide the control period {sim.control_period:g} s"
        )
    return BeamPlant(scenario.plant, segments=n, timestep=dt, integrator=integrator, rig=rig)


PLANTS: dict[str, Callable[..., Any]] = {
    "mujoco": _mujoco,
    "fractional": _fractional,
    "integer": _integer,
    "beam": _beam,
}
"""Plant factories by name (``--plant``): ``factory(scenario) -> plant``; the beam's also
takes ``segments``. :func:`plants` adds the ``slfm_mujoco.plants`` entry points."""

ENTRY_POINT_GROUP = "slfm_mujoco.plants"

_loaded_entry_points = False


def register_plant(name: str, factory: Callable[[Scenario], Any]) -> None:
    """Add a plant kind: ``factory(scenario)`` returns an object with the interface above.

    The compiled loop steps it through ``engine_arrays()``: in practice a ``MujocoPlant``
    or ``BeamPlant`` on the package's own model.
    """
    if not callable(factory):
        raise SlfmError(f"plant {name!r}: the factory must be callable, got {factory!r}")
    PLANTS[name] = factory


def plants() -> dict[str, Callable[..., Any]]:
    """Every plant kind, the ``slfm_mujoco.plants`` entry points included (loaded once)."""
    global _loaded_entry_points
    if not _loaded_entry_points:
        _loaded_entry_points = True
        load_entry_points(ENTRY_POINT_GROUP, PLANTS, register_plant, "plant")
    return PLANTS


def check_plant(kind: str) -> None:
    """A one-line error unless ``kind`` is a registered plant (before anything is built)."""
    registry = plants()
    if kind not in registry:
        raise SlfmError(f"unknown plant {kind!r}; choose from {', '.join(registry)}")


def make_plant(kind: str, scenario: Scenario, segments: int | None = None):
    """Build the plant ``kind`` for ``scenario``."""
    check_plant(kind)
    registry = plants()
    rig = scenario.rig
    if kind not in ("mujoco", "beam") and (rig.actuator != "ideal" or rig.link_damping):
        raise SlfmError(
            f"rig.actuator = {rig.actuator!r} and rig.link_damping = "
            f"{rig.link_damping:g} need a MuJoCo plant (mujoco or beam), not "
            f"{kind!r}; the reduced plants have only the ideal actuator and B_l = 0"
        )
    if kind == "beam":
        return _beam(scenario, segments)
    if segments is not None:
        raise SlfmError(f"segments applies to the beam plant only, not to {kind!r}")
    return registry[kind](scenario)
