"""Controllers behind one interface, and the registry that feeds the CLI and the tests.

Third-party controllers join the registry with :func:`register_controller`, or without any
code at all through the entry-point group ``slfm_mujoco.controllers`` of their package::

    [project.entry-points."slfm_mujoco.controllers"]
    pd = "my_package.pd:PdController"

Entry points are loaded the first time :func:`controllers` is called (by the CLI when it
builds its parser, by ``simulate`` when it looks a name up), not when this module is imported.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

from slfm_mujoco.control.base import Controller, Task
from slfm_mujoco.control.dsc import DscController
from slfm_mujoco.control.excitation import EXCITATIONS
from slfm_mujoco.control.lqr import LqrController
from slfm_mujoco.control.mpc import MpcController
from slfm_mujoco.control.output_dsc import OutputDscController
from slfm_mujoco.control.output_lqr import OutputLqrController
from slfm_mujoco.control.output_proposed import OutputProposedController
from slfm_mujoco.control.output_smc import OutputSmcController
from slfm_mujoco.control.proposed import ProposedController
from slfm_mujoco.control.replay import ReplayController
from slfm_mujoco.control.rl import RlController
from slfm_mujoco.control.smc import SmcController
from slfm_mujoco.control.state_feedback import StateFeedbackController
from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.plugins import load_entry_points

ENTRY_POINT_GROUP = "slfm_mujoco.controllers"

CONTROLLERS: dict[str, type[Controller]] = {
    "proposed": ProposedController,
    "dsc": DscController,
    "smc": SmcController,
    "lqr": LqrController,
    "mpc": MpcController,
    "rl": RlController,
    "proposed_y": OutputProposedController,
    "dsc_y": OutputDscController,
    "smc_y": OutputSmcController,
    "lqr_y": OutputLqrController,
    "state_feedback": StateFeedbackController,
    **EXCITATIONS,
}
"""Controller classes by name (``--controller``); :func:`controllers` adds the entry points.
The excitation signals (``prbs``, ``chirp``, ``bump``, :mod:`~slfm_mujoco.control.excitation`)
are open loop, to record a rig with. :class:`ReplayController` (open loop) is not one of
them, it needs a torque signal. ``proposed_y`` is the proposed design on the beam's
redefined output, ``dsc_y``, ``smc_y``, ``lqr_y`` the baselines on it (``tracks =
"redefined"``, BEAM.md §11-12); ``[proposed] output = "redefined"`` is a deprecated alias of
``proposed_y`` (:func:`resolve_alias`). ``state_feedback`` is a lab's own linear law
on the hub angle (``tracks = "hub"``), the controller of the recordings ``slfm identify``
replays in closed loop."""

_loaded_entry_points = False


def resolve_alias(name: str, table: Mapping[str, Any] | None) -> tuple[str, dict[str, Any]]:
    """The controller and gain table that ``name`` with ``table`` means.

    ``proposed`` with ``output = "redefined"`` (the form before ``proposed_y`` existed) is
    ``proposed_y`` with the rest of the table, and warns (DeprecationWarning: the alias goes
    in the release after 0.1); ``output = "tip"`` is ``proposed`` itself. Any other
    (name, table) is returned as it is.

    Raises:
        ParameterError: ``proposed.output`` is neither ``tip`` nor ``redefined``.
    """
    rest = dict(table or {})
    if name != "proposed" or "output" not in rest:
        return name, rest
    output = rest.pop("output")
    if output == "tip":
        return name, rest
    if output != "redefined":
        raise ParameterError(f'proposed.output must be "tip" or "redefined", got {output!r}')
    warnings.warn(
        '[proposed] output = "redefined" is deprecated: name the controller proposed_y '
        "(its table [proposed_y]); the alias goes in the next release",
        DeprecationWarning,
        stacklevel=3,
    )
    return "proposed_y", rest


def register_controller(name: str, cls: type[Controller] | None = None):
    """Add a :class:`Controller` subclass to the registry under ``name``.

    Usable as ``register_controller("pd", PdController)`` or as a class decorator
    ``@register_controller("pd")``. The class's ``name`` is set to ``name``; its gain table
    in a scenario is ``[name]`` (optional: ``--set name.key=value`` creates it).
    """

    def add(klass: type[Controller]) -> type[Controller]:
        if not (isinstance(klass, type) and issubclass(klass, Controller)):
            raise SlfmError(
                f"controller {name!r} must be a subclass of slfm_mujoco.Controller, got {klass!r}"
            )
        if not name.isidentifier():
            raise SlfmError(f"controller name must be an identifier, got {name!r}")
        klass.name = name
        CONTROLLERS[name] = klass
        return klass

    return add if cls is None else add(cls)


def controllers() -> dict[str, type[Controller]]:
    """Every registered controller, the ``slfm_mujoco.controllers`` entry points included."""
    global _loaded_entry_points
    if not _loaded_entry_points:
        _loaded_entry_points = True
        load_entry_points(ENTRY_POINT_GROUP, CONTROLLERS, register_controller, "controller")
    return CONTROLLERS


def check_controller(name: str) -> None:
    """A one-line error unless ``name`` is a registered controller (before anything is built)."""
    registry = controllers()
    if name not in registry:
        raise SlfmError(f"unknown controller {name!r}; choose from {', '.join(registry)}")


def feedback_controllers(tracks: str | None = "tip") -> dict[str, type[Controller]]:
    """The registered controllers that track (``feedback``), not the excitation signals.

    ``tracks``: only those of that output (:attr:`Controller.tracks`; ``tip`` by default,
    what ``slfm compare`` and ``slfm reproduce`` run), or every one for None.
    """
    return {
        name: cls
        for name, cls in controllers().items()
        if cls.feedback and (tracks is None or cls.tracks == tracks)
    }


__all__ = [
    "CONTROLLERS",
    "ENTRY_POINT_GROUP",
    "Controller",
    "DscController",
    "LqrController",
    "MpcController",
    "OutputDscController",
    "OutputLqrController",
    "OutputSmcController",
    "ProposedController",
    "ReplayController",
    "RlController",
    "SmcController",
    "StateFeedbackController",
    "Task",
    "check_controller",
    "controllers",
    "feedback_controllers",
    "register_controller",
    "resolve_alias",
]
