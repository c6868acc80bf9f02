"""Peak memory (RSS) of `slfm montecarlo` against the number of samples (issue 23, item 4).

Each measurement is one fresh process running the CLI with one worker (so the whole study
is in the measured process); its peak RSS is ``ru_maxrss`` from ``os.wait4``.

    python scripts/bench_study_memory.py real 1000            # 0.5 s runs on the MuJoCo plant
    python scripts/bench_study_memory.py stub 1000 100000     # simulation replaced by a stub

``stub`` replaces the two per-sample calls (``sample_scenario``, ``run_samples``) by a
stand-in that returns rows of the same columns at once, so that 100 000 samples take
minutes instead of hours: what it measures is everything that scales with the number of
samples (seeds, blocks, block files, samples.csv, summary, figures), not the simulation,
whose memory is per block and the same at any size. Prints one line per size.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

ARGS = [
    "montecarlo",
    "--samples",
    "{n}",
    "--set",
    "simulation.t_end=0.5",
    "--vary",
    "plant.k_s=normal(1,0.1)",
    "--vary",
    "plant.j_l=normal(1,0.1)",
    "--workers",
    "1",
    "--quiet",
    "--out",
    "{out}",
]

STUB = """
import math
import sys

from slfm_mujoco.studies import montecarlo

def sample_scenario(study, values):
    return values

def run_samples(study, scenarios):
    out = []
    for v in scenarios:
        r = math.fmod(v["plant.k_s"] * 1e3, 1.0)
        out.append({"status": "ok", "t_end": 0.5, "rmse": 0.1 + 0.01 * r,
                    "max_abs_error": 0.2 * r, "max_abs_error_after_settle": 0.01 * r,
                    "max_abs_tip_deflection_after_settle": 0.001 * r, "peak_torque": 50 + r,
                    "peak_applied_torque": 50 + r, "saturation_fraction": 0.0,
                    "total_variation_u": 100 * r, "constraints_satisfied": r < 0.9,
                    "constraint_ratio": [r, r / 2, r / 3, r / 4],
                    "message": "completed 500 control steps"})
    return out

montecarlo.sample_scenario = sample_scenario
montecarlo.run_samples = run_samples
"""

RUN = "import sys; from slfm_mujoco.cli import main; sys.exit(main(sys.argv[1:]))"


def measure(mode: str, n: int) -> tuple[float, float]:
    """(peak RSS [MiB], wall [s]) of one study of ``n`` samples."""
    with tempfile.TemporaryDirectory() as tmp:
        argv = [a.format(n=n, out=f"{tmp}/mc") for a in ARGS]
        code = (STUB if mode == "stub" else "") + RUN
        start = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-c", code, *argv])
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
        if os.waitstatus_to_exitcode(status) != 0:
            raise SystemExit(f"{mode} {n}: exit {os.waitstatus_to_exitcode(status)}")
        lines = sum(1 for _ in open(f"{tmp}/mc/samples.csv")) - 1
        assert lines == n, (lines, n)
    return usage.ru_maxrss / 1024, wall


def main() -> None:
    mode, sizes = sys.argv[1], [int(s) for s in sys.argv[2:]]
    if mode not in ("real", "stub"):
        raise SystemExit("usage: bench_study_memory.py real|stub N ...")
    for n in sizes:
        rss, wall = measure(mode, n)
        print(
            f"{mode} {n} samples: peak RSS {rss:.1f} MiB, wall {wall:.1f} s "
            f"({n / wall:.1f} samples/s)",
            flush=True,
        )


if __name__ == "__main__":
    main()
