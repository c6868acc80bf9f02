"""The redefined output y = θ + λ x3 on the beam (BEAM.md §11): minimum phase, and held."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from slfm_mujoco.control import CONTROLLERS
from slfm_mujoco.control.output import output_references
from slfm_mujoco.control.output_proposed import OutputProposedController
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import make_controller, simulate

_SPEC = importlib.util.spec_from_file_location(
    "beam_linear", Path(__file__).resolve().parents[2] / "scripts" / "beam_linear.py"
)
beam_linear = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(beam_linear)


def test_redefined_output_is_minimum_phase_on_the_10_segment_beam_and_the_tip_is_not():
    s = load_scenario("table1-beam")
    lam = s.controllers["proposed_y"]["lam"]
    a, b, c = beam_linear.beam_linear(beam_linear.damped_beam(s, 10, s.rig.link_damping))
    y = beam_linear.transmission_zeros(a, b, c[0] - (1 - lam) * c[2])
    tip = beam_linear.transmission_zeros(a, b, c[0])
    assert y.size and np.all(y.real < 0)
    assert np.any(tip.real > 0)  # BEAM.md §10: the tip angle is non-minimum phase
    # λ beyond the critical point (about 0.75 here) moves a pair into Re s > 0
    late = beam_linear.transmission_zeros(a, b, c[0] - (1 - 0.9) * c[2])
    assert np.any(late.real > 0)


def test_redefined_design_closes_a_stable_loop_on_the_beam():
    s = load_scenario("table1-beam")
    jac, orders, _ = beam_linear.closed_loop(s, 10, s.rig.link_damping, name="proposed_y")
    assert np.linalg.eigvals(jac).real.max() < 0


def test_two_second_run_on_the_beam_holds_every_constraint():
    s = load_scenario("table1-beam", {"simulation.t_end": 2.0})
    m = simulate(s, "beam", "proposed_y", segments=10).metrics
    assert m["status"] == "ok"
    assert m["constraints_satisfied"] and max(m["constraint_ratio"]) < 1.0


def test_output_reference_puts_the_lumped_tip_on_y_d():
    # On the lumped model x1 = y + (1 − λ) x3 with x3 = −ÿ_d/g2 on the reference: y_r + (1 − λ)
    # x3_ref must be y_d itself, at every time.
    s = load_scenario("table1-beam")
    g2, lam = s.model.link_gain, 0.6
    y_r, x3_ref = output_references(s.reference, lam, g2)
    t = np.linspace(0.0, 7.0, 301)
    np.testing.assert_allclose(
        y_r.value(t) + (1 - lam) * x3_ref.value(t), s.reference.value(t), atol=1e-12
    )
    np.testing.assert_allclose(x3_ref.value(t), -s.reference.value(t, 2) / g2, atol=1e-12)


def test_proposed_y_is_registered_and_the_output_alias_builds_it_with_a_warning():
    assert CONTROLLERS["proposed_y"] is OutputProposedController
    s = load_scenario("table1-beam")
    own = make_controller("proposed_y", s, "beam")
    table = {**s.controllers["proposed_y"], "output": "redefined"}
    with pytest.warns(DeprecationWarning, match="name the controller proposed_y"):
        old = load_scenario("table1", {f"proposed.{k}": v for k, v in table.items()})
    with pytest.warns(DeprecationWarning):
        alias = make_controller("proposed", old, "beam")
    assert type(alias) is OutputProposedController
    np.testing.assert_array_equal(alias.params, own.params)
    assert type(make_controller("proposed", s, "beam")).__name__ == "ProposedController"
    for value in (1.0, -0.1):
        with pytest.raises(ParameterError, match=r"proposed_y.lam must be in \[0, 1\)"):
            load_scenario("table1-beam", {"proposed_y.lam": value})
    with pytest.raises(ParameterError, match='proposed.output must be "tip" or "redefined"'):
        load_scenario("table1", {"proposed.output": "bogus"})
