"""slfm tune: reproducibility of a tuned file, determinism, infeasibility, bad input."""

from __future__ import annotations

import json

import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.control import CONTROLLERS
from slfm_mujoco.control.search import SearchDim
from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.scenario.scenario_toml import scenario_toml
from slfm_mujoco.sim.closed_loop import simulate
from slfm_mujoco.studies.montecarlo import run_study
from slfm_mujoco.studies.tune import (
    SCENARIO_FILE,
    SEARCH_FILE,
    TuneSpec,
    resolve_space,
    robust_study,
    tune,
)

SHORT = {"simulation.t_end": 0.3}
# Around the tuned gains (DESIGN.md §4), so that some trials are feasible on a short run.
SPACE = (
    SearchDim("c[1]", 10.0, 20.0),
    SearchDim("c[2]", 40.0, 80.0, log=True),
    SearchDim("q_adapt", 0.6, 1.0),
)


def _spec(seed=1, trials=3, **kw):
    return TuneSpec(
        controller="proposed",
        scenario="table1-fo",
        trials=trials,
        seed=seed,
        plant="integer",
        overrides=SHORT,
        space=SPACE,
        **kw,
    )


def test_tuned_scenario_file_reproduces_its_recorded_objective(tmp_path):
    main(
        [
            "tune",
            "--controller",
            "proposed",
            "--scenario",
            "table1-fo",
            "--plant",
            "integer",
            "--trials",
            "3",
            "--seed",
            "1",
            "--set",
            "simulation.t_end=0.3",
            "--param",
            "c[1]=10:20",
            "--param",
            "c[2]=40:80:log",
            "--quiet",
            "--out",
            str(tmp_path),
        ]
    )
    path = tmp_path / SCENARIO_FILE
    scenario = load_scenario(path)
    recorded = scenario.raw["tuning"]["objective"]
    report = json.loads((tmp_path / SEARCH_FILE).read_text())
    assert report["best"]["objective"] == recorded
    assert scenario.controllers["proposed"]["c"][0] == report["best"]["params"]["c[1]"]
    m = simulate(scenario, "integer", "proposed").metrics
    assert m["status"] == "ok" and m["constraints_satisfied"]
    assert abs(m["rmse"] - recorded) <= 1e-9
    assert (tmp_path / "search.png").stat().st_size > 0


def test_tuner_with_a_fixed_seed_is_deterministic():
    a, b, c = tune(_spec(seed=7)), tune(_spec(seed=7)), tune(_spec(seed=8))
    strip = [
        [(r["params"], r["objective"], r["feasible"]) for r in res.trials] for res in (a, b, c)
    ]
    assert strip[0] == strip[1]
    assert strip[0] != strip[2]


def test_best_is_the_least_feasible_rmse_and_a_torque_limit_makes_trials_infeasible():
    res = tune(_spec(trials=4))
    feasible = [r["objective"] for r in res.trials if r["feasible"]]
    assert feasible and res.best["objective"] == min(feasible)
    capped = tune(_spec(trials=2, u_max=1e-3))  # every run needs more than 1 mN·m
    assert capped.best is None
    assert all(not r["feasible"] and r["peak_torque"] > 1e-3 for r in capped.trials)


def test_a_metric_limit_makes_trials_above_it_infeasible():
    start = tune(_spec(trials=1)).trials[0]  # the warm start, the same in every study
    assert start["feasible"]
    at = tune(_spec(trials=3, limits=(("rmse", start["objective"]),)))
    assert at.trials[0]["feasible"]
    assert all(r["objective"] <= start["objective"] for r in at.trials if r["feasible"])
    below = tune(_spec(trials=1, limits=(("rmse", 0.5 * start["objective"]),)))
    assert not below.trials[0]["feasible"] and below.best is None
    tip = tune(_spec(trials=1, limits=(("max_abs_tip_deflection_after_settle", 1e-6),)))
    assert tip.best is None and tip.trials[0]["status"] == "ok"


UNTUNED = ("rl",)
"""Feedback controllers with nothing to tune: the trained policy (its budget is training)."""


@pytest.mark.parametrize(
    "name", sorted(n for n, c in CONTROLLERS.items() if c.feedback and n not in UNTUNED)
)
def test_every_controller_declares_a_valid_search_space(name):
    dims = resolve_space(name, None)
    assert dims and all(d.low < d.high for d in dims)


@pytest.mark.parametrize("name", UNTUNED)
def test_a_controller_without_gains_to_tune_is_refused_in_one_line(name):
    with pytest.raises(ParameterError, match=f"the search space of {name} is empty"):
        resolve_space(name, None)


def test_scenario_toml_round_trips(tmp_path):
    s = load_scenario("table1-fo", {"plant.k_s": 5.5, "proposed.c": [1.5, 2.0, 3.0, 4.25]})
    path = tmp_path / "s.toml"
    path.write_text(scenario_toml(s.raw, "a header\nof two lines"))
    other = load_scenario(path)
    for field in (
        "plant",
        "model",
        "q",
        "disturbance",
        "reference",
        "x0",
        "constraints",
        "simulation",
        "controllers",
    ):
        assert getattr(other, field) == getattr(s, field), field
    assert other.model.k_s != other.plant.k_s == 5.5


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--controller", "pid"], "unknown controller 'pid'"),
        (["--param", "gain_x=1:2"], "unknown gain 'gain_x' of controller proposed"),
        (["--param", "c[5]=1:2"], "c[5]: proposed.c has 4 entries"),
        (["--param", "c[1]=5:5"], "low must be < high"),
        (["--param", "c[1]=-1:5:log"], "log search of c[1] needs low > 0"),
        (["--param", "c[1]=5"], "--param expects NAME=LOW:HIGH"),
        (["--trials", "0"], "trials must be an integer in [1, 100000], got 0"),
        (["--limit", "tip=0.1"], "limit metric must be one of"),
        (["--limit", "rmse=0"], "limit rmse must be a number > 0, got 0"),
        (["--limit", "rmse"], "--limit expects METRIC=VALUE"),
        (["--set", "proposed.nope=1"], "unknown key proposed.nope"),
        (["--param", "Gamma=1:2"], "tune its entries Gamma[1] .. Gamma[4] or all of them"),
        (["--param", "xi[*]=0.5:1"], "xi[*]: proposed.xi is a scalar: tune it as xi"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, message):
    base = {"--controller": "proposed", "--trials": "2"}
    args = dict(base)
    extra = []
    for i in range(0, len(argv), 2):
        if argv[i] in base:
            args[argv[i]] = argv[i + 1]
        else:
            extra += argv[i : i + 2]
    cli = ["tune", "--scenario", "table1-fo", "--quiet", "--out", str(tmp_path / "t")]
    cli += [x for kv in args.items() for x in kv] + extra
    assert main(cli) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err
    assert not (tmp_path / "t").exists()


def test_search_dim_refuses_non_finite_bounds():
    with pytest.raises(SlfmError, match="must be finite"):
        SearchDim("k", 0.0, float("inf"))


def test_robust_objective_is_the_worst_rmse_of_its_monte_carlo_set():
    res = tune(_spec(trials=2, robust=2, robust_seed=5))
    best = res.best
    assert best is not None
    rows = run_study(robust_study(res.spec, best["gains"])).rows
    assert len(rows) == 2 and len({r["rmse"] for r in rows}) == 2  # the plants differ
    assert best["objective"] == max(r["rmse"] for r in rows)
    assert res.scenario_tables["tuning"]["robust"]["samples"] == 2


def test_scenario_toml_writes_numpy_scalars_as_numbers(tmp_path):
    import numpy as np

    s = load_scenario("table1-fo", {"proposed.q_filter": np.float64(0.55)})
    path = tmp_path / "s.toml"
    path.write_text(
        scenario_toml({**s.raw, "proposed": {**s.raw["proposed"], "q_adapt": np.float32(0.5)}})
    )
    other = load_scenario(path)
    assert other.raw["proposed"]["q_filter"] == 0.55 and other.raw["proposed"]["q_adapt"] == 0.5


# -- a study in a database (issue 23) ----------------------------------------------------

TUNE = [
    "tune",
    "--controller",
    "smc",
    "--scenario",
    "table1-tuned",
    "--plant",
    "integer",
    "--trials",
    "6",
    "--seed",
    "4",
    "--set",
    "simulation.t_end=0.05",
    "--quiet",
]
"""Six trials of 50 control steps: six random TPE start-up trials after the warm start."""


def _search(out) -> dict:
    report = json.loads((out / SEARCH_FILE).read_text())
    assert report.pop("optuna")["study_name"] == "tune-smc-table1-tuned-integer"
    return report


def _states(out) -> list[str]:
    import optuna

    study = optuna.load_study(
        study_name="tune-smc-table1-tuned-integer", storage=f"sqlite:///{out / 'tune.db'}"
    )
    return [t.state.name for t in study.trials]


@pytest.fixture(scope="module")
def tuned_straight(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune") / "t"
    assert main([*TUNE, "--out", str(out)]) == 0
    assert _states(out) == ["COMPLETE"] * 6
    return _search(out)


def test_an_interrupted_tuning_run_continues_to_the_same_trials(
    tmp_path, monkeypatch, tuned_straight
):
    import slfm_mujoco.studies.tune as tune_module

    real, calls = tune_module.evaluate, []

    def interrupted(*args, **kw):  # Ctrl-C in the middle of the fourth trial
        calls.append(1)
        if len(calls) == 4:
            raise KeyboardInterrupt
        return real(*args, **kw)

    out = tmp_path / "t"
    monkeypatch.setattr(tune_module, "evaluate", interrupted)
    assert main([*TUNE, "--out", str(out)]) == 130
    assert _states(out) == ["COMPLETE"] * 3 + ["RUNNING"]
    monkeypatch.setattr(tune_module, "evaluate", real)
    assert main([*TUNE, "--out", str(out)]) == 0
    assert _states(out) == ["COMPLETE"] * 3 + ["FAIL"] + ["COMPLETE"] * 3
    resumed = _search(out)
    assert resumed["best"] == tuned_straight["best"]
    assert len(resumed["history"]) == len(tuned_straight["history"]) == 6
    assert resumed == tuned_straight


@pytest.mark.slow
def test_a_tuning_run_killed_with_sigkill_continues_to_the_same_trials(tmp_path, tuned_straight):
    import sqlite3
    import subprocess
    import sys
    import time

    out = tmp_path / "t"
    code = "import sys; from slfm_mujoco.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, *TUNE, "--out", str(out)], stderr=subprocess.DEVNULL
    )
    done, deadline = 0, time.monotonic() + 120
    try:
        while done < 2 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
            try:
                with sqlite3.connect(out / "tune.db", timeout=0.1) as db:
                    done = db.execute(
                        "SELECT count(*) FROM trials WHERE state = 'COMPLETE'"
                    ).fetchone()[0]
            except sqlite3.Error:  # not created yet, or locked by the writer
                continue
        proc.kill()
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert 2 <= _states(out).count("COMPLETE") < 6, _states(out)
    assert main([*TUNE, "--out", str(out)]) == 0
    assert _search(out) == tuned_straight


def test_optuna_alone_does_not_restore_the_sampler_on_resume(tmp_path):
    # The premise of studies.tune.trial_sampler: a study continued with TPESampler(seed) draws
    # from a fresh generator, so its trials after the resume are not the uninterrupted ones.
    import optuna

    def objective(trial):
        return (trial.suggest_float("x", -3, 3) - 1) ** 2

    def params(study):
        return [t.params["x"] for t in study.trials]

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    straight = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=3))
    straight.optimize(objective, n_trials=8)
    url = f"sqlite:///{tmp_path / 'o.db'}"
    first = optuna.create_study(
        storage=url, study_name="s", sampler=optuna.samplers.TPESampler(seed=3)
    )
    first.optimize(objective, n_trials=4)
    again = optuna.load_study(
        storage=url, study_name="s", sampler=optuna.samplers.TPESampler(seed=3)
    )
    again.optimize(objective, n_trials=4)
    assert params(again)[:4] == params(straight)[:4]
    assert params(again)[4:] != params(straight)[4:]


def test_a_changed_tuning_command_is_refused(tmp_path, capsys, tuned_straight):
    out = tmp_path / "t"
    one = [
        "tune",
        "--controller",
        "smc",
        "--scenario",
        "table1-tuned",
        "--plant",
        "integer",
        "--trials",
        "1",
        "--quiet",
        "--out",
        str(out),
    ]
    assert main([*one, "--set", "simulation.t_end=0.05"]) == 0
    capsys.readouterr()
    assert main([*one, "--set", "simulation.t_end=0.06"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1
        and "is another search" in err[0]
        and "simulation.t_end=0.05 there, simulation.t_end=0.06 here" in err[0]
    ), err


@pytest.mark.parametrize("url", ["nosuchdb://x", "sqlite:////nonexistent/dir/t.db", "x"])
def test_a_storage_that_cannot_be_opened_is_one_line(tmp_path, capsys, url):
    out = tmp_path / "t"
    assert main([*TUNE, "--storage", url, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot open --storage" in err[0], err
    assert not out.exists()


def test_an_integer_dimension_is_searched_and_written_as_an_integer(tmp_path):
    with pytest.raises(ParameterError, match="integer search of horizon needs integer bounds"):
        SearchDim("horizon", 1.5, 4, integer=True)
    out = tmp_path / "t"
    argv = ["tune", "--controller", "mpc", "--scenario", "table1-rig", "--trials", "3"]
    assert main([*argv, "--set", "simulation.t_end=0.1", "--out", str(out), "--quiet"]) == 0
    record = json.loads((out / "search.json").read_text())
    horizons = [t["params"]["horizon"] for t in record["history"]]
    assert all(type(h) is int and 5 <= h <= 60 for h in horizons)
    best = record["best"]["gains"]["horizon"]
    assert type(best) is int
    assert load_scenario(out / "scenario.toml").controllers["mpc"]["horizon"] == best


def test_a_tied_dimension_sets_every_entry_of_its_vector_to_one_value(tmp_path):
    out = tmp_path / "t"
    argv = ["tune", "--controller", "proposed", "--scenario", "table1-fo", "--trials", "3"]
    params = ["--param", "Gamma[*]=3:300:log", "--param", "sigma[*]=0.01:1:log"]
    assert (
        main([*argv, *params, "--set", "simulation.t_end=0.05", "--out", str(out), "--quiet"]) == 0
    )
    record = json.loads((out / "search.json").read_text())
    first = record["history"][0]["params"]
    assert first == {"Gamma[*]": 30.2, "sigma[*]": 0.1}  # trial 0: the scenario's own gains
    for trial in record["history"]:
        gamma, sigma = trial["params"]["Gamma[*]"], trial["params"]["sigma[*]"]
        assert 3 <= gamma <= 300 and 0.01 <= sigma <= 1
    best = record["best"]["params"]
    tables = load_scenario(out / "scenario.toml").controllers["proposed"]
    assert list(tables["Gamma"]) == [best["Gamma[*]"]] * 4
    assert list(tables["sigma"]) == [best["sigma[*]"]] * 4


def test_a_tied_dimension_and_an_entry_of_the_same_vector_are_refused():
    from slfm_mujoco.studies.tune import resolve_space

    dims = (SearchDim("Gamma[*]", 1.0, 2.0), SearchDim("Gamma[2]", 1.0, 2.0))
    with pytest.raises(ParameterError, match=r"Gamma\[\*\] and an entry of Gamma both"):
        resolve_space("proposed", dims)
    with pytest.raises(ParameterError, match=r"Gamma\[\*\] and an entry of Gamma both"):
        resolve_space("proposed", dims[::-1])
