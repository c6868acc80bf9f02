"""The robustness study (issue 31, item 2): paired plants, the committed gains, the summary."""

from __future__ import annotations

import csv
import json
import tomllib
from importlib import resources

import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import simulate
from slfm_mujoco.studies import robustness


def _committed() -> dict:
    text = resources.files("slfm_mujoco").joinpath("docs", "fair_table2.json").read_text()
    return json.loads(text)["tables"]["settings"]["rig"]


@pytest.mark.parametrize("controller", robustness.tuned())
def test_the_committed_rig_gains_give_the_committed_nominal_run(controller):
    """The gains the study runs are the fair Table 2's: its nominal rig run, to 1e-9."""
    scenario = load_scenario(robustness.SCENARIO, dict(robustness.committed_gains(controller)))
    metrics = simulate(scenario, "mujoco", controller).metrics
    nominal = _committed()[controller]["nominal"]
    assert metrics["rmse"] == pytest.approx(nominal["rmse"], rel=1e-9)
    assert metrics["constraints_satisfied"] == nominal["constraints_satisfied"]


def test_the_noise_condition_triples_the_rigs_gauge_noise():
    text = resources.files("slfm_mujoco").joinpath("scenario", "scenarios", "table1-rig.toml")
    gauge = tomllib.loads(text.read_text())["rig"]["gauge_noise"]
    (key, value), *_ = robustness.condition_overrides(robustness.CONDITIONS["noise3"])
    assert key == "rig.gauge_noise" and value == pytest.approx(3 * gauge, rel=1e-15)


@pytest.mark.parametrize(
    "name,shape,size", [("tip-step", "step", 0.5), ("tip-pulse", "pulse", 2.5)]
)
def test_the_tip_conditions_knock_the_tip_halfway_through_the_run(name, shape, size):
    """Sized from the rig's 5 N·m limit (10 % step, 50 % pulse), started at t_end / 2."""
    for overrides, start in (((), 10.0), (robustness.BUDGETS["quick"].overrides, 0.2)):
        set_ = dict(robustness.condition_overrides(robustness.CONDITIONS[name], overrides))
        assert set_["plant.disturbance"] is True and set_["disturbance.tip_shape"] == shape
        assert set_["disturbance.tip_torque"] == pytest.approx(size, rel=1e-15)
        assert set_["disturbance.tip_start"] == pytest.approx(start, rel=1e-15)


@pytest.mark.parametrize("name, extra", [("delay+1", 1), ("delay+2", 2)])
def test_the_delay_conditions_add_samples_to_the_rigs_delay(name, extra):
    text = resources.files("slfm_mujoco").joinpath("scenario", "scenarios", "table1-rig.toml")
    delay = tomllib.loads(text.read_text())["rig"]["delay"]
    overrides = dict(robustness.condition_overrides(robustness.CONDITIONS[name]))
    assert overrides == {"rig.delay": delay + extra}
    assert load_scenario(robustness.SCENARIO, overrides).rig.delay == delay + extra


def test_the_summary_counts_unfinished_runs_and_averages_the_finished():
    rows = [
        {"status": "ok", "constraints_satisfied": True, "rmse": 0.1, "rmse_after_settle": 0.01,
         "peak_applied_torque": 5.0, "rms_applied_torque": 1.0},
        {"status": "ok", "constraints_satisfied": False, "rmse": 0.3, "rmse_after_settle": 0.03,
         "peak_applied_torque": 4.0, "rms_applied_torque": 2.0},
        {"status": "diverged", "constraints_satisfied": False, "rmse": None,
         "rmse_after_settle": None, "peak_applied_torque": None, "rms_applied_torque": None},
    ]  # fmt: skip
    s = robustness.condition_summary(rows)
    assert (s["samples"], s["finished"], s["held"]) == (3, 2, 1)
    assert s["p_held"] == pytest.approx(1 / 3) and s["p_finished"] == pytest.approx(2 / 3)
    assert s["rmse"]["mean"] == pytest.approx(0.2)
    assert s["rmse_after_settle"]["mean"] == pytest.approx(0.02)
    assert s["rmse"]["ci95"][0] >= 0.1 and s["rmse"]["ci95"][1] <= 0.3
    assert s["peak_applied_torque_max"] == 5.0 and s["rms_applied_torque_mean"] == 1.5


def _samples(path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(line for line in f if not line.startswith("#")))


def test_the_quick_study_runs_every_condition_on_the_same_plants(tmp_path, capsys):
    out = tmp_path / "rob"
    assert main(["study", "robustness", "--budget", "quick", "--out", str(out), "--quiet"]) == 0
    record = json.loads((out / "study.json").read_text())
    conditions = record["tables"]["conditions"]
    assert list(conditions) == list(robustness.CONDITIONS)
    assert (out / "robustness.md").is_file() and (out / "robustness.png").is_file()
    for name, by_controller in conditions.items():
        assert list(by_controller) == list(robustness.STUDIED)
        drawn = None
        for controller in robustness.STUDIED:
            rows = _samples(out / name / controller / "samples.csv")
            keys = [k for k in rows[0] if k.startswith(("plant.", "rig.")) or k == "seed"]
            values = [[r[k] for k in keys] for r in rows]
            drawn = drawn if drawn is not None else values
            assert values == drawn, f"{name}: {controller} ran other plants"
    rows_fair = _samples(out / "fair" / "lqr" / "samples.csv")
    payload = _samples(out / "payload2" / "proposed" / "samples.csv")
    j_l = load_scenario(robustness.SCENARIO, {}).raw["plant"]["j_l"]
    assert all(1.8 * j_l <= float(r["plant.j_l"]) <= 2.2 * j_l for r in payload)
    assert np.isfinite([conditions["fair"][c]["rmse"]["mean"] for c in robustness.STUDIED]).all()
    for tip in ("tip-step", "tip-pulse"):  # the fair set's plants, knocked after settling
        assert _samples(out / tip / "lqr" / "samples.csv")[0]["seed"] == rows_fair[0]["seed"]
        after = [conditions[n]["lqr"]["rmse_after_settle"]["mean"] for n in ("fair", tip)]
        assert after[1] > after[0]
