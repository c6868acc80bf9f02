"""slfm study: both studies end to end at the quick budget, resumed = uninterrupted, the
paired statistics against a hand computation, and the refusals."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from scipy import stats

from slfm_mujoco.cli import main
from slfm_mujoco.studies import study_steps
from slfm_mujoco.studies.paired import bootstrap_ci, paired_difference, wilcoxon_p


def _tables(out):
    record = json.loads((out / "study.json").read_text())
    return json.dumps(record["tables"], sort_keys=True), record


@pytest.mark.parametrize("name", ["fair-table2", "order-sweep"])
def test_a_study_interrupted_and_resumed_equals_one_run_straight(tmp_path, monkeypatch, name):
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    argv = ["study", name, "--budget", "quick", "--workers", "1", "--quiet"]
    assert main([*argv, "--out", str(straight)]) == 0
    text, record = _tables(straight)
    assert record["command"] == f"slfm study {name} --budget quick --out {straight}"
    assert (straight / f"{name.replace('-', '_')}.md").read_text().count("|") > 20
    if name == "fair-table2":  # every controller, RL's budget its training (issue 35)
        from slfm_mujoco.studies.fair_table2 import COMPARED

        for setting in ("mujoco", "rig"):
            by_controller = record["tables"]["settings"][setting]
            assert list(by_controller) == list(COMPARED)
            assert by_controller["rl"]["training"]["simulated_seconds"] > 0
            assert "heldout" in by_controller["mpc"] or by_controller["mpc"]["feasible_trials"] == 0
        assert "| rl | trained: " in (straight / "fair_table2.md").read_text()

    real = study_steps.sample_step
    calls = []

    def stop_after_two(study, where, runner):  # a tuning and a set of samples are on disk
        calls.append(where)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(study, where, runner)

    monkeypatch.setattr(study_steps, "sample_step", stop_after_two)
    monkeypatch.setattr(f"slfm_mujoco.studies.{name.replace('-', '_')}.sample_step", stop_after_two)
    assert main([*argv, "--out", str(resumed)]) == 130
    assert "tables" not in json.loads((resumed / "study.json").read_text())
    monkeypatch.undo()

    # The first tuning is finished: resuming it runs no trial (tune.db holds them all).
    first = sorted((resumed / "tunings").rglob("search.json"))[0].parent
    from slfm_mujoco.studies import tune as tune_module

    n_db = len(
        tune_module.optuna.load_study(
            study_name=None, storage=f"sqlite:///{first / 'tune.db'}"
        ).trials
    )
    assert main([*argv, "--out", str(resumed)]) == 0
    n_after = len(
        tune_module.optuna.load_study(
            study_name=None, storage=f"sqlite:///{first / 'tune.db'}"
        ).trials
    )
    assert n_after == n_db
    assert _tables(resumed)[0] == text.replace(str(straight), str(resumed))
    # The wall time of every piece: one for the straight run, two (the interrupted piece
    # kept to its last finished step) for the resumed one, and their sum
    one, two = (json.loads((d / "study.json").read_text()) for d in (straight, resumed))
    assert len(one["wall_s_pieces"]) == 1 and abs(one["wall_s_total"] - one["wall_s"]) <= 0.2
    assert len(two["wall_s_pieces"]) == 2
    assert two["wall_s_total"] == round(sum(two["wall_s_pieces"].values()), 1)
    assert two["wall_s_total"] >= two["wall_s"] and list(two["wall_s_pieces"])[-1] > min(
        two["wall_s_pieces"]
    )


def test_another_budget_in_the_same_out_is_refused_naming_the_difference(tmp_path, capsys):
    out = tmp_path / "s"
    (out).mkdir()
    (out / "study.json").write_text(json.dumps({"study": "fair-table2", "budget": {}}))
    (out / ".slfm-run").write_text("")
    code = main(["study", "order-sweep", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "holds another study (fair-table2 there, order-sweep here)" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--budget", "huge"], "--budget must be quick or full, got 'huge'"),
        (["--workers", "0"], "--workers must be an integer in [1,"),
        (["--workers", "1", "--dask", "tcp://x:1"], "give --workers N or --dask ADDRESS"),
    ],
)
def test_bad_options_are_one_line_errors(tmp_path, capsys, argv, message):
    code = main(["study", "fair-table2", *argv, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_an_unknown_study_is_refused(capsys):
    assert main(["study", "table3"]) == 2
    assert "unknown study 'table3'; choose from fair-table2, order-sweep" in capsys.readouterr().err


BASE = [0.010, 0.012, 0.011, 0.013, None, 0.009]
OTHER = [0.011, 0.0115, 0.014, 0.0125, 0.010, 0.012]
"""Six plants; plant 4 did not finish under the base controller (dropped from the pairs)."""


def test_the_wilcoxon_p_is_the_exact_signed_rank_p_counted_by_hand():
    d = np.array([0.001, -0.0005, 0.003, -0.0005 + 1e-7, 0.003 + 1e-6])  # no ties, no zeros
    ranks = stats.rankdata(np.abs(d))
    w_plus = ranks[d > 0].sum()
    total = ranks.sum()
    # Under H0 each sign is + or − with probability 1/2: enumerate all 2^5 patterns.
    sums = [
        sum(r for r, s in zip(ranks, signs, strict=True) if s)
        for signs in itertools.product((0, 1), repeat=5)
    ]
    extreme = abs(w_plus - total / 2)
    p = np.mean([abs(s - total / 2) >= extreme - 1e-12 for s in sums])
    assert wilcoxon_p(d) == pytest.approx(p, rel=1e-12)


def test_the_bootstrap_interval_brackets_the_exact_bootstrap_quantiles():
    x = np.array([1.0, 2.0, 4.0, 8.0])
    # The bootstrap distribution of the mean, exactly: all 4^4 equally likely resamples.
    means = np.sort([np.mean(s) for s in itertools.product(x, repeat=4)])
    lo, hi = bootstrap_ci(x, seed=3, n_boot=20000)
    assert np.quantile(means, 0.015) <= lo <= np.quantile(means, 0.035)
    assert np.quantile(means, 0.965) <= hi <= np.quantile(means, 0.985)


def test_the_paired_difference_drops_unfinished_plants_and_matches_a_hand_computation():
    p = paired_difference(BASE, OTHER)
    diff = np.array([0.011 - 0.010, 0.0115 - 0.012, 0.014 - 0.011, 0.0125 - 0.013, 0.012 - 0.009])
    assert p["n"] == 5 and p["mean"] == pytest.approx(diff.mean(), abs=1e-15)
    assert p["base_better_in"] == 3
    assert p["wilcoxon_p"] == pytest.approx(stats.wilcoxon(diff).pvalue)
    assert p["ci95"][0] < diff.mean() < p["ci95"][1]
    assert p["ci95"][0] >= diff.min() and p["ci95"][1] <= diff.max()


def test_another_budget_of_the_same_study_is_refused_naming_both(tmp_path, capsys):
    out = tmp_path / "s"
    out.mkdir()
    (out / "study.json").write_text(json.dumps({"study": "fair-table2", "budget_name": "quick"}))
    (out / ".slfm-run").write_text("")
    code = main(["study", "fair-table2", "--budget", "full", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "holds the quick budget of this study, not full" in err
    assert len(err.strip().splitlines()) == 1


def test_a_record_with_no_budget_name_is_refused_without_suggesting_one(tmp_path, capsys):
    out = tmp_path / "s"
    out.mkdir()
    (out / "study.json").write_text(json.dumps({"study": "fair-table2", "budget": {}}))
    (out / ".slfm-run").write_text("")
    code = main(["study", "fair-table2", "--budget", "quick", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "with no budget name" in err and "None" not in err
    assert len(err.strip().splitlines()) == 1


def _steady_record():
    from slfm_mujoco.outputs.report import STUDIES_DIR

    return json.loads((STUDIES_DIR / "fair_table2_steady.json").read_text())


@pytest.mark.parametrize("controller", ["proposed", "dsc", "smc", "lqr"])
def test_the_committed_steady_state_of_the_rig_is_a_fresh_slfm_simulate_of_the_committed_gains(
    tmp_path, controller
):
    """Issue 31's acceptance: the steady-state columns of the nominal rig runs in
    ``docs/fair_table2_steady.json`` agree with ``slfm simulate`` of the gains committed in
    ``docs/fair_table2.json`` to 1e-9, and the whole-run RMSE with the committed table's."""
    from slfm_mujoco.outputs.report import STUDIES_DIR

    fair = json.loads((STUDIES_DIR / "fair_table2.json").read_text())
    entry = fair["tables"]["settings"]["rig"][controller]
    sets = [
        a for k, v in entry["gains"].items() for a in ("--set", f"{controller}.{k}={json.dumps(v)}")
    ]
    out = tmp_path / "run"
    argv = ["simulate", "--scenario", "table2-rig", "--controller", controller, *sets]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    fresh = json.loads((out / "metrics.json").read_text())
    committed = _steady_record()["tables"]["rig"]["nominal"][controller]
    assert fresh["rmse"] == pytest.approx(entry["nominal"]["rmse"], abs=1e-9)
    for key in (
        "rmse",
        "rmse_after_settle",
        "max_abs_error_after_settle",
        "band_entry_time",
        "overshoot",
    ):
        assert fresh[key] == pytest.approx(committed[key], abs=1e-9), key


def test_the_steady_state_study_at_the_quick_budget_ranks_every_metric(tmp_path, capsys):
    out = tmp_path / "steady"
    argv = ["study", "fair-table2-steady", "--budget", "quick", "--workers", "1", "--quiet"]
    assert main([*argv, "--out", str(out)]) == 0
    record = json.loads((out / "study.json").read_text())
    from slfm_mujoco.studies.fair_table2 import RANKED

    for setting in ("mujoco", "rig"):
        ranked = record["tables"][setting]["ranked"]
        assert sorted(ranked) == sorted(RANKED)
        for key, t in ranked.items():
            means = [t["by_controller"][n]["mean"] for n in t["ranking"]]
            assert means == sorted(means), (setting, key)
            for m in t["by_controller"].values():
                assert m is None or m["ci95"][0] <= m["mean"] <= m["ci95"][1]
    text = (out / "fair_table2_steady.md").read_text()
    assert "ranking by RMSE after 2 s [rad]" in text and "overshoot" in text
    assert main([*argv[:3], "subsets", "--out", str(tmp_path / "o")]) == 2
    assert "--budget must be quick or subset or full" in capsys.readouterr().err


def test_the_sweep_at_equal_gains_differs_between_orders_in_the_order_alone():
    from slfm_mujoco.scenario.scenario import load_scenario
    from slfm_mujoco.studies import order_sweep

    budget = order_sweep.BUDGETS["full"]
    for setting in order_sweep.SETTINGS:
        runs = [order_sweep.order_overrides(setting, q, budget) for q in budget.orders]
        rest = [{k: v for k, v in r.items() if not k.startswith("proposed.q_")} for r in runs]
        assert all(r == rest[0] for r in rest)
        assert [(r["proposed.q_filter"], r["proposed.q_adapt"]) for r in runs] == [
            (q, q) for q in budget.orders
        ]
        warm = load_scenario(order_sweep.WARM_START).raw["proposed"]
        for key in ("c", "beta", "Gamma", "sigma"):  # the tuned rig file's own gains
            assert rest[0][f"proposed.{key}"] == list(warm[key])
    names = [d.name for d in order_sweep.SPACE]
    assert "Gamma[*]" in names and "sigma[*]" in names and not any("q_" in n for n in names)


@pytest.mark.parametrize("junk", ["garbage", "[1, 2]", '{"a": "x"}', '{"a": NaN}', '{"a": -1}', ""])
def test_a_broken_pieces_file_starts_the_record_afresh(tmp_path, junk):
    """pieces.json is the study's own timing: an edited or broken one is replaced, never an
    internal error (a NaN in it once was one)."""
    from slfm_mujoco.studies.study_steps import PIECES_FILE

    argv = ["study", "ablations", "--budget", "quick", "--workers", "1", "--quiet"]
    out = tmp_path / "s"
    assert main([*argv, "--out", str(out)]) == 0
    (out / PIECES_FILE).write_text(junk)
    assert main([*argv, "--out", str(out)]) == 0
    record = json.loads((out / "study.json").read_text())
    assert len(record["wall_s_pieces"]) == 1 and record["wall_s_total"] >= 0
