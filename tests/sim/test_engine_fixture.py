"""Same results: every trace array of today's engine equals the recorded reference.

``tests/fixtures/engine_traces.npz`` holds the traces of every built-in scenario with every
built-in controller on every plant it supports (short runs; rig noise included), recorded
with the numpy engine before the compiled one replaced it
(``tests/fixtures/record_traces.py``). Each array must equal its reference to 1e-12
relative to the reference array's largest magnitude (rounding of a reordered sum, not a
changed rule); statuses and messages must be the same strings.

One exception, by the mathematics: the controller signals of the update at which a run
stopped for a barrier breach. There k_b² − v² has just crossed zero, the signals hold
1/(k_b² − v²) and their condition number is unbounded, so the reference's own rounding
(numpy's SIMD sums, fused multiply-adds) moves them by more than 1e-12 (z of
``table1-rig|mujoco|proposed|batch`` sample 0 by 1.7e-12, while every earlier update
agrees to 9e-15). That column is compared through the stop message (|v_i| and k_bi to 4
digits); every other column of those signals at 1e-12 as usual.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "fixtures"))
import record_traces  # noqa: E402

RTOL = 1e-12
REFERENCE = np.load(record_traces.FIXTURE) if record_traces.FIXTURE.exists() else None
CASES = list(record_traces.cases())


def _close(got: np.ndarray, want: np.ndarray) -> bool:
    if got.shape != want.shape:
        return False
    scale = float(np.max(np.abs(want))) if want.size else 0.0
    return bool(np.all(np.abs(got - want) <= RTOL * scale))


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_trace_equals_the_recorded_reference(case):
    key, scenarios, plant, ctrl, segments = case
    got = record_traces.arrays(key, record_traces.run(scenarios, plant, ctrl, segments))
    want = {
        k: REFERENCE[k][...]
        for k in REFERENCE.files
        if k.startswith(key + "|")
        and k[len(key) + 1 :].split("|")[0] in ("error",) + tuple(map(str, range(9)))
    }
    assert sorted(got) == sorted(want)
    for k in want:
        sample = k.rsplit("|", 1)[0]
        if "|ctrl/" in k and str(want[f"{sample}|status"]).startswith("barrier_breach"):
            got[k], want[k] = got[k][..., :-1], want[k][..., :-1]  # the singular column
    bad = [
        k
        for k in want
        if (got[k].dtype.kind == "U" and str(got[k]) != str(want[k]))
        or (got[k].dtype.kind != "U" and not _close(got[k], want[k]))
    ]
    assert not bad, f"differ from the reference: {bad}"
