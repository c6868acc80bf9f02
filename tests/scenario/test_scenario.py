"""Scenario files and --set: one validation layer (types, lengths, ranges, names, extends)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.scenario.scenario import builtin_scenarios, load_scenario
from slfm_mujoco.scenario.simulation import run_memory_bytes
from slfm_mujoco.scenario.tables import TABLES, register_table
from slfm_mujoco.schema import Field, check_table


def _error(overrides, name="table1-tuned") -> str:
    with pytest.raises(SlfmError) as info:
        load_scenario(name, overrides)
    message = str(info.value)
    assert "\n" not in message
    return message


@pytest.mark.parametrize("name", builtin_scenarios())
def test_builtin_scenarios_load(name):
    s = load_scenario(name)
    assert s.simulation.n_control >= 1


@pytest.mark.parametrize(
    ("overrides", "expected"),
    [
        (
            {"simulation.t_end": "0.5"},
            "simulation.t_end must be a number in (0, inf), got '0.5' (a string)",
        ),
        (
            {"initial.x0": "abc"},
            "initial.x0 must be a list of 4 values, each a number in "
            "[-1000, 1000], got 'abc' (a string)",
        ),
        (
            {"initial.x0": [0.1, "a", 0, 0]},
            "initial.x0[1] must be a number in [-1000, 1000], got 'a' (a string)",
        ),
        (
            {"initial.x0": [0.1, True, 0, 0]},
            "initial.x0[1] must be a number in [-1000, 1000], got True (a boolean)",
        ),
        ({"initial.x0": [0.1, 0.1]}, "initial.x0 must be a list of 4 values"),
        ({"plant.disturbance": "false"}, "plant.disturbance must be true or false, got 'false'"),
        ({"plant.disturbance": "no"}, "plant.disturbance must be true or false, got 'no'"),
        ({"plant.disturbance": 2}, "plant.disturbance must be true or false, got 2 (a number)"),
        ({"plant.q": 1.0000001}, "plant.q must be a number in (0, 1], got 1.0000001"),
        ({"plant.k_s": 1e308}, "plant.k_s must be a number in [1e-06, 1e+06], got 1e+308"),
        ({"plant.j_l": 1e-300}, "plant.j_l must be a number in [1e-08, 1000], got 1e-300"),
        (
            {"simulation.control_period": 1e308},
            "simulation.control_period must be a number in (0, 1], got 1e+308",
        ),
        ({"simulation.t_end": 1e-5}, "shorter than one control period"),
        ({"simulation.integrator": "rk5"}, "did you mean 'rk4'?"),
        (
            {"proposed.c": True},
            "proposed.c must be a list of 4 values, each a finite number, got True (a boolean)",
        ),
        ({"proposed.c": [1, 2, 3]}, "proposed.c must be a list of 4 values"),
        ({"proposed.c": [1, 2, 3, -4]}, "proposed.c must be 4 numbers > 0"),
        ({"proposed.q": "plan"}, "proposed.q must be a finite number or 'plant', got 'plan'"),
        ({"smc.k": "big"}, "smc.k must be a finite number, got 'big' (a string)"),
        ({"simulaton.t_end": 1.0}, "unknown scenario table 'simulaton'; known: plant, "),
        ({"proposd.c": 1.0}, "did you mean 'proposed'?"),
        (
            {"plant.K_s": 1.0},
            "unknown key plant.K_s; known in [plant]: b_eq, j_eq, j_l, k_s, "
            "link_length, friction, breakaway, hub_bias, q, disturbance; did you mean 'k_s'?",
        ),
        ({"extends": "table1"}, "unknown scenario key 'extends'"),
        ({"name": 3}, "name must be a string, got 3 (a number)"),
        ({"reference.amplitudes": [5.0, 5.0]}, "the reference leaves its constraint: |y_d("),
        ({"reference.frequencies": [1.0, 9000.0]}, "at or above the controller's Nyquist"),
    ],
)
def test_bad_values_are_one_line_errors(overrides, expected):
    assert expected in _error(overrides)


def test_numbers_keep_their_meaning():
    s = load_scenario(
        "table1-tuned", {"simulation.t_end": 1, "proposed.c": 10, "plant.disturbance": False}
    )
    assert s.simulation.t_end == 1.0 and isinstance(s.simulation.t_end, float)
    assert s.controllers["proposed"]["c"] == (10.0, 10.0, 10.0, 10.0)  # broadcast
    assert s.disturbance is False


def test_budget_refusal_names_the_need_and_the_fix():
    fine = {"simulation.dt": 1e-4}  # 5e4 s at 1e-4 s: 5e8 physics steps, over the budget
    message = _error({**fine, "simulation.t_end": 5e4})
    need = run_memory_bytes(5e4, 1e-4, 5e-4, "fast") / 2**30
    assert f"needs about {need:.3g} GiB" in message
    assert "--set simulation.memory_budget_gib=" in message
    raised = float(message.rsplit("=", 1)[1].rstrip(")"))
    assert raised > need
    # ... and raising it as told is enough for the memory check (the step budget is next).
    assert "step_budget" in _error(
        {**fine, "simulation.t_end": 5e4, "simulation.memory_budget_gib": raised}
    )
    assert "physics steps" in _error(
        {"simulation.dt": 1e-12, "simulation.control_period": 1e-4, "simulation.t_end": 1.0}
    )
    assert "unbounded memory" in _error({"simulation.t_end": 1e308})


def test_memory_estimate_is_per_sample():
    # Doubling the run doubles the estimate; the full method adds its history.
    a = run_memory_bytes(10.0, 1e-4, 1e-3, "fast")
    assert run_memory_bytes(20.0, 1e-4, 1e-3, "fast") == pytest.approx(2 * a)
    assert run_memory_bytes(10.0, 1e-4, 1e-3, "full") > a


def _write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_extends_is_relative_to_the_including_file(tmp_path, monkeypatch):
    _write(
        tmp_path / "base" / "common.toml", 'extends = "table1-tuned"\n[simulation]\nt_end = 1.5\n'
    )
    child = _write(
        tmp_path / "child.toml",
        'extends = "base/common.toml"\nname = "child"\n[plant]\nk_s = 8.0\n',
    )
    monkeypatch.chdir(tmp_path / "base")  # not where the path would resolve from the cwd
    s = load_scenario(child)
    assert (s.name, s.simulation.t_end, s.plant.k_s) == ("child", 1.5, 8.0)
    assert s.controllers["proposed"]["q"] == "plant"  # from table1-tuned


def test_extends_cycle_is_reported_by_name(tmp_path):
    _write(tmp_path / "a.toml", 'extends = "b.toml"\n')
    _write(tmp_path / "b.toml", 'extends = "a.toml"\n')
    with pytest.raises(
        SlfmError,
        match=r"^scenario extends form a cycle: a.toml -> b.toml -> "
        r"a.toml$",
    ):
        load_scenario(tmp_path / "a.toml")
    _write(tmp_path / "self.toml", 'extends = "self.toml"\n')
    with pytest.raises(SlfmError, match="cycle: self.toml -> self.toml"):
        load_scenario(tmp_path / "self.toml")


@pytest.mark.parametrize("value", ["42", '["table1"]', "{a = 1}", '""', "true"])
def test_extends_must_name_a_scenario(tmp_path, value):
    path = _write(tmp_path / "x.toml", f"extends = {value}\n")
    with pytest.raises(SlfmError, match="^extends must be a scenario name or a path"):
        load_scenario(path)


def test_misspelled_table_in_a_file(tmp_path):
    path = _write(tmp_path / "x.toml", 'extends = "table1"\n[simulaton]\nt_end = 1.0\n')
    with pytest.raises(SlfmError, match="did you mean 'simulation'"):
        load_scenario(path)
    path = _write(tmp_path / "y.toml", 'extends = "table1"\nsimulation = 3\n')
    with pytest.raises(SlfmError, match=r"^\[simulation\] must be a table of keys, got 3"):
        load_scenario(path)


def test_unreadable_files(tmp_path):
    with pytest.raises(SlfmError, match="does not exist"):
        load_scenario(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"\xff\xfe[plant")
    with pytest.raises(SlfmError, match="cannot parse scenario"):
        load_scenario(bad)
    with pytest.raises(SlfmError, match="unknown scenario 'nope'"):
        load_scenario("nope")


def test_disturbance_is_scenario_data():
    s = load_scenario("table1")
    t = 0.37
    expected = [
        0.05 * math.sin(math.pi * t),
        0.03 * math.cos(math.pi * t),
        0.02 * math.sin(t),
        0.01 * math.cos(t),
    ]  # Table 1
    np.testing.assert_allclose(s.d(t), expected, rtol=0, atol=1e-15)
    custom = load_scenario(
        "table1",
        {
            "disturbance.amplitudes": [0, 1, 0, 0],
            "disturbance.frequencies": [0, 2, 0, 0],
            "disturbance.phases": [0, 0.5, 0, 0],
        },
    )
    np.testing.assert_allclose(custom.d(t), [0, math.sin(2 * t + 0.5), 0, 0], atol=1e-15)


@pytest.fixture
def tables_restored():
    """The table registry as it was before the test."""
    saved = dict(TABLES)
    yield
    TABLES.clear()
    TABLES.update(saved)


def test_a_registered_table_is_checked_and_kept(tables_restored):
    register_table("extra", {"gain": Field(float, 2.0, range=(0, 10)), "on": Field(bool, False)})
    s = load_scenario("table1", {"extra.gain": 3})
    assert s.tables["extra"] == {"gain": 3.0, "on": False}
    assert "did you mean 'gain'" in _error({"extra.gainn": 3}, "table1")
    assert "extra.gain must be a number in [0, 10], got 11.0" in _error(
        {"extra.gain": 11.0}, "table1"
    )
    with pytest.raises(ValueError, match="already declared"):
        register_table("plant", {})
    register_table(
        "extra", {"gain": Field(float, 2.0, range=(0, 10)), "on": Field(bool, False)}
    )  # imported twice: a no-op
    with pytest.raises(ValueError, match="already declared"):
        register_table("extra", {"gain": Field(float, 1.0)})
    with pytest.raises(ValueError, match="every value a schema.Field"):
        register_table("other", {"gain": 1.0})


def test_check_table_rejects_non_tables_and_fills_defaults():
    fields = {"a": Field(float, 1.0), "n": Field(int, 3, range=(1, 10))}
    assert check_table("t", {}, fields) == {"a": 1.0, "n": 3}
    assert check_table("t", {"n": 4.0}, fields) == {"a": 1.0, "n": 4}
    with pytest.raises(ParameterError, match=r"^t.n must be an integer in \[1, 10\], got 2.5$"):
        check_table("t", {"n": 2.5}, fields)
    with pytest.raises(ParameterError, match=r"^\[t\] must be a table of keys"):
        check_table("t", [1, 2], fields)
