"""slfm linearize: the scenario's linearized plant (eq. 8) in python-control.

Prints the poles, zeros and DC gain of u → tip angle y, on the scenario's [rig] (the
actuator's input, the link damping, the delay as a Padé element); with --loop lqr also the
continuous-time LQR state feedback with the scenario's [lqr] weights, designed on its
[model] (slfm_mujoco.interop.linear), its loop's gain and phase margins (broken at the plant
input) and the closed loop's poles and DC gain. Needs the extra control.
"""

from __future__ import annotations

import argparse

from slfm_mujoco.cli.common import parse_assignments, print_json

LOOPS = ("none", "lqr")


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``linearize``."""
    p = sub.add_parser(
        "linearize", help="linearized plant and LQR loop in python-control", description=__doc__
    )
    p.add_argument(
        "--scenario",
        default="table1-tuned",
        help="built-in scenario or TOML path (default table1-tuned)",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a scenario key, e.g. plant.k_s=5",
    )
    p.add_argument(
        "--loop",
        choices=LOOPS,
        default="lqr",
        help="linear loop to analyse (default lqr; none: the plant only)",
    )
    p.add_argument("--bode", metavar="OUT.png", default=None, help="write a Bode plot")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def _complex(pairs: list[list[float]]) -> str:
    return ", ".join(f"{re:.6g}{im:+.6g}j" if im else f"{re:.6g}" for re, im in pairs) or "none"


def _number(value: float | None, unit: str = "") -> str:
    return "inf" if value is None else f"{value:.6g}{unit}"


def run(args: argparse.Namespace) -> int:
    """Print the summary (and write the Bode plot); 0 always, bad input exits 2."""
    from slfm_mujoco.interop.linear import bode_figure, linear_summary, lqr_gain
    from slfm_mujoco.outputs.plotting import save_figure
    from slfm_mujoco.scenario.scenario import load_scenario
    from slfm_mujoco.sim.closed_loop import make_controller

    scenario = load_scenario(args.scenario, parse_assignments(args.set))
    params, rig = scenario.plant, scenario.rig
    sim = scenario.simulation
    period = rig.sample_period(sim.dt, sim.control_period)
    k = None
    if args.loop == "lqr":
        gains = make_controller("lqr", scenario).gains  # the [lqr] table, validated
        # Designed on the controllers' [model], analysed on the physics' [plant].
        k = lqr_gain(scenario.model, gains.state_weights, gains.torque_weight)
    summary = linear_summary(params, k, rig, period)
    if args.bode is not None:
        save_figure(bode_figure(params, k, rig=rig, sample_period=period), args.bode)
    if args.json:
        print_json(
            {"scenario": scenario.name, "loop": args.loop, **summary.as_dict(), "bode": args.bode}
        )
        return 0
    print(f"plant u -> y (tip angle) of {scenario.name}, eq. 8 with its rig; u: {summary.input}")
    print(f"poles: {_complex(summary.poles)} [1/s]")
    if summary.delay:
        print(
            f"delay: {summary.delay:.6g} s, in the loop as a first-order Padé element (pole "
            f"{summary.delay_pade_pole:.6g} [1/s])"
        )
    print(f"zeros: {_complex(summary.zeros)}")
    for note in summary.notes:
        print(f"note: {note}")
    unit = " rad/V" if summary.input.startswith("voltage") else " rad/(N m)"
    print(
        f"DC gain: {_number(summary.dc_gain, unit)}"
        + (" (a pole at 0: the hub is a free rotor)" if summary.dc_gain is None else "")
    )
    if k is not None:
        print(
            "LQR u = -K (x - (r, 0, 0, 0)), K = ["
            + ", ".join(f"{v:.6g}" for v in summary.gain or ())
            + "]"
        )
        crossing = (
            "(the phase never reaches -180 deg)"
            if summary.phase_crossover is None
            else f"at {summary.phase_crossover:.6g} rad/s"
        )
        print(
            f"gain margin: {_number(summary.gain_margin)} {crossing}; phase margin: "
            f"{_number(summary.phase_margin_deg, ' deg')} at "
            f"{_number(summary.gain_crossover, ' rad/s')}"
        )
        print(f"closed-loop poles: {_complex(summary.closed_loop_poles or [])} [1/s]")
        print(f"closed-loop DC gain r -> y: {_number(summary.closed_loop_dc_gain)}")
    if args.bode is not None:
        print(f"wrote {args.bode}")
    return 0
