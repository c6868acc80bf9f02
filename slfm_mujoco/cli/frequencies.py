"""slfm beam-frequencies: the clamped N-segment beam against Euler–Bernoulli."""

from __future__ import annotations

import argparse
import math

from slfm_mujoco.cli.common import plant_assignments, print_json
from slfm_mujoco.plant.beam import CALIBRATIONS, BeamParams, default_timestep, frequency_table
from slfm_mujoco.plant.params import PlantParams


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``beam-frequencies``."""
    p = sub.add_parser(
        "beam-frequencies", help="natural frequencies of the beam plant vs N", description=__doc__
    )
    p.add_argument(
        "--segments",
        type=int,
        nargs="+",
        default=[5, 10, 20, 40],
        metavar="N",
        help="segment counts (default 5 10 20 40)",
    )
    p.add_argument("--modes", type=int, default=3, help="modes to list, 1..4 (default 3)")
    p.add_argument(
        "--set",
        action="append",
        metavar="plant.KEY=VALUE",
        help="override a lumped parameter the beam is calibrated from, as in "
        "simulate: plant.j_l, plant.k_s, plant.link_length (repeatable)",
    )
    p.add_argument(
        "--match",
        choices=CALIBRATIONS,
        default="static",
        help="calibration to the lumped model (default static)",
    )
    p.add_argument("--json", action="store_true", help="print the table as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the table; 0 always (bad input raises SlfmError, exit 2)."""
    params = PlantParams.from_mapping(plant_assignments(args.set))
    beam = BeamParams.from_plant(params, match=args.match)
    table = frequency_table(beam, tuple(args.segments), args.modes)
    steps = {n: default_timestep(n, beam, params) for n in table.segments}
    if args.json:
        out = table.as_dict()
        out["default_timestep"] = [steps[n] for n in table.segments]
        print_json(out)
        return 0
    print(
        f"Clamped beam L = {beam.length:g} m, EI = {beam.ei:.5g} N m^2, "
        f"rhoA = {beam.rho_a:.5g} kg/m ({args.match} calibration)"
    )
    print(
        "Euler-Bernoulli: "
        + ", ".join(f"w{k + 1} = {w:.4f} rad/s" for k, w in enumerate(table.exact))
    )
    header = (
        "    N  "
        + "".join(
            f"{'w' + str(k + 1) + ' [rad/s]':>14}{'error':>11}{'order':>7}"
            for k in range(args.modes)
        )
        + "   default dt [s]"
    )
    print(header)
    for i, n in enumerate(table.segments):
        cells = []
        for k in range(args.modes):
            w, e = table.frequencies[i, k], table.errors[i, k]
            order = table.orders[i - 1, k] if i > 0 else float("nan")
            if not math.isfinite(w):
                cells.append(f"{'-':>14}{'':18}")
                continue
            order_cell = f"{order:7.3f}" if math.isfinite(order) else f"{'-':>7}"
            cells.append(f"{w:14.5f}{e:+11.3e}{order_cell}")
        print(f"{n:5d}  " + "".join(cells) + f"   {steps[n]:g}")
    return 0
