"""The fair Table 2's searches carried from the committed record, and only where they are
the very searches this budget asks for (issue 35: MPC and RL join without the four
designs' 1600 trials spent again)."""

import dataclasses
import json

import pytest

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.studies import fair_table2

FULL = fair_table2.BUDGETS["full"]
RECORD = json.loads(fair_table2.COMMITTED.read_text())


@pytest.mark.parametrize("setting", sorted(fair_table2.SETTINGS))
def test_the_committed_searches_are_carried_at_the_full_budget(setting):
    committed = RECORD["tables"]["settings"][setting]
    for name in fair_table2.SEARCHED:
        carried = fair_table2.carried_search(name, setting, FULL)
        if name not in committed:  # MPC, until a table that tuned it is committed
            assert carried is None
            continue
        entry = committed[name]
        assert carried["gains"] == entry["gains"]
        assert carried["objective"] == entry["objective"]
        assert carried["feasible_trials"] == entry["feasible_trials"]
        assert carried["committed_nominal"] == entry["nominal"]
        assert carried["carried_from"] == entry.get(
            "carried_from", {"command": RECORD["command"], "wall_s": RECORD["wall_s"]}
        )


@pytest.mark.parametrize(
    "change",
    [
        {"trials": 199},
        {"noise_seeds": 2},
        {"tuning_seed": 1},
        {"noise_seed": 2},
        {"overrides": (("simulation.t_end", 1.0),)},
    ],
)
def test_another_budget_searches_again(change):
    budget = dataclasses.replace(FULL, **change)
    assert fair_table2.carried_search("proposed", "rig", budget) is None
    assert fair_table2.carried_search("proposed", "rig", FULL) is not None


def test_a_carried_search_whose_run_moved_is_refused():
    fair_table2.check_same_rmse("rig/dsc", 0.0084, 0.0084)
    fair_table2.check_same_rmse("rig/dsc", 0.0084 * (1 + 1e-14), 0.0084)
    with pytest.raises(SlfmError, match="rig/dsc: a fresh run gives RMSE"):
        fair_table2.check_same_rmse("rig/dsc", 0.0084 * (1 + 1e-9), 0.0084)
    with pytest.raises(SlfmError):
        fair_table2.check_same_rmse("rig/dsc", None, 0.0084)


def test_rls_budget_is_its_policy_files_training():
    t = fair_table2.training("rl")
    assert t["policy"] == "table1-rig.npz"
    assert t["timesteps"] > 0 and t["simulated_seconds"] > 0
    assert fair_table2.identity(FULL)["budget"]["training"]["rl"] == t
    assert set(fair_table2.identity(FULL)["budget"]["trials"]) == set(fair_table2.SEARCHED)
