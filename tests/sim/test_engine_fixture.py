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
digits); every other column of those signals at 1e-12 as usual. The same holds for the
update at which a run stopped for divergence: the controller is then growing without
bound (DSC on the beam, |u| × 10 per update), and its outputs of that update (u, the
signals, the actuator input and the applied torque) are compared through the message.

The reference is the numpy engine's on the machine it was recorded on, whose numpy found
the x86-64-v4 (AVX-512) SIMD level. Runs with the rig's observer hold it only there: its
gain solves a discrete Riccati equation whose closed-loop poles sit at |λ| = 0.996, and
scipy's ``solve_discrete_are`` returns it to about 1e-10 (its rounding depends on the
OpenBLAS kernels the CPU selects: the Haswell and Sandybridge kernels differ by 2.8e-10
in the gain), which moves the traces by up to 6e-11. On another machine those runs are
skipped, naming why; the compiled loop's rig arithmetic is still checked there against
itself run as Python (``tests/sim/test_compiled.py``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "fixtures"))
import record_traces  # noqa: E402

RTOL = 1e-12
RECORDED_SIMD = "X86_V4"
"""The SIMD level numpy found on the machine the reference was recorded on."""


def _simd_found() -> set[str]:
    try:
        return set(np.show_config(mode="dicts")["SIMD Extensions"]["found"])
    except (TypeError, KeyError):  # a numpy without the dict form
        return set()


REFERENCE = np.load(record_traces.FIXTURE) if record_traces.FIXTURE.exists() else None
CASES = list(record_traces.cases())


def _close(got: np.ndarray, want: np.ndarray) -> bool:
    if got.shape != want.shape:
        return False
    scale = float(np.max(np.abs(want))) if want.size else 0.0
    return bool(np.all(np.abs(got - want) <= RTOL * scale))


UNBOUNDED = ("u", "rig/control", "rig/u_applied")
"""The outputs that, with the controller's signals, grow without bound at a divergence."""


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_trace_equals_the_recorded_reference(case):
    key, scenarios, plant, ctrl, segments = case
    if scenarios[0].rig.velocity == "observer" and RECORDED_SIMD not in _simd_found():
        pytest.skip(
            "the observer's Riccati gain (and so this trace) holds the reference "
            f"only on a {RECORDED_SIMD} machine, where it was recorded (see above)"
        )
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
        status = str(want.get(f"{sample}|status", ""))
        if (
            "|ctrl/" in k
            and status.startswith(("barrier_breach", "diverged"))
            or (status.startswith("diverged") and k.rsplit("|", 1)[1] in UNBOUNDED)
        ):
            got[k], want[k] = got[k][..., :-1], want[k][..., :-1]  # the singular column
    bad = [
        k
        for k in want
        if (got[k].dtype.kind == "U" and str(got[k]) != str(want[k]))
        or (got[k].dtype.kind != "U" and not _close(got[k], want[k]))
    ]
    assert not bad, f"differ from the reference: {bad}"


@pytest.mark.skipif(REFERENCE is None, reason="no recorded fixture")
def test_cases_are_the_recorded_scenarios():
    """cases() names exactly the fixture's scenarios, each still a built-in scenario.

    A scenario added after the recording has no reference (it would fail on missing keys);
    one dropped from the tuple would silently stop being compared.
    """
    from slfm_mujoco.scenario.scenario import builtin_scenarios

    in_file = {k.split("|")[0] for k in REFERENCE.files if "|batch|" not in k}
    assert set(record_traces.RECORDED_SCENARIOS) == in_file
    assert set(record_traces.RECORDED_SCENARIOS) <= set(builtin_scenarios())
    keys = {c[0] for c in CASES}
    assert all(any(k.startswith(f"{key}|") for k in REFERENCE.files) for key in keys)
