"""Natural frequencies of the clamped N-segment beam against N, and their errors (issue 6).

Usage: python scripts/beam_frequencies.py OUT.png [--segments 2 3 5 10 20 40 80] [--modes 3]

Writes a two-panel PNG: (a) ω_n [rad/s] against N with the Euler–Bernoulli values as
dashed lines; (b) |ω_n/ω_n,EB − 1| against N, log-log, with a slope −2 guide. Prints the
table (the same as ``slfm beam-frequencies``) and, with --open-loop, the beam-vs-lumped
open-loop comparison of :func:`slfm_mujoco.sim.open_loop.open_loop_beam_vs_lumped`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.outputs.comparisons import beam_frequency_figure
from slfm_mujoco.outputs.plotting import save_figure
from slfm_mujoco.plant.beam import BeamParams, frequency_table
from slfm_mujoco.sim.open_loop import open_loop_beam_vs_lumped


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="PNG file to write")
    parser.add_argument("--segments", type=int, nargs="+", default=[2, 3, 5, 10, 20, 40, 80])
    parser.add_argument("--modes", type=int, default=3)
    parser.add_argument(
        "--open-loop",
        action="store_true",
        help="also print beam (N = 10) vs lumped vs reduced, 5 s open loop",
    )
    args = parser.parse_args(argv)
    try:
        table = frequency_table(BeamParams.from_plant(), tuple(args.segments), args.modes)
    except SlfmError as exc:
        print(f"beam_frequencies: error: {exc}", file=sys.stderr)
        return 2
    print(
        f"{'N':>5}"
        + "".join(
            f"{'w' + str(k + 1) + ' [rad/s]':>14}{'rel. error':>12}" for k in range(args.modes)
        )
    )
    for i, n in enumerate(table.segments):
        print(
            f"{n:5d}"
            + "".join(
                f"{table.frequencies[i, k]:14.5f}{table.errors[i, k]:+12.3e}"
                for k in range(args.modes)
            )
        )
    print(f"{'EB':>5}" + "".join(f"{w:14.5f}{'':12}" for w in table.exact))
    save_figure(beam_frequency_figure(table), args.out, dpi=150)
    print(f"wrote {args.out}")
    if args.open_loop:
        report = open_loop_beam_vs_lumped()
        print(
            f"open loop, multisine + step torque, {report['duration']:g} s at "
            f"dt = {report['timestep']:g} s, peak |x1| = {report['tip_angle_peak']:.3f} rad:"
        )
        for pair in ("beam_lumped", "beam_reduced", "lumped_reduced"):
            r = report[pair]
            print(
                f"  {pair:15s} x1: max {r['max_x1']:.3e} rad, RMS {r['rms_x1']:.3e} rad;"
                f"  x3: max {r['max_x3']:.3e} rad, RMS {r['rms_x3']:.3e} rad"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
