"""Flat layouts: each declared once, packed and read back by name (control/layout.py)."""

import numpy as np
import pytest

from slfm_mujoco.control import (
    dsc,
    lqr,
    output,
    output_dsc,
    output_proposed,
    output_smc,
    proposed,
    smc,
    state_feedback,
)
from slfm_mujoco.control.layout import Layout
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import make_controller

MODULES = (proposed, dsc, smc, lqr, state_feedback, output, output_proposed, output_dsc, output_smc)
LAYOUTS = [
    pytest.param(layout, id=f"{module.__name__.rsplit('.', 1)[1]}.{name}")
    for module in MODULES
    for name, layout in vars(module).items()
    if isinstance(layout, Layout)
]


@pytest.mark.parametrize("layout", LAYOUTS)
def test_pack_then_each_named_slice_reads_its_values_back(layout):
    rng = np.random.default_rng(0)
    values = {name: rng.standard_normal(n or 3) for name, n in layout.fields}
    packed = layout.pack(**dict(reversed(values.items())))  # keyword order does not matter
    assert packed.size == sum(v.size for v in values.values())
    for name, value in values.items():
        np.testing.assert_array_equal(packed[layout.slice(name)], value)
    if all(n is not None for _, n in layout.fields):
        for name, first, end in layout.signals():
            np.testing.assert_array_equal(packed[first:end], values[name])


def test_pack_rejects_a_missing_field_and_a_wrong_length():
    layout = Layout(("a", 2), ("b", 1))
    with pytest.raises(SlfmError, match="pack needs exactly a, b; got a"):
        layout.pack(a=[1.0, 2.0])
    with pytest.raises(SlfmError, match="field 'a' needs 2 values, got 3"):
        layout.pack(a=[1.0, 2.0, 3.0], b=0.0)
    with pytest.raises(SlfmError, match="open-ended but not last"):
        Layout(("a", None), ("b", 1))


def test_each_controller_packs_its_gains_under_their_names():
    s = load_scenario("table1-tuned")
    ctrl = make_controller("proposed", s)
    g, p = ctrl.gains, proposed.PARAMS
    for name in ("c", "beta", "gamma", "tau", "Gamma", "sigma", "Lambda0", "W0"):
        np.testing.assert_array_equal(ctrl.params[p.slice(name)], getattr(g, name))
    centers = ctrl.params[p.slice("centers")].reshape(len(g.centers), 8)
    np.testing.assert_array_equal(centers, np.repeat(np.array(g.centers)[:, None], 8, axis=1))
    assert ctrl.params[p.slice("kc_freq")] == s.task().constraints.frequency
    ctrl = make_controller("dsc", s)
    np.testing.assert_array_equal(ctrl.params[dsc.PARAMS.slice("tau")], ctrl.gains.filter_tau)
    ctrl = make_controller("smc", s)
    for name in ("pole", "k", "boundary"):
        assert ctrl.params[smc.PARAMS.slice(name)] == getattr(ctrl.gains, name)
    ctrl = make_controller("lqr", s)
    np.testing.assert_array_equal(ctrl.params[lqr.PARAMS.slice("K")], ctrl.K)
    ctrl = make_controller("state_feedback", s)
    np.testing.assert_array_equal(ctrl.params[state_feedback.PARAMS.slice("k")], ctrl.gains.k)


@pytest.mark.parametrize("module", [output_proposed, output_dsc, output_smc])
def test_every_layout_on_y_starts_with_the_model_that_output_terms_reads(module):
    assert module.PARAMS.fields[: len(output.MODEL.fields)] == output.MODEL.fields
    s = load_scenario("table1-beam")
    ctrl = make_controller(module.__name__.rsplit(".", 1)[1].replace("output_", "") + "_y", s)
    for name, value in ctrl.model.items():
        assert ctrl.params[module.PARAMS.slice(name)] == value
    assert ctrl.model["lam"] == ctrl.gains.lam and ctrl.model["kappa"] == ctrl.gains.kappa
    if module is not output_smc:  # c_1, c_2 of the two steps
        np.testing.assert_array_equal(ctrl.params[module.PARAMS.slice("c")], ctrl.gains.c[:2])
