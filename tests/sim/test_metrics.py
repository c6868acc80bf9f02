"""Metrics: the settled window (--settle), peak values, and the tracking-divergence status."""

import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.metrics import STATUSES, TRACKING_BOUND, compute_metrics
from slfm_mujoco.sim.trace import Trace


def ramp_trace(growth=0.0, n=101, duration=10.0):
    """x1 = y_d + e(t) with e = 0.1 + growth·t, constant k_c = (2, 4, 0.4, 25)."""
    t = np.linspace(0.0, duration, n)
    y_d = np.sin(t)
    e = 0.1 + growth * t
    x = np.stack([y_d + e, np.zeros(n), 0.01 * np.cos(t), np.zeros(n)])
    kc = np.tile(np.array([[2.0], [4.0], [0.4], [25.0]]), (1, n))
    u = np.linspace(-3.0, 1.0, n)
    meta = {"status": "ok", "message": f"completed {n} control steps"}
    return Trace(t=t, x=x, y_d=y_d, u=u, kc=kc, qpos=np.zeros((2, n)), internals={}, meta=meta)


def test_settled_window_and_peaks_by_hand():
    m = compute_metrics(ramp_trace(growth=0.01), settle=4.0)
    assert m["settle_time"] == 4.0
    assert m["max_abs_error"] == pytest.approx(0.1 + 0.01 * 10.0)
    assert m["max_abs_error_after_settle"] == pytest.approx(0.2)
    assert m["max_abs_tip_deflection"] == pytest.approx(0.01)
    assert m["peak_torque"] == pytest.approx(3.0)
    early = compute_metrics(ramp_trace(growth=-0.01), settle=4.0)
    assert early["max_abs_error_after_settle"] == pytest.approx(0.06)  # e(4) = 0.06 ≥ e(t > 4)


def test_tracking_divergence_is_a_status():
    # e reaches TRACKING_BOUND · k_c1 = 20 rad at t = (20 − 0.1 − |y_d|)/3 ≈ 6.3 s.
    m = compute_metrics(ramp_trace(growth=3.0), settle=2.0)
    assert m["status"] == "tracking_diverged" and m["status"] in STATUSES
    assert f"exceeded {TRACKING_BOUND:g}·k_c1 = 20" in m["message"]
    assert not m["constraints_satisfied"]
    # Beyond the constraint but within the bound: a violation, not a divergence.
    m = compute_metrics(ramp_trace(growth=0.5), settle=2.0)
    assert m["status"] == "ok" and not m["constraints_satisfied"]


def test_settle_default_and_refusal():
    assert load_scenario("table1-tuned").simulation.settle_time == 2.0
    short = load_scenario("table1-tuned", {"simulation.t_end": 2.0})
    assert short.simulation.settle_time == 1.0  # half of a run of 4 s or less
    s = load_scenario("table1-tuned", {"simulation.t_end": 2.0, "simulation.settle": 1.5})
    assert s.simulation.settle_time == 1.5
    with pytest.raises(ParameterError, match=r"simulation.settle \(--settle\) must be in"):
        load_scenario("table1-tuned", {"simulation.t_end": 2.0, "simulation.settle": 2.0})


def test_cli_settle(tmp_path, capsys):
    args = [
        "simulate",
        "--plant",
        "integer",
        "--set",
        "simulation.t_end=0.4",
        "--quiet",
        "--out",
        str(tmp_path / "run"),
        "--json",
    ]
    assert main([*args, "--settle", "0.1"]) == 0
    import json

    assert json.loads(capsys.readouterr().out)["settle_time"] == 0.1
    assert main([*args, "--settle", "5"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("slfm simulate: error: simulation.settle (--settle) must be in")
    assert err.count("\n") == 1


def test_metric_consumers_read_keys_that_exist():
    """samples.csv and the study figures name metrics that compute_metrics writes."""
    from slfm_mujoco.outputs.study import HISTOGRAM_METRICS
    from slfm_mujoco.sim.metrics import METRICS, SAMPLE_COLUMNS

    keys = set(compute_metrics(ramp_trace()))
    assert list(compute_metrics(ramp_trace())) == list(METRICS)
    assert {c for c in SAMPLE_COLUMNS if not c.startswith("constraint_ratio_")} <= keys
    assert {k for k, _ in HISTOGRAM_METRICS} <= keys


def test_the_start_up_metrics_by_hand():
    """band_entry_time: from when |S1| ≤ 0.02 rad to the end; overshoot: past y_d."""
    from slfm_mujoco.sim.metrics import BAND, band_entry_time, overshoot

    t = np.arange(6) * 0.5
    e = np.array([0.2, 0.05, -0.03, 0.01, -0.015, 0.0])
    assert BAND == 0.02
    assert band_entry_time(t, e) == 1.5  # |e| > 0.02 last at t = 1.0 (−0.03)
    assert overshoot(e) == pytest.approx(0.03)  # e(0) > 0: the most negative error
    assert overshoot(-e) == pytest.approx(0.03)
    assert overshoot(np.array([0.2, 0.1, 0.0])) == 0.0  # never passes the reference
    assert band_entry_time(t, np.full(6, 0.01)) == 0.0  # inside from the start
    assert band_entry_time(t, np.append(np.zeros(5), 0.05)) is None  # leaves at the end
    m = compute_metrics(ramp_trace(growth=-0.01, n=101, duration=10.0), settle=4.0)
    # e = 0.1 − 0.01 t: |e| ≤ 0.02 from t = 8 s, e(10) = 0 (samples every 0.1 s)
    assert m["band_entry_time"] == pytest.approx(8.0, abs=0.11)
    assert m["overshoot"] == 0.0
    assert m["rmse_after_settle"] == pytest.approx(
        np.sqrt(np.mean((0.1 - 0.01 * np.linspace(4, 10, 61)) ** 2))
    )
