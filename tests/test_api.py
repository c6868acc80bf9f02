"""The public API: a user's controller through simulate, compare and the CLI; scenarios."""

import dataclasses
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

import slfm_mujoco
from slfm_mujoco import Controller, load_scenario, register_controller, simulate
from slfm_mujoco.cli import main
from slfm_mujoco.control import controllers
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.scenario.scenario import builtin_scenarios
from slfm_mujoco.scenario.scenario_toml import resolved_toml
from slfm_mujoco.sim.compare import compare, table_file, write_compare

SHORT = {"simulation.t_end": 0.3}


def test_public_names_are_exported():
    for name in (
        "simulate",
        "load_scenario",
        "Controller",
        "register_controller",
        "compare",
        "Scenario",
        "Trace",
        "register_plant",
    ):
        assert name in slfm_mujoco.__all__ and getattr(slfm_mujoco, name) is not None


def test_example_controller_is_under_30_lines():
    import example_pd

    assert len(Path(example_pd.__file__).read_text().splitlines()) < 30
    assert issubclass(example_pd.PdController, Controller)


def test_user_controller_through_simulate(pd_plugin):
    s = load_scenario("table1-tuned", {**SHORT, "pd.kp": 8.0})  # no [pd] table in the file
    by_name = simulate(s, "integer", "pd")
    assert by_name.metrics["status"] == "ok" and by_name.trace.meta["controller"] == "pd"
    instance = pd_plugin(s.task("integer"), {"kp": 8.0})
    by_instance = simulate(s, "integer", instance)
    np.testing.assert_array_equal(by_name.trace.u, by_instance.trace.u)
    # u(0) = kp (y_d(0) − θ(0)) + kd (ẏ_d(0) − θ̇(0)), θ = x1 − x3, by hand.
    x = s.x0
    yd, yd_dot = s.reference.value(0.0), s.reference.value(0.0, 1)
    assert by_name.trace.u[0] == pytest.approx(
        8.0 * (yd - x[0] + x[2]) + 1.0 * (yd_dot - x[1] + x[3])
    )
    with pytest.raises(SlfmError, match="apply to a controller name"):
        simulate(s, "integer", instance, form="printed")


def test_user_controller_through_compare(tmp_path, pd_plugin):
    s = load_scenario("table2-tuned", SHORT)
    results = compare(s, "integer", names=["pd", "smc"])
    assert list(results) == ["pd", "smc"]
    metrics, table = write_compare(tmp_path, s, "integer", results)
    assert "| pd |" in table and (tmp_path / "pd" / "trace.npz").is_file()
    assert (tmp_path / table_file(s.name)).read_text().strip() == table.strip()
    assert "pd" in compare(s, "integer", names=None)  # every registered controller


def test_user_controller_through_the_cli(tmp_path, capsys, pd_plugin):
    out = tmp_path / "run"
    assert (
        main(
            [
                "simulate",
                "--controller",
                "pd",
                "--plant",
                "integer",
                "--set",
                "pd.kp=8",
                "--set",
                "simulation.t_end=0.3",
                "--out",
                str(out),
                "--json",
                "--quiet",
            ]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["status"] == "ok"
    assert (
        main(
            [
                "compare",
                "--controller",
                "pd",
                "--controller",
                "dsc",
                "--plant",
                "integer",
                "--set",
                "simulation.t_end=0.3",
                "--out",
                str(tmp_path / "cmp"),
                "--quiet",
            ]
        )
        == 0
    )
    assert "| pd |" in capsys.readouterr().out


def test_register_controller_refuses_a_non_controller():
    with pytest.raises(SlfmError, match="must be a subclass"):
        register_controller("nope", dict)


@pytest.mark.parametrize("name", builtin_scenarios())
def test_scenario_show_round_trips(name, tmp_path, capsys):
    assert main(["scenario", "show", name]) == 0
    text = capsys.readouterr().out
    tomllib.loads(text)  # valid TOML
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    original, reloaded = load_scenario(name), load_scenario(path)
    for field in dataclasses.fields(original):
        if field.name not in ("raw", "controllers"):  # the tables as written, defaults left out
            assert getattr(reloaded, field.name) == getattr(original, field.name), field.name
    for ctrl, cls in controllers().items():  # every gain at the value a run uses
        task = original.task("mujoco")
        assert (
            cls(task, reloaded.controllers.get(ctrl)).gains
            == cls(task, original.controllers.get(ctrl)).gains
        ), ctrl
    assert resolved_toml(reloaded) == text


def test_scenario_show_applies_set(capsys):
    assert main(["scenario", "show", "table1-tuned", "--set", "plant.k_s=5"]) == 0
    assert tomllib.loads(capsys.readouterr().out)["plant"]["k_s"] == 5


def test_scenarios_lists_every_builtin_with_a_description(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == builtin_scenarios()
    assert all(len(line.split()) > 2 for line in lines), "a scenario without a description"


def test_scenario_file_without_name_is_named_after_itself(tmp_path):
    path = tmp_path / "my-study.toml"
    path.write_text('extends = "table1-tuned"\n[plant]\nk_s = 6.0\n')
    s = load_scenario(path)
    assert s.name == "my-study" and s.plant.k_s == 6.0


def test_entry_points_register_controllers_and_plants(monkeypatch):
    """A package's entry points join the registries; a broken one warns, the rest load."""
    from importlib.metadata import EntryPoint

    import slfm_mujoco.control as control
    import slfm_mujoco.plugins
    import slfm_mujoco.sim.plants as plants

    groups = {
        control.ENTRY_POINT_GROUP: [
            EntryPoint("pd", "example_pd:PdController", control.ENTRY_POINT_GROUP),
            EntryPoint("broken", "example_pd:Nope", control.ENTRY_POINT_GROUP),
        ],
        plants.ENTRY_POINT_GROUP: [
            EntryPoint("integer2", "slfm_mujoco.sim.plants:_integer", plants.ENTRY_POINT_GROUP)
        ],
    }
    monkeypatch.setattr(slfm_mujoco.plugins, "entry_points", lambda group: groups[group])
    for module in (control, plants):
        monkeypatch.setattr(module, "_loaded_entry_points", False)
    monkeypatch.setattr(control, "CONTROLLERS", dict(control.CONTROLLERS))
    monkeypatch.setattr(plants, "PLANTS", dict(plants.PLANTS))
    with pytest.warns(UserWarning, match="controller entry point 'broken'"):
        registry = control.controllers()
    assert registry["pd"].__name__ == "PdController" and "broken" not in registry
    assert "integer2" in plants.plants()
    s = load_scenario("table1-tuned", SHORT)
    a = simulate(s, "integer2", "pd").trace
    b = simulate(s, "integer", "pd").trace
    np.testing.assert_array_equal(a.x, b.x)
