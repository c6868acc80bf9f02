"""Scenarios: the paper's tables (and the tuned ones) as TOML data, with overrides.

A scenario names everything a run needs except the plant kind and the controller: plant
parameters, reference, initial state, constraints k_ci(t), disturbance d(t), time steps,
and one table of gains per controller. Built-in scenarios live in
``slfm_mujoco/sim/scenarios/NAME.toml``; :func:`load_scenario` also takes a path.

Every table is declared in :data:`TABLES` (a :class:`~slfm_mujoco.schema.Field` per key)
and checked by one layer, :mod:`slfm_mujoco.schema`: types, vector lengths, ranges,
unknown tables and keys (with "did you mean"). A controller's table is declared by its
gains dataclass. Another module adds a table with :func:`register_table`; its checked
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
and the run fits :attr:`Simulation.memory_budget_gib` and :attr:`Simulation.step_budget`.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from slfm_mujoco.control import CONTROLLERS, controllers
from slfm_mujoco.control.base import PLANT_ORDER_WORD, Task, parse_gains
from slfm_mujoco.control.reference import Constraints, Reference
from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.plant.model import INTEGRATORS
from slfm_mujoco.plant.params import PLANT_FIELDS, PlantParams
from slfm_mujoco.plant.reduced import Disturbance
from slfm_mujoco.plant.rig import RIG_FIELDS, RigParams
from slfm_mujoco.schema import (
    REQUIRED,
    Field,
    check_table,
    fields_from_dataclass,
    fmt,
    unknown_key,
    unknown_name,
)
from slfm_mujoco.sim.metrics import SETTLE_TIME

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"


def builtin_scenarios() -> list[str]:
    """Names of the packaged scenarios."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


BYTES_PER_SAMPLE = 8 * 64
"""Memory of one control sample of a run [B]: the trace arrays (t, x, u, y_d, k_c, qpos and
about 40 controller signals, float64) with room for the copies metrics and saving make."""


@dataclasses.dataclass(frozen=True)
class Simulation:
    """Clocks, numerics and resource budget of a run."""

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
    memory_budget_gib: float = 4.0
    """Largest memory the run's arrays may need [GiB]; a longer run is refused."""
    step_budget: int = 100_000_000
    """Largest number of physics steps (t_end/dt) of a run; a longer run is refused."""
    settle: float | None = None
    """Start of the settled window of the ``*_after_settle`` metrics [s]; None: 2 s, or
    half the run when the run is 4 s or shorter (so the window always holds samples)."""

    def __post_init__(self) -> None:
        for name, field in SIMULATION_FIELDS.items():
            if getattr(self, name) is None and field.default is None:
                continue  # optional (settle)
            object.__setattr__(self, name, field.check(f"simulation.{name}", getattr(self, name)))
        ratio = self.control_period / self.dt
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ParameterError(
                f"simulation.control_period ({fmt(self.control_period)} s) must be an integer "
                f"multiple of simulation.dt ({fmt(self.dt)} s)"
            )
        if self.t_end < self.control_period * (1 - 1e-9):
            raise ParameterError(
                f"simulation.t_end = {fmt(self.t_end)} s is shorter than one "
                f"control period ({fmt(self.control_period)} s)"
            )
        check_budget(
            self.t_end,
            self.dt,
            self.control_period,
            self.method,
            self.memory_budget_gib,
            self.step_budget,
        )
        last = (self.n_control - 1) * self.control_period
        if self.settle is not None and not 0 <= self.settle <= last:
            raise ParameterError(
                f"simulation.settle (--settle) must be in [0, {last:g}] s "
                f"to leave samples in a {fmt(self.t_end)} s run, got "
                f"{fmt(self.settle)}"
            )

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


def run_memory_bytes(t_end: float, dt: float, control_period: float, method: str) -> float:
    """Estimated memory of a run's arrays [B].

    :data:`BYTES_PER_SAMPLE` per control update, and for ``method = "full"`` the whole
    fractional history (controller: about 40 states per update; fractional plant: 4 states
    per physics step; values and weights).
    """
    n_control, n_physics = t_end / control_period, t_end / dt
    full = 8.0 * 2 * (40 * n_control + 4 * n_physics) if method == "full" else 0.0
    return BYTES_PER_SAMPLE * n_control + full


def check_budget(
    t_end: float,
    dt: float,
    control_period: float,
    method: str,
    memory_budget_gib: float,
    step_budget: int,
) -> None:
    """Refuse a run over its memory or step budget, saying what it needs and how to raise it."""
    need = run_memory_bytes(t_end, dt, control_period, method) / 2**30
    if need > memory_budget_gib:
        finite = math.isfinite(need)
        raise ParameterError(
            f"a run of t_end = {fmt(t_end)} s at control_period = {fmt(control_period)} s "
            f"needs {f'about {need:.3g} GiB' if finite else 'unbounded memory'} for its "
            f"arrays, over simulation.memory_budget_gib = {memory_budget_gib:g}; shorten the "
            f"run"
            + (
                f" or raise the budget (--set simulation.memory_budget_gib={_round_up(need)})"
                if finite
                else ""
            )
        )
    steps = t_end / dt
    if steps > step_budget:
        raise ParameterError(
            f"simulation.t_end / simulation.dt = {fmt(t_end)} / {fmt(dt)} = {steps:.3g} "
            f"physics steps, over simulation.step_budget = {step_budget:g}; shorten the run, "
            f"lengthen dt"
            + (
                f", or raise the budget (--set simulation.step_budget={_round_up(steps)})"
                if math.isfinite(steps)
                else ""
            )
        )


def _round_up(x: float) -> str:
    """A round number above x, for a suggested budget."""
    return f"{float(f'{x * 1.1:.2g}'):g}"


SIMULATION_FIELDS: dict[str, Field] = {
    "t_end": Field(float, 20.0, range=(0.0, math.inf), bounds="()", doc="run length [s]"),
    "dt": Field(float, 1e-4, range=(0.0, 0.1), bounds="(]", doc="physics step [s]"),
    "control_period": Field(
        float,
        1e-3,
        range=(0.0, 1.0),
        bounds="(]",
        doc="controller update period [s], a multiple of dt",
    ),
    "integrator": Field(str, "rk4", choices=tuple(INTEGRATORS), doc="MuJoCo integrator"),
    "method": Field(str, "fast", choices=("fast", "full"), doc="fractional stepping"),
    "memory_budget_gib": Field(
        float, 4.0, range=(0.0, 1e6), bounds="(]", doc="largest memory of a run's arrays [GiB]"
    ),
    "step_budget": Field(
        int, 100_000_000, range=(1, 1e15), doc="largest number of physics steps of a run"
    ),
    "settle": Field(
        float,
        None,
        range=(0.0, math.inf),
        doc="start of the settled window of the after-settling metrics [s]",
    ),
}
"""``[simulation]``. dt ≤ 0.1 s and control_period ≤ 1 s: the link's first mode is about
27 rad/s (Table 1), so slower clocks cannot resolve the plant they control."""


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
        """Disturbance (d1, d2, d3, d4) of eq. 9 at time(s) t [s] (acts if ``disturbance``)."""
        return self.disturbance_model.value(t)

    def task(self, plant: str = "mujoco") -> Task:
        """What a controller running on ``plant`` is given (its model, target and clock).

        ``Task.plant`` is the scenario's ``model``, not the physics ``plant``.
        """
        sim = self.simulation
        return Task(
            plant=self.model,
            reference=self.reference,
            constraints=self.constraints,
            control_period=sim.control_period,
            t_end=sim.t_end,
            method=sim.method,
            plant_order=self.plant_order(plant),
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


TableFields = dict[str, Field]

TABLES: dict[str, TableFields] = {
    "plant": {
        **PLANT_FIELDS,
        "q": Field(
            float, 1.0, range=(0.0, 1.0), bounds="(]", doc="order of the fractional reduced plant"
        ),
        "disturbance": Field(bool, False, doc="whether d(t) of [disturbance] acts"),
    },
    "reference": {
        "amplitudes": Field(
            float,
            REQUIRED,
            shape=(1, 64),
            range=(-1e3, 1e3),
            doc="a_k of y_d = sum a_k sin(w_k t) [rad]",
        ),
        "frequencies": Field(
            float, REQUIRED, shape=(1, 64), range=(0.0, 1e4), bounds="(]", doc="w_k [rad/s]"
        ),
    },
    "initial": {
        "x0": Field(
            float, REQUIRED, shape=4, range=(-1e3, 1e3), doc="x(0) = (x1, x2, x3, x4) [rad, rad/s]"
        )
    },
    "constraints": {
        "mean": Field(
            float,
            REQUIRED,
            shape=4,
            range=(0.0, 1e6),
            bounds="(]",
            doc="mean of k_ci(t) [rad, rad/s]",
        ),
        "amplitude": Field(
            float, REQUIRED, shape=4, range=(0.0, 1e6), doc="amplitude of k_ci(t), below the mean"
        ),
        "frequency": Field(float, 1.0, range=(0.0, 1e4), doc="frequency of k_ci(t) [rad/s]"),
    },
    "model": PLANT_FIELDS,
    "simulation": SIMULATION_FIELDS,
    "disturbance": {
        "amplitudes": Field(
            float,
            Disturbance().amplitudes,
            shape=4,
            range=(-1e3, 1e3),
            doc="a_i of d_i = a_i sin(w_i t + phi_i)",
        ),
        "frequencies": Field(
            float, Disturbance().frequencies, shape=4, range=(0.0, 1e4), doc="w_i [rad/s]"
        ),
        "phases": Field(float, Disturbance().phases, shape=4, range=(-1e3, 1e3), doc="phi_i [rad]"),
    },
    "rig": RIG_FIELDS,
    "paper": {},
    "montecarlo": {},
    "tuning": {},
}
"""Every table a scenario may hold → its fields; controller tables are added from
:data:`~slfm_mujoco.control.CONTROLLERS` (:func:`controller_fields`). ``[paper]`` is free
(what the paper reports, for comparison only); ``[montecarlo]`` is checked by
:func:`slfm_mujoco.sim.montecarlo.study_from_table` when a study reads it; ``[tuning]`` is
how ``slfm tune`` found a tuned file's gains (:mod:`slfm_mujoco.sim.tune`), for the record."""

FREE_TABLES = ("paper", "montecarlo", "tuning")
TOP_KEYS: dict[str, Field] = {
    "name": Field(str, "custom"),
    "description": Field(str, ""),
    "extends": Field(str, None),
}


def register_table(name: str, fields: TableFields) -> None:
    """Declare the table ``[name]`` (for a module that adds its own, e.g. ``[rig]``).

    How-to: :mod:`slfm_mujoco.schema`. Declaring the same fields again (a module imported
    twice) is a no-op; other fields under a taken name are a programming error.
    """
    if not name.isidentifier() or not all(
        isinstance(f, Field) and k.isidentifier() for k, f in fields.items()
    ):
        raise ValueError(
            f"register_table({name!r}, ...): names must be identifiers and "
            f"every value a schema.Field"
        )
    if TABLES.get(name) == dict(fields):
        return
    if name in TABLES or name in CONTROLLERS or name in TOP_KEYS:
        raise ValueError(f"scenario table {name!r} is already declared")
    TABLES[name] = dict(fields)


def controller_fields(name: str) -> TableFields:
    """The fields of controller ``name``'s table, from its gains dataclass.

    An order (``q`` or ``q_*``) may also be ``"plant"``: the order of the plant the
    controller runs on.
    """
    fields = fields_from_dataclass(CONTROLLERS[name].gains_type)
    for key in fields:
        if _is_order(key):
            fields[key] = dataclasses.replace(fields[key], words=(PLANT_ORDER_WORD,))
    return fields


def _is_order(key: str) -> bool:
    """Whether a gain is a fractional order (``q``, ``q_chain``, ...)."""
    return key == "q" or key.startswith("q_")


def table_fields(name: str) -> TableFields:
    """The fields of table ``name`` (scenario tables and controller tables)."""
    if name in CONTROLLERS:
        return controller_fields(name)
    if name in TABLES:
        return TABLES[name]
    raise unknown_name("scenario table", name, known_tables())


def known_tables() -> list[str]:
    """Every table name a scenario may hold."""
    return [*TABLES, *CONTROLLERS]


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


def _read_toml(path: Path, chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The file's tables merged over those it extends; ``chain``: the files that led here."""
    real = path.resolve()
    if real in chain:
        names = " -> ".join(p.name for p in (*chain, real))
        raise SlfmError(f"scenario extends form a cycle: {names}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SlfmError(
            f"cannot parse scenario {str(path)!r}: {' '.join(str(exc).split())}"
        ) from None
    except OSError as exc:
        raise SlfmError(f"cannot read scenario {str(path)!r}: {exc.strerror}") from None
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
    if field not in fields:
        raise unknown_key(table, field, list(fields))
    node[field] = value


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
            controllers[name] = check_table(
                name, data[name], controller_fields(name), fill_defaults=False
            )
            # The gains dataclass checks its ranges now, not when the run starts.
            resolved = {
                k: 1.0 if _is_order(k) and v == PLANT_ORDER_WORD else v
                for k, v in controllers[name].items()
            }
            parse_gains(CONTROLLERS[name].gains_type, name, resolved, {})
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


_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.match(key) else json.dumps(key)


def _toml_value(value: Any, where: str) -> str:
    if isinstance(value, np.generic):  # numpy scalars write as the Python numbers they are
        value = value.item()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        if not math.isfinite(value):
            raise SlfmError(f"cannot write {where} = {value!r} to TOML (not finite)")
        return repr(value)  # round-trips exactly
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v, where) for v in value) + "]"
    if isinstance(value, dict):
        return (
            "{ "
            + ", ".join(
                f"{_toml_key(k)} = {_toml_value(v, f'{where}.{k}')}" for k, v in value.items()
            )
            + " }"
        )
    raise SlfmError(f"cannot write {where} of type {type(value).__name__} to TOML")


def scenario_toml(data: dict[str, Any], header: str = "") -> str:
    """Merged scenario tables as a self-contained TOML document (no ``extends``).

    Top-level values first, then one ``[table]`` per dict; deeper dicts are inline tables.
    ``load_scenario`` of the text gives the scenario of ``data`` exactly (floats by repr).
    """
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    lines += [
        f"{_toml_key(k)} = {_toml_value(v, k)}" for k, v in data.items() if not isinstance(v, dict)
    ]
    for name, table in data.items():
        if isinstance(table, dict):
            lines += ["", f"[{_toml_key(name)}]"]
            lines += [f"{_toml_key(k)} = {_toml_value(v, f'{name}.{k}')}" for k, v in table.items()]
    return "\n".join(lines) + "\n"
