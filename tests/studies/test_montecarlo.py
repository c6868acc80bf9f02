"""Monte Carlo studies: seeds independent of sharding and executor, summary, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.closed_loop import simulate
from slfm_mujoco.studies.montecarlo import (
    GridAxis,
    Study,
    Vary,
    block_count,
    block_range,
    nominal_values,
    rows_to_csv,
    run_study,
    sample_seeds,
    sample_values,
    wilson_interval,
)

QUICK = (("simulation.t_end", 0.2),)


def quick_study(**changes) -> Study:
    fields = dict(
        scenario="table1-tuned",
        samples=3,
        seed=7,
        overrides=QUICK,
        block=2,
        vary=(Vary.parse("plant.k_s=normal(1,0.1)"), Vary.parse("proposed.c=uniform(0.8,1.2)")),
        grid=(GridAxis.parse("plant.b_eq=0.5:0.7:2"),),
    )
    fields.update(changes)
    return Study(**fields)


def test_wilson_interval_matches_a_hand_computation():
    # 8 of 10, z = 1.96: p = 0.8, center (0.8 + z²/20)/(1 + z²/10) = 0.71674,
    # half-width z/(1 + z²/10)·sqrt(0.016 + z²/400) = 0.22658 (Wilson 1927; the tabulated
    # interval is 0.490 .. 0.943).
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.71674 - 0.22658, abs=2e-5)
    assert hi == pytest.approx(0.71674 + 0.22658, abs=2e-5)
    lo, hi = wilson_interval(0, 10)  # z²/(n + z²) = 0.27753 at the edge
    assert lo == 0.0 and hi == pytest.approx(3.8415 / 13.8415, abs=1e-4)
    # The edges exactly at 0 and n successes, for every n (the formula's rounding at
    # 0/1000 left 2e-19 above 0)
    for n in (1, 7, 50, 1000, 12345):
        assert wilson_interval(0, n)[0] == 0.0 and wilson_interval(n, n)[1] == 1.0
        assert wilson_interval(0, n)[1] == pytest.approx(1.0 - wilson_interval(n, n)[0])


def test_relative_normal_draws_have_the_asked_mean_and_spread():
    study = Study(
        scenario="table1-tuned",
        samples=4000,
        seed=1,
        vary=(
            Vary.parse("plant.k_s=normal(1,0.1)"),
            Vary.parse("plant.j_l=abs:uniform(0.03,0.04)"),
        ),
    )
    nominal = nominal_values(study)
    seeds = sample_seeds(study)
    draws = np.array(
        [
            [sample_values(study, nominal, i, seeds[i])[k] for k in study.keys]
            for i in range(study.size)
        ]
    )
    k_s = draws[:, 0] / nominal["plant.k_s"]
    se = 0.1 / np.sqrt(study.size)
    assert abs(k_s.mean() - 1.0) < 4 * se
    assert abs(k_s.std() - 0.1) < 0.01
    assert draws[:, 1].min() >= 0.03 and draws[:, 1].max() < 0.04
    assert abs(draws[:, 1].mean() - 0.035) < 4 * 0.01 / np.sqrt(12 * study.size)


def test_grid_is_full_factorial_and_blocks_cover_every_sample_once():
    study = quick_study(
        samples=2,
        grid=(GridAxis.parse("plant.b_eq=0.5:0.7:2"), GridAxis.parse("plant.j_eq=0.01:0.02:3")),
    )
    assert study.size == 12
    nominal = nominal_values(study)
    seeds = sample_seeds(study)
    points = {
        (v["plant.b_eq"], v["plant.j_eq"])
        for v in (sample_values(study, nominal, i, seeds[i]) for i in range(12))
    }
    assert len(points) == 6
    for block in (1, 5, 12, 13):
        blocked = quick_study(samples=2, block=block, grid=study.grid)
        parts = [block_range(blocked, k) for k in range(block_count(blocked))]
        assert sorted(i for part in parts for i in part) == list(range(12))
        assert all(len(part) == block for part in parts[:-1])
    assert len(set(seeds.tolist())) == 12
    # seed_i from the spawn key alone is the i-th child of SeedSequence(seed).spawn(size)
    children = np.random.SeedSequence(study.seed).spawn(study.size)
    assert seeds.tolist() == [int(c.generate_state(1, dtype=np.uint64)[0]) for c in children]


@pytest.fixture(scope="module")
def one_worker():
    return run_study(quick_study(), workers=1)


@pytest.fixture(scope="module")
def one_worker_csv(one_worker):
    return rows_to_csv(one_worker.rows)


def test_each_row_is_the_single_run_of_its_sample(one_worker):
    # Samples run in batches of two; each row must be what `simulate` gives alone.
    study = quick_study()
    for row in one_worker.rows[::2]:
        values = {
            "plant.k_s": row["plant.k_s"],
            "plant.b_eq": row["plant.b_eq"],
            "proposed.c": [row[f"proposed.c[{j}]"] for j in range(4)],
        }
        alone = simulate(load_scenario(study.scenario, {**dict(study.overrides), **values}))
        for name in ("status", "rmse", "peak_torque", "max_abs_error", "t_end"):
            assert row[name] == alone.metrics[name], name


def test_one_and_two_workers_give_identical_samples(one_worker_csv):
    assert block_count(quick_study()) == 3
    assert rows_to_csv(run_study(quick_study(), workers=2).rows) == one_worker_csv
    lines = one_worker_csv.splitlines()
    assert len(lines) == 1 + 6 and lines[0].startswith("sample,seed,plant.k_s,proposed.c[0]")


def test_dask_local_cluster_gives_identical_samples(one_worker_csv):
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        assert rows_to_csv(run_study(quick_study(), dask=client).rows) == one_worker_csv
        assert (
            rows_to_csv(run_study(quick_study(), dask=cluster.scheduler_address).rows)
            == one_worker_csv
        )


def test_summary_counts_and_worst_sample():
    # plant.k_s = abs:uniform(-1, 1): about half the draws are invalid plants (K_s <= 0),
    # recorded as such; they are the worst samples and never "held".
    study = quick_study(samples=6, grid=(), vary=(Vary.parse("plant.k_s=abs:uniform(-1,1)"),))
    result = run_study(study, workers=1)
    statuses = result.summary["statuses"]
    invalid = sum(1 for r in result.rows if r["plant.k_s"] <= 0)
    assert statuses.get("invalid", 0) == invalid and 0 < invalid < 6
    held = sum(1 for r in result.rows if r["constraints_satisfied"])
    assert result.summary["p_constraints_held"] == held / 6
    assert result.summary["worst_sample"]["status"] != "ok"


def test_montecarlo_cli_writes_study(tmp_path, capsys):
    out = tmp_path / "mc"
    rc = main(
        [
            "montecarlo",
            "--samples",
            "2",
            "--seed",
            "3",
            "--set",
            "simulation.t_end=0.2",
            "--vary",
            "plant.k_s=normal(1,0.1)",
            "--grid",
            "plant.b_eq=0.5:0.7:2",
            "--grid",
            "plant.j_l=0.03:0.032:2",
            "--workers",
            "1",
            "--quiet",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    assert sorted(p.name for p in (out / "figures").iterdir()) == [
        "histograms.png",
        "metric_vs_key.png",
        "success_map.png",
    ]
    assert len((out / "samples.csv").read_text().splitlines()) == 1 + 8
    assert "P(all constraints held)" in capsys.readouterr().out


def test_montecarlo_table_in_a_scenario_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(
        'extends = "table1-tuned"\n[simulation]\nt_end = 0.2\n'
        '[montecarlo]\nsamples = 2\ncontroller = "smc"\n'
        '[montecarlo.vary]\n"plant.k_s" = "normal(1, 0.05)"\n'
    )
    out = tmp_path / "mc"
    assert (
        main(
            ["montecarlo", "--scenario", str(path), "--workers", "1", "--quiet", "--out", str(out)]
        )
        == 0
    )
    text = (out / "samples.csv").read_text().splitlines()
    assert len(text) == 3 and "plant.k_s" in text[0]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--vary", "plant.kk=normal(1,0.1)"], "unknown scenario key 'plant.kk'"),
        (["--vary", "plant.k_s=gauss(1,0.1)"], "unknown distribution 'gauss'"),
        (["--vary", "plant.k_s=normal(1,-0.1)"], "sd must be >= 0"),
        (["--vary", "plant.k_s=uniform(2,1)"], "needs a < b"),
        (["--samples", "0"], "samples must be an integer in [1, 100000], got 0"),
        (["--grid", "plant.k_s=1:2"], "--grid expects KEY=a:b:n"),
        (["--workers", "0"], "workers must be an integer in [1, "),
        (["--workers", "100000"], "workers must be an integer in [1, "),
        (["--samples", "2", "--grid", "plant.k_s=1:2:100000"], "runs, over the most"),
        (["--dask", "tcp://127.0.0.1:9"], "cannot reach a Dask scheduler"),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, args, message):
    out = tmp_path / "mc"
    rc = main(["montecarlo", "--samples", "2", "--quiet", "--out", str(out), *args])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and err.count("\n") == 1
    assert not out.exists()


def test_vary_parse_rejects_garbage():
    with pytest.raises(SlfmError, match="KEY=DIST"):
        Vary.parse("plant.k_s")


def test_samples_are_those_of_models_compiled_from_mjcf(monkeypatch):
    """samples.csv is the same with each sample's model written into a compiled copy
    (plant.model.lumped_model) as with each compiled from its MJCF (the former way).

    Varies every written key (K_s, J_l, J_eq, B_eq, the rig's link damping) and one that
    is not (the link length: a new geometry, compiled).
    """
    import slfm_mujoco.plant.mujoco_plant as mujoco_plant
    from slfm_mujoco.plant.model import build_model

    study = quick_study(
        samples=4,
        grid=(),
        overrides=(*QUICK, ("rig.link_damping", 0.02), ("plant.link_length", 0.5)),
        vary=tuple(
            Vary.parse(f"{key}=normal(1,0.1)")
            for key in (
                "plant.k_s",
                "plant.j_l",
                "plant.j_eq",
                "plant.b_eq",
                "rig.link_damping",
                "plant.link_length",
            )
        ),
    )
    written = rows_to_csv(run_study(study, workers=1).rows)
    monkeypatch.setattr(
        mujoco_plant,
        "lumped_model",
        lambda params, timestep, integrator, rig: build_model(
            params, timestep, integrator, rig=rig
        ),
    )
    assert rows_to_csv(run_study(study, workers=1).rows) == written
