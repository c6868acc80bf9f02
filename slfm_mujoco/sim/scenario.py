"""Scenarios: the paper's tables (and the tuned ones) as TOML data, with overrides.

A scenario names everything a run needs except the plant kind and the controller: plant
parameters, reference, initial state, constraints k_ci(t), time steps, and one table of
gains per controller. Built-in scenarios live in ``slfm_mujoco/sim/scenarios/NAME.toml``;
``load_scenario`` also takes a path. Overrides use dotted keys, ``proposed.c=[1,2,3,4]``
or ``plant.k_s=5``; an unknown key is an error that lists the known ones.

The truth and the model are apart: ``[plant]`` is the physics, ``[model]`` the parameters
the controllers believe. ``[model]`` starts as a copy of the file's own ``[plant]`` (after
``extends``, before any override), and a ``[model]`` table in the file changes single
entries of that copy. So ``plant.k_s=5`` changes the physics only, ``model.k_s=5`` the
controllers' knowledge only, and a study that varies ``plant.*`` keeps a nominal model.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any

from slfm_mujoco.checks import check_finite, check_positive
from slfm_mujoco.control import controllers
from slfm_mujoco.control.base import Task
from slfm_mujoco.control.reference import Constraints, Reference
from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.sim.metrics import SETTLE_TIME

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"


def builtin_scenarios() -> list[str]:
    """Names of the packaged scenarios."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


@dataclasses.dataclass(frozen=True)
class Simulation:
    """Clocks and numerics of a run."""

    t_end: float = 20.0
    """Run length [s]."""
    dt: float = 1e-4
    """Physics step [s]."""
    control_period: float = 1e-3
    """Controller update period [s]; an integer multiple of ``dt`` (zero-order hold)."""
    integrator: str = "rk4"
    """MuJoCo integrator."""
    method: str = "fast"
    """Fractional stepping: ``fast`` (compressed memory) or ``full``."""
    settle: float | None = None
    """Start of the settled window of the ``*_after_settle`` metrics [s]; None: 2 s, or
    half the run when the run is 4 s or shorter (so the window always holds samples)."""

    def __post_init__(self) -> None:
        for name in ("t_end", "dt", "control_period"):
            check_positive(f"simulation.{name}", getattr(self, name))
        ratio = self.control_period / self.dt
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ParameterError(
                f"simulation.control_period ({self.control_period:g} s) must be an integer "
                f"multiple of simulation.dt ({self.dt:g} s)"
            )
        if self.method not in ("fast", "full"):
            raise ParameterError(f"simulation.method must be 'fast' or 'full', got {self.method!r}")
        if self.settle is not None:
            last = (self.n_control - 1) * self.control_period
            check_finite("simulation.settle", self.settle)
            if not 0 <= self.settle <= last:
                raise ParameterError(f"simulation.settle (--settle) must be in [0, {last:g}] s "
                                     f"to leave samples in a {self.t_end:g} s run, got "
                                     f"{self.settle:g}")

    @property
    def settle_time(self) -> float:
        """The settled window's start [s]: ``settle``, or its default."""
        if self.settle is not None:
            return float(self.settle)
        return SETTLE_TIME if self.t_end > 2 * SETTLE_TIME else 0.5 * self.t_end

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return int(round(self.control_period / self.dt))

    @property
    def n_control(self) -> int:
        """Number of control updates in the run."""
        return int(math.floor(self.t_end / self.control_period + 1e-9))


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A complete, validated run description."""

    name: str
    description: str
    plant: PlantParams
    """The physics: parameters of the simulated plant."""
    q: float
    """Order of the fractional reduced plant, 0 < q <= 1."""
    disturbance: bool
    reference: Reference
    x0: tuple[float, float, float, float]
    constraints: Constraints
    simulation: Simulation
    controllers: dict[str, dict[str, Any]]
    """Raw gain tables per controller; each controller validates its own."""
    raw: dict[str, Any]
    """The merged TOML tables, for the record."""
    paper: dict[str, Any] = dataclasses.field(default_factory=dict)
    """What the paper reports for this scenario (``[paper]`` table), for comparison only."""
    model: PlantParams | None = None
    """The controllers' plant parameters (``[model]``); None means the same as ``plant``."""

    def __post_init__(self) -> None:
        if not 0 < self.q <= 1:
            raise ParameterError(f"plant.q must be in (0, 1], got {self.q:g}")
        if len(self.x0) != 4:
            raise ParameterError(f"initial.x0 needs 4 values, got {len(self.x0)}")
        kc0 = self.constraints.kc(0.0)
        for i, (xi, k) in enumerate(zip(self.x0, kc0, strict=True), start=1):
            check_finite(f"initial.x0[{i}]", xi)
            if abs(xi) >= k:
                raise ParameterError(
                    f"initial.x0[{i}] = {xi:g} is outside its constraint |x{i}(0)| < k_c{i}(0) "
                    f"= {k:g}"
                )
        if self.model is None:
            object.__setattr__(self, "model", self.plant)

    def plant_order(self, plant: str) -> float:
        """Caputo order of a plant kind: q for ``fractional``, 1 for every other plant."""
        return self.q if plant == "fractional" else 1.0

    def task(self, plant: str = "mujoco") -> Task:
        """What a controller running on ``plant`` is given (its model, target and clock).

        ``Task.plant`` is the scenario's ``model``, not the physics ``plant``.
        """
        sim = self.simulation
        return Task(plant=self.model, reference=self.reference, constraints=self.constraints,
                    control_period=sim.control_period, t_end=sim.t_end, method=sim.method,
                    plant_order=self.plant_order(plant))


_SECTIONS = ("plant", "model", "reference", "initial", "constraints", "simulation")
_PLANT_ONLY = ("q", "disturbance")
"""``[plant]`` keys that describe the simulated plant only, not the controllers' model."""
_TOP = ("name", "description", "paper")


def _read_toml(name_or_path: str | Path) -> dict[str, Any]:
    path = Path(name_or_path)
    if path.suffix != ".toml":
        candidate = SCENARIO_DIR / f"{name_or_path}.toml"
        if not candidate.is_file():
            raise SlfmError(f"unknown scenario {str(name_or_path)!r}; built-in: "
                            f"{', '.join(builtin_scenarios())} (or a path to a .toml file)")
        path = candidate
    if not path.is_file():
        raise SlfmError(f"scenario file {str(path)!r} does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SlfmError(f"cannot parse scenario {str(path)!r}: {exc}") from None
    # A file without a name is called after itself, not after the scenario it extends.
    data.setdefault("name", path.stem)
    base = data.pop("extends", None)
    if base is not None:
        merged = _read_toml(base)
        _merge(merged, data)
        return merged
    return data


def _merge(into: dict[str, Any], new: dict[str, Any]) -> None:
    for key, value in new.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = copy.deepcopy(value)


def _apply_override(data: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    if len(parts) == 2 and parts[0] not in data and parts[0] in controllers():
        data[parts[0]] = {}  # a registered controller's table may be left out of the file
    if parts[:1] == ["simulation"] and isinstance(data.get("simulation"), dict):
        # Every field of Simulation may be set, even one the file leaves at its default.
        for field in dataclasses.fields(Simulation):
            if len(parts) == 2 and parts[1] == field.name:
                data["simulation"].setdefault(field.name, field.default)
    node = data
    for depth, part in enumerate(parts[:-1]):
        if part not in node or not isinstance(node[part], dict):
            known = sorted(k for k, v in node.items() if isinstance(v, dict))
            table = ".".join(parts[: depth + 1])
            raise SlfmError(f"unknown scenario key {key!r}: no table {table!r}; "
                            f"tables: {', '.join(known)}")
        node = node[part]
    # Controller tables are validated by their controller, which knows every gain name.
    if parts[-1] not in node and (len(parts) != 2 or parts[0] in _SECTIONS):
        raise SlfmError(f"unknown scenario key {key!r}; known in this table: "
                        f"{', '.join(sorted(node))}")
    node[parts[-1]] = value


def _with_model(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` with ``[model]`` = the file's ``[plant]`` (less q, disturbance) + ``[model]``."""
    plant = {k: v for k, v in data.get("plant", {}).items() if k not in _PLANT_ONLY}
    data["model"] = {**copy.deepcopy(plant), **data.get("model", {})}
    return data


def load_scenario(name_or_path: str | Path, overrides: dict[str, Any] | None = None) -> Scenario:
    """Read a built-in scenario by name or a TOML file, apply dotted-key overrides, validate."""
    data = _with_model(_read_toml(name_or_path))
    for key, value in (overrides or {}).items():
        _apply_override(data, key, value)
    return scenario_from_dict(data)


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Validate merged TOML tables into a :class:`Scenario`."""
    for key in data:
        if key not in _SECTIONS + _TOP and not isinstance(data[key], dict):
            raise SlfmError(f"unknown top-level scenario key {key!r}")
    try:
        plant_table = dict(data["plant"])
        q = plant_table.pop("q", 1.0)
        disturbance = bool(plant_table.pop("disturbance", False))
        plant = PlantParams.from_mapping(plant_table)
        model = PlantParams.from_mapping(data["model"]) if "model" in data else plant
        ref = Reference(tuple(data["reference"]["amplitudes"]),
                        tuple(data["reference"]["frequencies"]))
        x0 = tuple(float(v) for v in data["initial"]["x0"])
        constraints = Constraints(**{k: tuple(v) if isinstance(v, list) else v
                                     for k, v in data["constraints"].items()})
        simulation = Simulation(**data["simulation"])
    except KeyError as exc:
        raise SlfmError(f"scenario is missing {exc.args[0]!r}") from None
    except TypeError as exc:
        raise SlfmError(f"bad scenario table: {exc}") from None
    controllers = {k: v for k, v in data.items() if k not in _SECTIONS + _TOP}
    return Scenario(
        name=str(data.get("name", "custom")),
        description=str(data.get("description", "")),
        plant=plant,
        q=check_positive("plant.q", q),
        disturbance=disturbance,
        reference=ref,
        x0=x0,
        constraints=constraints,
        simulation=simulation,
        controllers=controllers,
        raw=copy.deepcopy(data),
        paper=dict(data.get("paper", {})),
        model=model,
    )
