"""The ablations (issue 31, item 5): each switch does what it says, the study pairs the plants."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.control import proposed
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.studies import ablations


def _p(kc: np.ndarray, barrier: float = 1.0, compensate: float = 1.0, nn: int = 3) -> np.ndarray:
    rng = np.random.default_rng(5)
    return proposed.PARAMS.pack(
        b=[1.0, 1.0, 1.0, 40.0],
        c=[3.0, 20.0, 30.0, 40.0],
        beta=[30.0, 60.0, 90.0],
        gamma=[0.1] * 4,
        tau=[0.03] * 4,
        Gamma=[5.0] * 4,
        sigma=[0.1] * 4,
        xi=0.8,
        eta=1.5,
        varpi=0.1,
        omega1=2.0,
        omega4=300.0,
        drift=1.0,
        kc_mean=kc,
        kc_amp=[0.0] * 4,
        kc_freq=1.0,
        Lambda0=[0.0] * 4,
        W0=[0.0] * 4,
        barrier=barrier,
        compensate=compensate,
        centers=rng.uniform(-1, 1, (nn, 8)),
    )


def _kernel(p: np.ndarray, y: np.ndarray, x: np.ndarray, du: float = 0.0):
    deriv, sig = np.zeros_like(y), np.zeros(proposed.SIGNAL.size)
    u = proposed.evaluate_kernel(0.3, x, y, p, np.array([0.1, 0.2]), du, deriv, sig)
    return u, deriv, sig


def _state(nn: int = 3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(6)
    return rng.uniform(-0.3, 0.3, proposed.STATE.size + 4 * nn), rng.uniform(-0.5, 0.5, 4)


def test_the_quadratic_form_is_the_barrier_with_k_b_squared_plus_v_squared():
    """k_b² − v² → k_b²: the barrier kernel at k_b'² = k_b² + v² gives the same step."""
    y, x = _state()
    kc = np.array([2.0, 6.0, 1.0, 9.0])
    _, _, sig = _kernel(_p(kc), y, x)
    kb, v = sig[proposed.SIG_KB : proposed.SIG_KB + 4], sig[proposed.SIG_V : proposed.SIG_V + 4]
    shifted = kc - kb + np.sqrt(kb**2 + v**2)  # k_c' with k_b' = sqrt(k_b² + v²)
    quad = _kernel(_p(kc, barrier=0.0), y, x)
    barrier = _kernel(_p(shifted), y, x)
    assert quad[0] == pytest.approx(barrier[0], rel=1e-12)
    np.testing.assert_allclose(quad[1], barrier[1], rtol=1e-12, atol=1e-12)


def test_without_saturation_compensation_r4_ignores_the_actuators_error():
    y, x = _state()
    kc = np.array([2.0, 6.0, 1.0, 9.0])
    on = _kernel(_p(kc), y, x, du=0.7)[1]
    off = _kernel(_p(kc, compensate=0.0), y, x, du=0.7)[1]
    ideal = _kernel(_p(kc), y, x, du=0.0)[1]
    np.testing.assert_array_equal(off, ideal)
    assert on[proposed.Y_R + 3] - ideal[proposed.Y_R + 3] == pytest.approx(40.0 * 0.7)


def test_the_switches_are_checked_and_the_designs_on_y_refuse_them():
    with pytest.raises(ParameterError, match="proposed.lyapunov"):
        proposed.ProposedGains(lyapunov="log")
    with pytest.raises(ParameterError, match="saturation_compensation must be true or false"):
        proposed.ProposedGains(saturation_compensation="no")
    assert proposed.ProposedGains(Gamma=[0.0] * 4).Gamma == (0.0,) * 4
    with pytest.raises(ParameterError, match=r"Gamma must be 4 numbers >= 0"):
        proposed.ProposedGains(Gamma=[-1.0] * 4)
    from slfm_mujoco.control.output_proposed import OutputProposedGains

    with pytest.raises(ParameterError, match="four-step design"):
        OutputProposedGains(lyapunov="quadratic")


def test_the_quick_ablations_pair_every_variant_with_the_design(tmp_path):
    out = tmp_path / "abl"
    assert main(["study", "ablations", "--budget", "quick", "--out", str(out), "--quiet"]) == 0
    record = json.loads((out / "study.json").read_text())
    assert list(record["tables"]["heldout"]) == ["proposed", *ablations.VARIANTS]
    paired = record["tables"]["ranked"]["rmse"]["paired_vs_proposed"]
    for name, entry in paired.items():
        finished = record["tables"]["heldout"][name]["finished"]
        assert entry is None or entry["n"] == finished, name
    drawn = {}
    for name in ("proposed", "no-network"):
        with open(out / name / "samples.csv", newline="") as f:
            rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
        drawn[name] = [
            [r[k] for k in r if k.startswith(("plant.", "rig.")) or k == "seed"] for r in rows
        ]
    assert len(drawn["proposed"]) == ablations.BUDGETS["quick"].heldout
    assert drawn["proposed"] == drawn["no-network"]  # the same plants
    b = ablations._study("no-network", ablations.BUDGETS["quick"], 3, 2026)  # noqa: SLF001
    assert dict(b.overrides)["proposed.Gamma"] == [0.0] * 4
