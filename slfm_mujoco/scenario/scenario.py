"""Scenarios: the paper's tables (and the tuned ones) as TOML data, with overrides.

A scenario names everything a run needs except the plant kind and the controller: plant
parameters, reference, initial state, constraints k_ci(t), disturbance d(t), time steps,
and one table of gains per controller. Built-in scenarios live in
``slfm_mujoco/scenario/scenarios/NAME.toml``; :func:`load_scenario` also takes a path.

Every table is declared in :data:`~slfm_mujoco.scenario.tables.TABLES` (a
:class:`~slfm_mujoco.schema.Field` per key)
and checked by one layer, :mod:`slfm_mujoco.schema`: types, vector lengths, ranges,
unknown tables and keys (with "did you mean"). A controller's table is declared by its
gains dataclass. Another module adds a table with
:func:`~slfm_mujoco.scenario.tables.register_table`; its checked
values are in :attr:`Scenario.tables`.

``extends = "NAME"`` or ``extends = "PATH.toml"`` starts from another scenario (a path is
relative to the file that names it); tables merge key by key. Overrides use dotted keys,
``proposed.c=[1,2,3,4]`` or ``plant.k_s=5``, and are checked like the file.

The truth and the model are apart: ``[plant]`` is the physics, ``[model]`` the parameters
the controllers believe. ``[model]`` starts as a copy of the file's own ``[plant]`` (after
``extends``, before any override), and a ``[model]`` table in the file changes single
entries of that copy. So ``plant.k_s=5`` changes the physics only, ``model.k_s=5`` the
controllers' knowledge only, and a study that varies ``plant.*`` keeps a nominal model.

Checks across tables: the initial state and the reference stay inside the constraints
(|x_i(0)| < k_ci(0); |y_d(t)| < k_c1(t) and |ẏ_d(t)| < k_c2(t) on the run, since tracking
needs x1 ≈ y_d and x2 ≈ ẏ_d), the reference is below the controller's Nyquist frequency,
and the run fits its budgets (:mod:`slfm_mujoco.scenario.simulation`). The one TOML writer is
:mod:`slfm_mujoco.scenario.scenario_toml`.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from slfm_mujoco.control import CONTROLLERS, controllers, resolve_alias
from slfm_mujoco.control.base import PLANT_ORDER_WORD, Task, parse_gains
from slfm_mujoco.control.reference import Constraints, Reference
from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.plant.params import PLANT_FIELDS, PlantParams
from slfm_mujoco.plant.reduced import Disturbance
from slfm_mujoco.plant.rig import RigParams
from slfm_mujoco.scenario.simulation import Simulation
from slfm_mujoco.scenario.tables import (
    FREE_TABLES,
    TABLES,
    TOP_KEYS,
    controller_fields,
    is_order,
    known_tables,
    table_fields,
)
from slfm_mujoco.schema import check_table, fmt, unknown_key, unknown_name

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"


def builtin_scenarios() -> list[str]:
    """Names of the packaged scenarios."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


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
    """Whether d(t) acts (``plant.disturbance``)."""
    reference: Reference
    x0: tuple[float, float, float, float]
    constraints: Constraints
    simulation: Simulation
    controllers: dict[str, dict[str, Any]]
    """Type-checked gain tables per controller (only the keys given); each controller
    builds its gains dataclass from its own."""
    raw: dict[str, Any]
    """The merged TOML tables, for the record."""
    paper: dict[str, Any] = dataclasses.field(default_factory=dict)
    """What the paper reports for this scenario (``[paper]`` table), for comparison only."""
    model: PlantParams | None = None
    """The controllers' plant parameters (``[model]``); None means the same as ``plant``."""
    disturbance_model: Disturbance = dataclasses.field(default_factory=Disturbance)
    """d(t) of the ``[disturbance]`` table (Table 1's sines by default)."""
    tables: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    """Checked values of every declared table, defaults filled (for tables that other
    modules register with :func:`register_table`)."""
    rig: RigParams = dataclasses.field(default_factory=RigParams)
    """Actuator, sensors and link damping between controller and physics (``[rig]``;
    the ideal rig by default)."""

    def __post_init__(self) -> None:
        if len(self.x0) != 4:
            raise ParameterError(f"initial.x0 needs 4 values, got {len(self.x0)}")
        kc0 = self.constraints.kc(0.0)
        for i, (xi, k) in enumerate(zip(self.x0, kc0, strict=True), start=1):
            if abs(xi) >= k:
                raise ParameterError(
                    f"initial.x0[{i - 1}] = {fmt(xi)} is outside its constraint |x{i}(0)| < "
                    f"k_c{i}(0) = {k:g}"
                )
        if self.model is None:
            object.__setattr__(self, "model", self.plant)
        _check_reference(self.reference, self.constraints, self.simulation)
        self.rig.sample_period(self.simulation.dt, self.simulation.control_period)

    def plant_order(self, plant: str) -> float:
        """Caputo order of a plant kind: q for ``fractional``, 1 for every other plant."""
        return self.q if plant == "fractional" else 1.0

    def d(self, t: float | np.ndarray) -> np.ndarray:
        """Disturbance (d1, d2, d3, d4) of eq. 9 at time(s) t [s] (acts if ``disturbance``).

        A tip torque of ``[disturbance]`` enters divided by the plant's J_l (its physics'
        J_l, not the controller model's).
        """
        return self.disturbance_model.value(t, self.plant.j_l)

    def task(self, plant: str = "mujoco") -> Task:
        """What a controller running on ``plant`` is given (its model, target and clock).

        ``Task.plant`` is the scenario's ``model``, not the physics ``plant``.
        """
        sim = self.simulation
        return Task(
            plant=self.model or self.plant,  # model is the plant when the file has none
            reference=self.reference,
            constraints=self.constraints,
            control_period=sim.control_period,
            t_end=sim.t_end,
            method=sim.method,
            plant_order=self.plant_order(plant),
            rig=self.rig,
        )


REFERENCE_SAMPLES = 200_000
"""Most samples of y_d(t) checked against k_c(t)."""
_PLANT_ONLY = ("q", "disturbance")
"""``[plant]`` keys that describe the simulated plant only, not the controllers' model."""


def _check_reference(ref: Reference, constraints: Constraints, sim: Simulation) -> None:
    """y_d below the Nyquist frequency, |y_d| < k_c1 and |ẏ_d| < k_c2 over the run."""
    nyquist = math.pi / sim.control_period
    w_max = max(ref.frequencies)
    if w_max >= nyquist:
        raise ParameterError(
            f"reference.frequencies: {fmt(w_max)} rad/s is at or above the "
            f"controller's Nyquist frequency pi/control_period = "
            f"{nyquist:.4g} rad/s"
        )
    step = min(sim.control_period, 2 * math.pi / w_max / 50)
    n = int(min(REFERENCE_SAMPLES, sim.t_end / step + 1))
    t = np.linspace(0.0, sim.t_end, max(n, 2))
    kc = constraints.kc_series(t)
    for order, row in ((0, 0), (1, 1)):
        ratio = np.abs(ref.value(t, order)) / kc[row]
        k = int(np.argmax(ratio))
        if ratio[k] >= 1.0:
            what = "y_d" if order == 0 else "dy_d/dt"
            raise ParameterError(
                f"the reference leaves its constraint: |{what}({t[k]:.4g} s)| = "
                f"{abs(ref.value(t[k], order)):.4g} >= k_c{row + 1} = {kc[row, k]:.4g} "
                f"(reference.amplitudes, reference.frequencies, constraints.mean)"
            )


def _locate(name_or_path: Any, base: Path | None) -> Path:
    """The file of a scenario name or path (a relative path is relative to ``base``)."""
    if not isinstance(name_or_path, str | Path) or not str(name_or_path):
        raise SlfmError(
            f"extends must be a scenario name or a path to a .toml file, got {fmt(name_or_path)}"
        )
    path = Path(name_or_path).expanduser()
    if path.suffix != ".toml":
        candidate = SCENARIO_DIR / f"{name_or_path}.toml"
        if not candidate.is_file():
            raise SlfmError(
                f"unknown scenario {str(name_or_path)!r}; built-in: "
                f"{', '.join(builtin_scenarios())} (or a path to a .toml file)"
            )
        return candidate
    if base is not None and not path.is_absolute():
        path = base / path
    if not path.is_file():
        raise SlfmError(f"scenario file {str(path)!r} does not exist")
    return path


TOML_CACHE = 64
"""Parsed scenario texts :func:`_parse_toml` keeps (oldest dropped first)."""
_TOML: dict[str, dict[str, Any]] = {}


def _parse_toml(path: Path) -> dict[str, Any]:
    """The tables of one file, a fresh copy; each distinct text parsed once.

    A study loads its scenario once per sample; parsing it again each time cost more than
    the rest of the sample's setup. Keyed by the text itself (read each time, cheap), so
    an edited file is parsed again however fast it was rewritten.
    """
    try:
        text = path.read_text(encoding="utf-8")
        if text not in _TOML:
            parsed = tomllib.loads(text)
            if len(_TOML) >= TOML_CACHE:
                _TOML.pop(next(iter(_TOML)))
            _TOML[text] = parsed
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SlfmError(
            f"cannot parse scenario {str(path)!r}: {' '.join(str(exc).split())}"
        ) from None
    except OSError as exc:
        raise SlfmError(f"cannot read scenario {str(path)!r}: {exc.strerror}") from None
    return copy.deepcopy(_TOML[text])


def _read_toml(path: Path, chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The file's tables merged over those it extends; ``chain``: the files that led here."""
    real = path.resolve()
    if real in chain:
        names = " -> ".join(p.name for p in (*chain, real))
        raise SlfmError(f"scenario extends form a cycle: {names}")
    data = _parse_toml(path)
    # A file without a name is called after itself, not after the scenario it extends.
    data.setdefault("name", path.stem)
    if "extends" not in data:
        return data
    base = _read_toml(_locate(data.pop("extends"), path.parent), (*chain, real))
    _merge(base, data)
    return base


def _merge(into: dict[str, Any], new: dict[str, Any]) -> None:
    for key, value in new.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = copy.deepcopy(value)


def _apply_override(data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``table.key = value`` (or a top-level ``name``/``description``), names checked."""
    parts = key.split(".")
    if len(parts) == 1:
        if key not in ("name", "description"):
            raise unknown_name("scenario key", key, [*known_tables(), "name", "description"])
        data[key] = value
        return
    table, field = parts[0], ".".join(parts[1:])
    fields = table_fields(table)
    node = data.setdefault(table, {})
    if not isinstance(node, dict):
        raise ParameterError(f"[{table}] must be a table of keys, got {fmt(node)}")
    if table in FREE_TABLES:
        for part in parts[1:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ParameterError(f"{key}: {part!r} is not a table")
        node[parts[-1]] = value
        return
    if field not in fields and (table, field) not in _ALIAS_KEYS:
        raise unknown_key(table, field, list(fields))
    node[field] = value


_ALIAS_KEYS = {("proposed", "output"), ("proposed", "lam"), ("proposed", "kappa")}
"""Keys of the deprecated ``[proposed] output = "redefined"`` (:func:`resolve_alias`), which
``--set`` still takes; the table is checked as what it means when it is read."""


def _with_model(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` with ``[model]`` = the file's ``[plant]`` (less q, disturbance) + ``[model]``."""
    plant = data.get("plant", {})
    model = data.get("model", {})
    if not isinstance(plant, dict) or not isinstance(model, dict):
        return data  # the table check names the culprit
    own = {k: v for k, v in plant.items() if k not in _PLANT_ONLY}
    data["model"] = {**copy.deepcopy(own), **model}
    return data


def load_scenario(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Read a built-in scenario by name or a TOML file, apply dotted-key overrides, validate."""
    controllers()  # the entry-point controllers' tables are known from here on
    data = _with_model(_read_toml(_locate(name_or_path, None)))
    for key, value in (overrides or {}).items():
        if not isinstance(key, str) or not key:
            raise ParameterError(f"override keys must be dotted names, got {fmt(key)}")
        _apply_override(data, key, value)
    return scenario_from_dict(data)


def scenario_from_dict(data: Mapping[str, Any]) -> Scenario:
    """Validate merged TOML tables into a :class:`Scenario`."""
    tables: dict[str, dict[str, Any]] = {}
    data = dict(data)
    if "model" not in data:
        data = _with_model(copy.deepcopy(data))
    for key, value in data.items():
        if key in TOP_KEYS and key != "extends":
            TOP_KEYS[key].check(key, value)
        elif key not in TABLES and key not in CONTROLLERS:
            raise unknown_name(
                "scenario table" if isinstance(value, dict) else "top-level scenario key",
                key,
                [*known_tables(), "name", "description"],
            )
    for name in TABLES:
        if name in FREE_TABLES:
            value = data.get(name, {})
            if not isinstance(value, dict):
                raise ParameterError(f"[{name}] must be a table, got {fmt(value)}")
            tables[name] = copy.deepcopy(value)
        else:
            tables[name] = check_table(name, data.get(name, {}), TABLES[name])
    controllers = {}
    for name in CONTROLLERS:
        if name in data:
            # a deprecated alias ([proposed] output = "redefined") is checked as what it means
            # and kept as written, for make_controller to resolve the same way
            raw = data[name]
            built, table = resolve_alias(name, raw) if isinstance(raw, dict) else (name, raw)
            controllers[name] = check_table(
                name, table, controller_fields(built), fill_defaults=False
            )
            # The gains dataclass checks its ranges now, not when the run starts.
            resolved = {
                k: 1.0 if is_order(k) and v == PLANT_ORDER_WORD else v
                for k, v in controllers[name].items()
            }
            parse_gains(CONTROLLERS[built].gains_type, built, resolved, {})
            if "output" in raw:
                controllers[name]["output"] = raw["output"]
    plant_values = {k: v for k, v in tables["plant"].items() if k in PLANT_FIELDS}
    return Scenario(
        name=str(data.get("name", "custom")),
        description=str(data.get("description", "")),
        plant=PlantParams(**plant_values),
        q=tables["plant"]["q"],
        disturbance=tables["plant"]["disturbance"],
        reference=Reference(**tables["reference"]),
        x0=tables["initial"]["x0"],
        constraints=Constraints(**tables["constraints"]),
        simulation=Simulation(**tables["simulation"]),
        controllers=controllers,
        raw=copy.deepcopy(dict(data)),
        paper=tables["paper"],
        model=PlantParams(**tables["model"]),
        disturbance_model=Disturbance(**tables["disturbance"]),
        tables=tables,
        rig=RigParams(**tables["rig"]),
    )
