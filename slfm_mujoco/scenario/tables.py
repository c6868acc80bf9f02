"""The registry of scenario tables: every table a scenario may hold and its fields.

:data:`TABLES` maps a table name to its :class:`~slfm_mujoco.schema.Field` per key; a
controller's table comes from its gains dataclass (:func:`controller_fields`); another
module declares its own table with :func:`register_table`. The reader
(:mod:`slfm_mujoco.scenario.scenario`) checks every file and ``--set`` against this registry.
"""

from __future__ import annotations

import dataclasses

from slfm_mujoco.control import CONTROLLERS
from slfm_mujoco.control.base import PLANT_ORDER_WORD
from slfm_mujoco.plant.params import PLANT_FIELDS
from slfm_mujoco.plant.reduced import TIP_SHAPES, Disturbance
from slfm_mujoco.plant.rig import RIG_FIELDS
from slfm_mujoco.scenario.simulation import SIMULATION_FIELDS
from slfm_mujoco.schema import REQUIRED, Field, fields_from_dataclass, unknown_name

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
        "tip_torque": Field(
            float, 0.0, range=(-1e3, 1e3), doc="torque on the link at its tip [N·m] (step, pulse)"
        ),
        "tip_shape": Field(str, "step", choices=TIP_SHAPES, doc="the tip torque's shape in time"),
        "tip_start": Field(float, 10.0, range=(0.0, 1e6), doc="when the tip torque starts [s]"),
        "tip_duration": Field(
            float, 0.05, range=(0.0, 1e6), doc="how long a pulse of tip torque lasts [s]"
        ),
    },
    "rig": RIG_FIELDS,
    "paper": {},
    "montecarlo": {},
    "tuning": {},
}
"""Every table a scenario may hold → its fields; controller tables are added from
:data:`~slfm_mujoco.control.CONTROLLERS` (:func:`controller_fields`). ``[paper]`` is free
(what the paper reports, for comparison only); ``[montecarlo]`` is checked by
:func:`slfm_mujoco.studies.montecarlo.study_from_table` when a study reads it; ``[tuning]`` is
how ``slfm tune`` found a tuned file's gains (:mod:`slfm_mujoco.studies.tune`), for the record."""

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
        if is_order(key):
            fields[key] = dataclasses.replace(fields[key], words=(PLANT_ORDER_WORD,))
    return fields


def is_order(key: str) -> bool:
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
