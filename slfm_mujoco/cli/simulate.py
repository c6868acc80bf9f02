"""slfm simulate: one closed-loop run; writes trace.npz and metrics.json."""

from __future__ import annotations

import argparse
from pathlib import Path

from slfm_mujoco.cli.common import parse_assignments, print_json
from slfm_mujoco.control import check_controller, controllers
from slfm_mujoco.control.proposed import FORMS
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.plants import check_plant, plants
from slfm_mujoco.sim.run_dir import check_out, write_run

DEFAULT_SCENARIO = "table1-tuned"


def _fmt(value: float | None) -> str:
    return "— (the run ended before the settling time)" if value is None else f"{value:.4f} rad"


def add_run_options(p: argparse.ArgumentParser, default_scenario: str = DEFAULT_SCENARIO) -> None:
    """Options shared by ``simulate`` and ``compare``."""
    p.add_argument(
        "--scenario",
        default=default_scenario,
        help=f"built-in name (see slfm scenarios) or PATH.toml (default {default_scenario})",
    )
    p.add_argument(
        "--plant",
        default="mujoco",
        metavar="PLANT",
        help=f"plant: {', '.join(plants())} (default mujoco)",
    )
    p.add_argument(
        "--segments", type=int, default=None, help="beam segments N for --plant beam (default 10)"
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a scenario field, e.g. plant.k_s=5 or proposed.c=[10,40,40,40] (repeatable)",
    )
    add_settle_option(p)
    add_full_trace_option(p)
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def add_settle_option(p: argparse.ArgumentParser) -> None:
    """``--settle SECONDS``: the same as ``--set simulation.settle=SECONDS``."""
    p.add_argument(
        "--settle",
        type=float,
        default=None,
        metavar="SECONDS",
        help="start of the settled window of the 'after settling' metrics (default "
        "2 s, or half the run for runs of 4 s or less; refused if it leaves no "
        "samples)",
    )


def add_full_trace_option(p: argparse.ArgumentParser) -> None:
    """``--full-trace``: every trace.npz in the full format (slfm_mujoco/sim/trace.py)."""
    p.add_argument(
        "--full-trace",
        action="store_true",
        help="write trace.npz in full: every signal float64, plain .npy members that "
        "numpy.load reads alone (default compact: the signals only drawn on a grid of "
        "1e-6 of their range, where no figure can tell, the rest bit for bit, packed; "
        "the metrics are the same either way)",
    )


def overrides(args: argparse.Namespace) -> dict:
    """The scenario overrides of ``--set`` and ``--settle``."""
    out = parse_assignments(args.set)
    if getattr(args, "settle", None) is not None:
        out["simulation.settle"] = args.settle
    return out


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``simulate``."""
    p = sub.add_parser("simulate", help="run one controller on one plant", description=__doc__)
    add_run_options(p)
    p.add_argument(
        "--controller",
        default="proposed",
        metavar="NAME",
        help=f"controller: {', '.join(controllers())} (default proposed; more with "
        "slfm_mujoco.register_controller or an entry point)",
    )
    p.add_argument(
        "--form",
        choices=FORMS,
        default=None,
        help="proposed controller: corrected (default) or printed (as in the paper)",
    )
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="run directory to write (default runs/SCENARIO-PLANT-CONTROLLER)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Exit 0 once the run is written, whatever its status; 2 for bad input.

    A detected divergence or barrier breach is a result, reported in metrics.json.
    """
    if args.form is not None and args.controller != "proposed":
        raise SlfmError(f"--form applies to --controller proposed only, not to {args.controller!r}")
    check_plant(args.plant)
    check_controller(args.controller)
    scenario = load_scenario(args.scenario, overrides(args))
    out = check_out(
        args.out
        if args.out is not None
        else Path("runs") / f"{scenario.name}-{args.plant}-{args.controller}"
    )
    # The engine (numba, MuJoCo, llvmlite) loads once the input is known to be good.
    from slfm_mujoco.sim.closed_loop import simulate

    options = {"form": args.form} if args.controller == "proposed" else {}
    result = simulate(
        scenario,
        args.plant,
        args.controller,
        segments=args.segments,
        progress=not args.quiet,
        **options,
    )
    write_run(out, result, args.full_trace)
    if args.json:
        print_json(result.metrics)
    else:
        m = result.metrics
        after = f"after {m['settle_time']:g} s"
        print(
            f"{args.controller} on {args.plant}, scenario {scenario.name}: {m['status']} "
            f"({m['message']})"
        )
        if m["rmse"] is not None:
            print(
                f"  rmse {m['rmse']:.5f} rad, {after} {_fmt(m['rmse_after_settle'])}; "
                f"max |S1| {m['max_abs_error']:.4f} rad, "
                f"{after} {_fmt(m['max_abs_error_after_settle'])}"
            )
            band = m["band_entry_time"]
            print(
                f"  start-up: in ±0.02 rad from "
                f"{'never (outside at the end)' if band is None else f'{band:.3f} s'}, "
                f"overshoot {m['overshoot']:.4f} rad"
            )
            print(
                f"  max |x3| {m['max_abs_tip_deflection']:.4f} rad, {after} "
                f"{_fmt(m['max_abs_tip_deflection_after_settle'])}, "
                f"peak |u| {m['peak_torque']:.3f} N·m, constraints "
                f"{'satisfied' if m['constraints_satisfied'] else 'NOT satisfied'}"
            )
            rig = scenario.rig
            if rig.actuator != "ideal":
                unit = "V" if rig.actuator == "dc_motor" else "N·m"
                print(
                    f"  rig: saturated {100 * (m['saturation_fraction'] or 0.0):.2f} % of updates, "
                    f"input peak {m['peak_actuator_input']:.3f} {unit} (limit "
                    f"±{rig.control_limit:g}), applied torque peak "
                    f"{m['peak_applied_torque']:.3f} / RMS {m['rms_applied_torque']:.3f} N·m, "
                    f"TV(u) {m['total_variation_u']:.4g} N·m/s"
                )
        if m["controller_report"]:
            print(f"  {args.controller}: {report_line(m['controller_report'])}")
        print(f"  wrote {out}/")
    return 0


def report_line(report: dict) -> str:
    """A controller's report in one line; times (keys with ``time`` or ``period``) in ms."""
    return ", ".join(
        f"{k} {1e3 * v:.3f} ms" if ("time" in k or "period" in k) else f"{k} {v}"
        for k, v in report.items()
    )
