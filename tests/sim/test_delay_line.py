"""The rig's delay line of d samples and the factor on the command, on both drivers.

The compiled run (a built-in controller, ``engine.run_compiled``) and the Python driver
(``run_loop``: an open-loop excitation, or the kernel behind ``Sequential``) share
``engine.period``; a delay of d samples applies the input set at sample i from sample
i + d, so with one sample per control period the applied torque is the command shifted
by exactly d updates, and with m samples per period by ⌈d/m⌉ updates.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.control.base import Sequential
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.plant.rig import MAX_DELAY, RigParams
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import (
    make_controller,
    run_compiled_samples,
    run_loop,
    simulate,
)
from slfm_mujoco.sim.plants import make_plant

RIG = {"simulation.t_end": 0.06, "rig.actuator": "torque", "rig.torque_limit": 1e3}
"""A torque actuator whose limit never acts: the applied torque is the delayed command."""


def _shifted(applied: np.ndarray, command: np.ndarray, shift: int) -> None:
    assert np.all(applied[:shift] == 0.0)  # the line starts at rest
    np.testing.assert_array_equal(applied[shift:], command[: command.size - shift])


@pytest.mark.parametrize("d", range(5))
def test_open_loop_chirp_is_applied_exactly_d_samples_late(d):
    """The Python driver: the chirp is fixed before the run, so only the shift can differ."""
    s = load_scenario("table1-tuned", {**RIG, "rig.delay": d})
    r = simulate(s, "mujoco", "chirp")
    command = r.trace.u
    assert np.min(np.abs(np.diff(command))) > 0  # every update moves: a shift shows
    _shifted(r.trace.rig["u_applied"], command, d)
    _shifted(r.trace.rig["control"], command, d)


@pytest.mark.parametrize("d", range(5))
def test_closed_loop_compiled_run_applies_its_command_d_samples_late(d):
    s = load_scenario("table1-tuned", {**RIG, "rig.delay": d})
    r = simulate(s, "mujoco", "lqr")
    assert r.metrics["status"] == "ok"
    _shifted(r.trace.rig["u_applied"], r.trace.u, d)


@pytest.mark.parametrize("d", range(5))
def test_two_samples_per_period_shift_by_whole_periods_rounded_up(d):
    """At 2 kHz sampling and a 1 ms period the input of update k acts from sample 2k + d."""
    s = load_scenario("table1-rig", {**RIG, "rig.delay": d, "rig.sample_rate": 2000.0})
    r = simulate(s, "mujoco", "chirp")
    _shifted(r.trace.rig["u_applied"], r.trace.u, math.ceil(d / 2))


def test_two_samples_at_twice_the_rate_are_one_sample_at_the_control_rate():
    """d = 2 at 2 kHz and d = 1 at 1 kHz both hold each input exactly one 1 ms period late;
    with exact sensors the sample rate changes nothing else, so the runs are the same."""
    base = {**RIG, "rig.velocity": "exact", "rig.encoder_counts": 0, "rig.gauge_noise": 0.0}
    base["rig.gauge_resolution"] = 0.0
    one = simulate(load_scenario("table1-rig", {**base, "rig.delay": 1}), "mujoco", "lqr").trace
    two = load_scenario("table1-rig", {**base, "rig.delay": 2, "rig.sample_rate": 2000.0})
    two_trace = simulate(two, "mujoco", "lqr").trace
    np.testing.assert_array_equal(one.x, two_trace.x)
    np.testing.assert_array_equal(one.rig["u_applied"], two_trace.rig["u_applied"])


@pytest.mark.parametrize("d", [0, 1, 3])
def test_both_drivers_agree_with_a_delay_of_d_samples(d):
    """The kernel run whole (compiled) and behind ``Sequential`` (Python update per period)."""
    s = load_scenario("table1-rig", {"simulation.t_end": 0.05, "rig.delay": d})
    sim = s.simulation
    x0, n = np.array([s.x0]), sim.n_control
    body, ctrl = make_plant("mujoco", s), make_controller("lqr", s, "mujoco")
    compiled = run_compiled_samples([body], [ctrl], x0, n, sim.control_period, None, s.rig)
    body, ctrl = make_plant("mujoco", s), make_controller("lqr", s, "mujoco")
    python = run_loop([body], Sequential([ctrl]), x0, n, sim.control_period, None, rig=s.rig)
    np.testing.assert_allclose(python.x, compiled.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        python.rig["u_applied"], compiled.rig["u_applied"], rtol=0, atol=1e-12
    )


def test_command_gain_scales_what_the_actuator_gets():
    s = load_scenario("table1-tuned", {**RIG, "rig.delay": 2, "rig.command_gain": 0.5})
    r = simulate(s, "mujoco", "chirp")
    _shifted(r.trace.rig["u_applied"], 0.5 * r.trace.u, 2)


def test_command_gain_one_is_no_factor_bit_for_bit():
    s = load_scenario("table1-rig", {"simulation.t_end": 0.05})
    a = simulate(s, "mujoco", "proposed").trace
    b = simulate(
        load_scenario("table1-rig", {"simulation.t_end": 0.05, "rig.command_gain": 1}),
        "mujoco",
        "proposed",
    ).trace
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.u, b.u)


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("delay", MAX_DELAY + 1, f"rig.delay must be an integer in [0, {MAX_DELAY}], got 17"),
        ("delay", -1, f"rig.delay must be an integer in [0, {MAX_DELAY}], got -1"),
        ("command_gain", 0.0, "rig.command_gain must be a number in (0, 20], got 0.0"),
        ("command_gain", 21.0, "rig.command_gain must be a number in (0, 20], got 21.0"),
    ],
)
def test_rig_refuses_a_delay_or_gain_outside_its_range(key, value, message):
    with pytest.raises(ParameterError) as err:
        RigParams(**{key: value})
    assert str(err.value) == message


def test_cli_refuses_a_long_delay_in_one_line(capsys, tmp_path):
    code = main(["simulate", "--quiet", "--out", str(tmp_path / "r"), "--set", "rig.delay=99"])
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        code == 2
        and len(err) == 1
        and f"rig.delay must be an integer in [0, {MAX_DELAY}]" in err[0]
    )
    assert not (tmp_path / "r").exists()
