"""Ablations of the proposed design at its rig tuning: one ingredient off at a time.

``slfm study ablations`` (issue 31, item 5) runs the proposed design with the gains of its
committed rig tuning (``docs/fair_table2.json``, ``settings.rig.proposed``) on
``table2-rig``: as tuned (``proposed``) and once per variant of :data:`VARIANTS`, each on
the first ``budget.heldout`` plants of the fair Table 2's held-out set (its seed; the rig's
noise seed drawn too), so that every variant meets the same plants as the design and the
differences are paired (:func:`~slfm_mujoco.studies.fair_table2.ranked_tables`: the whole-run
RMSE, after settling, the band entry and the overshoot, each with its bootstrap 95 % and
the paired difference to the design), with P(every constraint held) and the torques.

The variants change one thing and retune nothing: the gains are the design's. So
``integer-orders`` compares the orders at equal gains (Γ and σ keep values tuned for
q_adapt = 0.76, whose effective rate changes with the order), not two tuned designs.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from slfm_mujoco.studies import steady_state
from slfm_mujoco.studies.fair_table2 import (
    HELDOUT_VARY,
    NOISE_VARY,
    NOMINAL_KEYS,
    SETTINGS,
    committed_record,
    gain_overrides,
    heldout_study,
    mean_ci,
    ranked_tables,
)
from slfm_mujoco.studies.montecarlo import Study, held_counts
from slfm_mujoco.studies.steady_state import Budget
from slfm_mujoco.studies.study_steps import Runner, sample_step

SETTING = "rig"
"""The fair Table 2's setting whose tuning and held-out plants the study uses."""
ZERO4 = [0.0, 0.0, 0.0, 0.0]
VARIANTS: dict[str, tuple[str, tuple[tuple[str, Any], ...]]] = {
    "no-network": (
        "no RBF network: Γ_i = 0, Ŵ_i(0) = 0 (Ŵ stays 0)",
        (("proposed.Gamma", ZERO4), ("proposed.W0", ZERO4)),
    ),
    "no-robust-term": (
        "no adaptive robust term: γ_i = 0, Λ_i(0) = 0 (Λ_i tanh(v_i/ϖ) stays 0)",
        (("proposed.gamma", ZERO4), ("proposed.Lambda0", ZERO4)),
    ),
    "quadratic": (
        "no barrier: k_bi² − v_i² replaced by k_bi² (the quadratic v_i²/(2 k_bi²))",
        (("proposed.lyapunov", "quadratic"),),
    ),
    "no-saturation-compensation": (
        "r_4 without b_4 (u_a − u_asked): the actuator's limit not compensated",
        (("proposed.saturation_compensation", False),),
    ),
    "integer-orders": (
        "q_filter = q_adapt = 1 at the same gains (not retuned)",
        (("proposed.q_filter", 1.0), ("proposed.q_adapt", 1.0)),
    ),
}
"""Variant name → (what it switches off, its overrides on the tuned gains)."""


BUDGETS = steady_state.BUDGETS
"""quick: the pipeline in seconds; subset: the first 50 held-out plants (6 × 50 runs of
20 s); full: all 1000 (the acceptance's paired set): the steady-state study's budgets."""


def _study(variant: str, budget: Budget, samples: int, seed: int) -> Study:
    record = committed_record()
    gains = gain_overrides("proposed", record["tables"]["settings"][SETTING]["proposed"]["gains"])
    extra = VARIANTS[variant][1] if variant != "proposed" else ()
    s = SETTINGS[SETTING]
    return heldout_study(
        s, s.scenario, "proposed", samples, seed, (*budget.overrides, *gains, *extra)
    )


def run_ablations(budget: Budget, root: Path, runner: Runner) -> dict[str, Any]:
    """The design and every variant on the nominal rig and the held-out plants in ``root``."""
    seed = committed_record()["budget"]["seeds"]["heldout"]
    nominal: dict[str, Any] = {}
    heldout: dict[str, Any] = {}
    rows_by_variant: dict[str, list[dict[str, Any]]] = {}
    for variant in ("proposed", *VARIANTS):
        one = dataclasses.replace(_study(variant, budget, 1, seed), vary=())
        (row,) = sample_step(one, root / "nominal" / variant, runner)
        nominal[variant] = {k: row[k] for k in NOMINAL_KEYS}
        rows = sample_step(_study(variant, budget, budget.heldout, seed), root / variant, runner)
        ok = [r for r in rows if r["status"] == "ok"]
        heldout[variant] = {
            **held_counts(rows),
            "peak_applied_torque": mean_ci([r["peak_applied_torque"] for r in ok]),
            "rms_applied_torque": mean_ci([r["rms_applied_torque"] for r in ok]),
            "total_variation_u": mean_ci([r["total_variation_u"] for r in ok]),
        }
        rows_by_variant[variant] = rows
    return {"nominal": nominal, "heldout": heldout, "ranked": ranked_tables(rows_by_variant)}


def identity(budget: Budget) -> dict[str, Any]:
    """What a rerun in the same ``--out`` must share (``study.json`` before the tables)."""
    record = committed_record()
    return {
        "study": "ablations",
        "setting": SETTING,
        "scenario": SETTINGS[SETTING].scenario,
        "budget": {
            "heldout": budget.heldout,
            "overrides": [list(kv) for kv in budget.overrides],
            "seeds": {"heldout": record["budget"]["seeds"]["heldout"]},
        },
        "gains_from": {
            "file": "slfm_mujoco/docs/fair_table2.json",
            "command": record["command"],
            "gains": record["tables"]["settings"][SETTING]["proposed"]["gains"],
        },
        "variants": {
            k: {"what": w, "set": [list(kv) for kv in o]} for k, (w, o) in VARIANTS.items()
        },
        "heldout_vary": {v.key: v.describe() for v in (*HELDOUT_VARY, NOISE_VARY)},
    }
