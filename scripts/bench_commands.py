"""Wall time of whole ``slfm`` commands beside their floors (issue 34 item 5), and trace sizes.

Each command runs REPEATS times in a fresh process; the best wall time is printed beside
its floors (``python -c pass``, ``import numpy``, ``import numba``, ``import mujoco``), so
that a loaded machine shows in the floors too. Only ratios compare across machines.

    python scripts/bench_commands.py [--repeats 3] [--out DIR]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FLOORS = {
    "python -c pass": [sys.executable, "-c", "pass"],
    "import numpy": [sys.executable, "-c", "import numpy"],
    "import numba": [sys.executable, "-c", "import numba"],
    "import mujoco": [sys.executable, "-c", "import mujoco"],
}
SLFM = [sys.executable, "-c", "import sys; from slfm_mujoco.cli import entry; sys.exit(entry())"]
"""The ``slfm`` console script, as its entry point runs it."""
BAD_INPUT = {
    "slfm --help": ["--help"],
    "slfm simulate --scenario nope": ["simulate", "--scenario", "nope"],
    "slfm simulate --set plant.k_s=-1": ["simulate", "--set", "plant.k_s=-1"],
    "slfm simulate --plant nope": ["simulate", "--plant", "nope"],
    "slfm simulate --settle abc": ["simulate", "--settle", "abc"],
}
"""Commands that must answer fast (target 0.5 s): help and one-line errors, exit 0 or 2."""


def best(argv: list[str], repeats: int) -> tuple[float, int]:
    """The best wall time [s] of ``argv`` over ``repeats`` runs, and its exit code."""
    times, code = [], 0
    for _ in range(repeats):
        began = time.perf_counter()
        code = subprocess.run(argv, capture_output=True, check=False).returncode
        times.append(time.perf_counter() - began)
    return min(times), code


def main() -> None:
    """Print each floor and command with its best wall time."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default=None, help="run directory of the simulate (default tmp)")
    args = parser.parse_args()
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    print(f"{'what':48s} {'best [s]':>9s}  exit")
    for name, argv in FLOORS.items():
        wall, code = best(argv, args.repeats)
        print(f"floor  {name:41s} {wall:9.3f}  {code}")
    for name, argv in BAD_INPUT.items():
        wall, code = best([*SLFM, *argv], args.repeats)
        print(f"fast   {name:41s} {wall:9.3f}  {code}  (target 0.5 s)")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out or Path(tmp) / "run")
        # The first run compiles or loads the kernels' cache; the best of the rest counts.
        for full in (False, True):
            flag = ["--full-trace"] if full else []
            argv = [*SLFM, "simulate", "--scenario", "table1-tuned", "--quiet", "--out", str(out)]
            best([*argv, *flag], 1)
            wall, code = best([*argv, *flag], args.repeats)
            size = (out / "trace.npz").stat().st_size / 1e6
            label = f"20 s simulate table1-tuned{' --full-trace' if full else ''}"
            print(f"run    {label:41s} {wall:9.3f}  {code}  trace.npz {size:.2f} MB (target 1.5 s)")


if __name__ == "__main__":
    main()
