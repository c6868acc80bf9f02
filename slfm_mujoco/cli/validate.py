"""slfm validate: the MuJoCo plant against the exact solution of the integer-order model."""

from __future__ import annotations

import argparse

from slfm_mujoco.cli.common import plant_assignments, print_json
from slfm_mujoco.plant.model import INTEGRATORS, build_model
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.sim.validate import LINEARIZATION_TOL, TRAJECTORY_TOL, run_validation


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``validate``."""
    p = sub.add_parser(
        "validate", help="check the MuJoCo plant against the exact model", description=__doc__
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="plant.KEY=VALUE",
        help="override a plant parameter, as in simulate: plant.b_eq, plant.j_eq, "
        "plant.j_l, plant.k_s, plant.link_length (repeatable)",
    )
    p.add_argument("--duration", type=float, default=5.0, help="run length [s] (default 5)")
    p.add_argument(
        "--timestep", type=float, default=None, help="physics step [s] (default the model's, 1e-4)"
    )
    p.add_argument(
        "--integrator",
        choices=sorted(INTEGRATORS),
        default=None,
        help="MuJoCo integrator (default the model's, rk4)",
    )
    p.add_argument("--model", default=None, metavar="PATH", help="MJCF file to check instead")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the checks; 0 if within tolerance, 1 if not."""
    params = PlantParams.from_mapping(plant_assignments(args.set))
    model = None
    if args.model is not None:
        model = build_model(params, path=args.model, **_step_options(args))
    report = run_validation(params, args.duration, args.timestep, args.integrator, model=model)
    if args.json:
        print_json(report.as_dict())
    else:
        verdict = "PASS" if report.passed else "FAIL"
        print(
            f"MuJoCo ({report.integrator}, dt = {report.timestep:g} s) vs exact solution, "
            f"{report.duration:g} s of multisine + step torque:"
        )
        print(f"  max |dtheta| = {report.max_abs_theta:.3e} rad")
        print(f"  max |dalpha| = {report.max_abs_alpha:.3e} rad")
        print(f"  max |dy|     = {report.max_abs_tip:.3e} rad   (tolerance {TRAJECTORY_TOL:g})")
        print("Continuous-time linearization (finite differences of qacc) vs analytical A, B:")
        print(
            f"  A rel = {report.a_rel:.3e}, B rel = {report.b_rel:.3e}, "
            f"eigenvalues rel = {report.eig_rel:.3e}   (tolerance {LINEARIZATION_TOL:g})"
        )
        print(verdict)
    return 0 if report.passed else 1


def _step_options(args: argparse.Namespace) -> dict:
    return {
        k: v
        for k, v in (("timestep", args.timestep), ("integrator", args.integrator))
        if v is not None
    }
