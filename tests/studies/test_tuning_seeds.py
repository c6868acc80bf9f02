"""The tuning-seed study (issue 31, item 4): seed 0 is the committed tuning, an ordering
survives only when every seed's paired interval is on one side of 0, and the quick budget
end to end (slow)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.studies import tuning_seeds
from slfm_mujoco.studies.fair_table2 import committed_record


def test_seed_0_of_the_fair_tables_designs_is_their_committed_tuning():
    full = tuning_seeds.BUDGETS["full"]
    rig = committed_record()["tables"]["settings"]["rig"]
    for name in ("proposed", "dsc", "smc", "lqr"):
        entry = tuning_seeds._committed(name, 0, full)
        assert entry is not None and entry["gains"] == rig[name]["gains"]
    assert tuning_seeds._committed("mpc", 0, full) is None  # not in the committed table
    assert tuning_seeds._committed("lqr", 1, full) is None
    assert tuning_seeds._committed("lqr", 0, tuning_seeds.BUDGETS["quick"]) is None
    assert full.fair(2).tuning_seed == 2 and full.fair(2).heldout_seed == 2026


def test_an_ordering_survives_only_when_every_seed_agrees():
    rng = np.random.default_rng(5)
    base = rng.uniform(0.01, 0.02, 200)
    columns = {
        0: {"proposed": list(base), "dsc": list(base - 0.001), "lqr": list(base + 1e-6)},
        1: {"proposed": list(base), "dsc": list(base - 0.002), "lqr": list(base - 1e-6)},
    }
    pairs = {(p["a"], p["b"]): p for p in tuning_seeds.orderings(columns)}
    assert pairs["proposed", "dsc"]["better_in_every_seed"] == "dsc"
    assert pairs["dsc", "lqr"]["better_in_every_seed"] == "dsc"
    assert pairs["proposed", "lqr"]["better_in_every_seed"] is None  # the seeds disagree
    d = pairs["proposed", "dsc"]["b_minus_a"][1]
    assert d["mean"] == pytest.approx(-0.002, rel=1e-9) and d["n"] == 200
    columns[1]["dsc"][0] = None  # an unfinished run drops out of that pair only
    assert tuning_seeds.orderings(columns)[0]["b_minus_a"][1]["n"] == 199


@pytest.mark.slow
def test_the_quick_study_ranks_every_seed_on_the_same_plants(tmp_path):
    out = tmp_path / "seeds"
    argv = ["study", "tuning-seeds", "--budget", "quick", "--workers", "1", "--quiet"]
    assert main([*argv, "--out", str(out)]) == 0
    record = json.loads((out / "study.json").read_text())
    seeds = record["tables"]["seeds"]
    assert list(seeds) == ["seed0", "seed1"]
    for s in seeds.values():
        assert set(s["controllers"]) == set(tuning_seeds.CONTROLLERS)
        assert set(s["ranking"]["rmse"]) <= set(tuning_seeds.CONTROLLERS)
    assert (out / "tuning_seeds.md").read_text().count("|") > 50
    assert (out / "tuning_seeds.png").is_file()
