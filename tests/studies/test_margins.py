"""The margins study (issue 31, item 3): the bisections, LQR's linear loop, the command."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from slfm_mujoco.cli import main
from slfm_mujoco.control.mpc import delayed_model
from slfm_mujoco.plant.reduced import zoh_matrices
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.studies import margins


@pytest.mark.parametrize("edge", [0, 1, 4, 9, 15])
def test_delay_bisection_finds_the_last_held_delay(edge):
    tried = []

    def holds(e):
        tried.append(e)
        return e <= edge

    out = margins.largest_held_delay(holds, 15)
    assert out["extra_delay"] == edge
    assert out["at_limit"] == (edge == 15)
    assert out["at_limit"] or out["first_failed"] == edge + 1
    assert len(tried) <= 5  # 1 + ⌈log2 15⌉


@pytest.mark.parametrize("edge, end", [(3.7, 20.0), (0.31, 0.05), (25.0, 20.0), (0.01, 0.05)])
def test_gain_bisection_brackets_the_edge_to_the_tolerance(edge, end):
    def holds(k):
        return k <= edge if end > 1 else k >= edge

    out = margins.gain_bound(holds, end, 1.01)
    if out["at_limit"]:
        assert out["held"] == end and holds(end)
        return
    good, bad = out["held"], out["failed"]
    assert holds(good) and not holds(bad)
    assert max(good, bad) / min(good, bad) <= 1.01
    assert min(good, bad) <= edge <= max(good, bad)


def test_stable_gains_of_a_scalar_loop_are_its_interval():
    """x⁺ = a x − k b x is stable for |a − k b| < 1, k in ((a − 1)/b, (a + 1)/b)."""
    a, b = 1.2, 0.5
    low, high = margins.stable_gains(lambda k: abs(a - k * b) < 1.0)
    assert low == pytest.approx((a - 1) / b, rel=2e-6)
    assert high == pytest.approx((a + 1) / b, rel=2e-6)


def test_undelayed_loop_radius_is_the_lqr_design_loop():
    """Without delay the delayed model is the ZOH plant LQR is designed on: Φ − Γ K."""
    s = load_scenario("table2-rig")
    rig = dataclasses.replace(s.rig, link_damping=0.0)
    period = s.simulation.control_period
    phi, gamma = zoh_matrices(s.model, period)
    q, r = np.diag([2500.0, 1.0, 494.0, 0.04]), np.array([[0.04]])
    p = solve_discrete_are(phi, gamma[:, None], q, r)
    k_gain = (gamma @ p @ phi) / (r[0, 0] + gamma @ p @ gamma)
    ad, bd = delayed_model(s.model, rig, period, 0.0)
    want = np.max(np.abs(np.linalg.eigvals(phi - np.outer(gamma, k_gain))))
    assert margins.closed_loop_radius(ad, bd, k_gain, 1.0) == pytest.approx(want, rel=1e-12)
    assert want < 1.0


def test_quick_margins_study_writes_its_table(tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["study", "margins", "--budget", "quick", "--out", str(out), "--quiet"]) == 0
    record = json.loads((out / "study.json").read_text())
    assert record["command"].startswith("slfm study margins --budget quick")
    assert record["wall_s"] > 0
    lqr = record["tables"]["controllers"]["lqr"]
    assert lqr["nominal_held"] and lqr["runs"]
    assert len(lqr["linear"]["radius_by_delay"]) == 17
    text = (out / "margins.md").read_text()
    assert "| lqr |" in text and "spectral radius" in text
    kept = json.loads((out / "margins" / "lqr.json").read_text())
    assert len(kept) == len(lqr["runs"])  # every run kept, so a rerun makes none again
