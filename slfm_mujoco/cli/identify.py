"""slfm identify: fit the plant's parameters to a rig's recording (mujoco.sysid).

RECORDING is a CSV file (columns t [s], u, theta [rad], alpha [rad]; u a voltage on a
dc_motor rig, a torque otherwise) or a run directory of slfm simulate. A CSV file with a
reference column r and a '# controller = state_feedback' line (and its gains) is replayed
in closed loop, the rig's loop rolled out by the compiled engine; otherwise the recorded
input is replayed open loop. Writes, as one unit, DIR/scenario.toml (the scenario with the
fitted values, runnable as it is), DIR/identified.json (each key's value, 95 % interval
and start, the condition number, the residual RMS on the fit and validation windows and
over the reading noise, warnings, predictions), DIR/fit.png and DIR/predict-N.png. A key
the recording does not determine is reported unidentifiable (exit 0: it is a result).
Needs the extra sysid.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from slfm_mujoco.cli.common import parse_assignments, print_json


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``identify``."""
    from slfm_mujoco.identify.fit import FIT_KEYS

    p = sub.add_parser(
        "identify", help="fit plant parameters to a recording (mujoco.sysid)", description=__doc__
    )
    p.add_argument("recording", metavar="RECORDING", help="CSV file or slfm simulate run dir")
    p.add_argument(
        "--scenario",
        default="quanser-rig",
        help="the starting model: built-in name or PATH.toml (default quanser-rig)",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a scenario key of the starting model (repeatable)",
    )
    p.add_argument(
        "--fit",
        action="append",
        metavar="KEY",
        required=True,
        help=f"a key to fit (repeatable): {', '.join(FIT_KEYS)}",
    )
    p.add_argument(
        "--window",
        default=None,
        metavar="A:B",
        help="fit the samples with A <= t <= B [s] (default: all; A or B may be "
        "left out: the start, the end)",
    )
    p.add_argument(
        "--validate",
        default=None,
        metavar="A:B",
        help="leave A <= t <= B [s] out of the fit and report the residual there (default: none)",
    )
    p.add_argument(
        "--optimizer",
        choices=("mujoco", "scipy"),
        default="mujoco",
        help="least-squares backend of mujoco.sysid (default mujoco; scipy for a closed-loop "
        "fit of friction, which mujoco.minimize stops short of: DESIGN §7)",
    )
    p.add_argument(
        "--max-iters",
        type=int,
        default=50,
        metavar="N",
        help="optimizer iterations at most (default 50)",
    )
    p.add_argument(
        "--channels",
        default="theta,alpha",
        metavar="LIST",
        help="readings the fit compares: theta,alpha (default) or theta (the hub alone)",
    )
    p.add_argument(
        "--open-loop",
        action="store_true",
        help="replay the recorded input open loop even if the recording has its reference",
    )
    p.add_argument(
        "--predict",
        action="append",
        metavar="REC",
        help="a held-out closed-loop recording to predict with the fitted model (repeatable)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="directory to write")
    p.add_argument("--json", action="store_true", help="print identified.json")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Fit, write DIR, print the table; 0 (unidentifiable keys included), 2 for bad input."""
    from slfm_mujoco.errors import SlfmError
    from slfm_mujoco.identify import fit as ident
    from slfm_mujoco.identify import replay
    from slfm_mujoco.identify.recording import parse_window, read_recording
    from slfm_mujoco.outputs.identify import fit_figure, prediction_figure
    from slfm_mujoco.outputs.plotting import save_figure
    from slfm_mujoco.scenario.scenario import load_scenario
    from slfm_mujoco.sim.run_dir import RunDirectory, check_out
    from slfm_mujoco.sim.trace import write_json

    if args.max_iters < 1:
        raise SlfmError(f"--max-iters must be >= 1, got {args.max_iters}")
    out = check_out(args.out)
    for path in [args.recording, *(args.predict or ())]:
        source = Path(path).expanduser().resolve()
        if source == out.resolve() or out.resolve() in source.parents:
            raise SlfmError(
                f"--out {args.out!r} would replace the recording {path!r}; "
                "write the calibration elsewhere"
            )
    recording = read_recording(args.recording)
    held_out = [read_recording(path) for path in args.predict or ()]
    for rec in held_out:
        if not rec.closed_loop:
            raise SlfmError(
                f"--predict {rec.source!r} has no reference column r: a prediction replays "
                "a closed-loop recording (its gains and reference)"
            )
        replay.loop_controller_name(rec)
    overrides = parse_assignments(args.set)
    scenario = load_scenario(
        args.scenario, {**parse_assignments(recording.assignments), **overrides}
    )
    ident.check_fit_keys(args.fit, scenario)
    window = parse_window(args.window, "--window", recording.duration)
    validate = parse_window(args.validate, "--validate", recording.duration)
    result = ident.identify(
        recording,
        scenario,
        args.fit,
        window,
        validate,
        args.optimizer,
        args.max_iters,
        open_loop=args.open_loop,
        channels=tuple(c.strip() for c in str(args.channels).split(",")),
    )
    summary = ident.result_json(result, recording, scenario, window, validate)
    predictions = []
    for rec in held_out:  # each with its own gains, the fitted values and the --set keys
        fitted = load_scenario(
            args.scenario,
            {**parse_assignments(rec.assignments), **overrides, **result.values},
        )
        predictions.append(replay.predict(rec, fitted, result.noise, ident.START_TOLERANCE))
    summary["predictions"] = [p.as_dict() for p in predictions]
    for w in result.warnings + [p.warning for p in predictions if p.warning]:
        print(f"slfm identify: warning: {w}", file=sys.stderr)
    with RunDirectory(args.out) as stage:
        (stage / "scenario.toml").write_text(
            ident.identified_toml(scenario, result, recording.source)
        )
        write_json(stage / "identified.json", summary)
        save_figure(fit_figure(result, recording, window, validate), stage / "fit.png")
        for i, p in enumerate(predictions, start=1):
            save_figure(prediction_figure(p), stage / f"predict-{i}.png")
    if args.json:
        print_json(summary)
        return 0
    print(
        f"slfm identify: {len(recording)} samples of {recording.source}, scenario "
        f"{scenario.name}, optimizer {args.optimizer}"
    )
    print(f"  {'key':<18} {'start':>12} {'fitted':>12} {'95 % interval':>27}")
    for key, p in summary["parameters"].items():
        lo, hi = (f"{v:.6g}" if v is not None else "inf" for v in p["interval_95"])
        flag = "" if p["identifiable"] else "  UNIDENTIFIABLE"
        print(
            f"  {key:<18} {p['start']:>12.6g} {p['value']:>12.6g} [{lo:>12}, {hi:>12}] "
            f"{p['unit']}{flag}"
        )
    cond = summary["condition_number"]
    print(
        f"  condition number of the (relative) Jacobian: {'inf' if cond is None else f'{cond:.4g}'}"
    )
    rms = summary["residual_rms_rad"]
    for name in ("fit", "validate"):
        if rms[name] is not None:
            print(
                f"  residual RMS on the {name} window: theta {rms[name]['theta']:.3g} rad, "
                f"alpha {rms[name]['alpha']:.3g} rad"
            )
    noise = summary["reading_noise_rad"]
    print(f"  (reading noise: theta {noise['theta']:.3g} rad, alpha {noise['alpha']:.3g} rad)")
    for key in summary["unidentifiable"]:
        print(
            f"  {key} is unidentifiable from this recording: "
            f"{summary['parameters'][key]['unidentifiable_because']}; scenario.toml keeps "
            "the fitted value, but the recording does not determine it"
        )
    ratio = summary["residual_to_noise"]
    print(
        f"  residual over the reading noise: theta {ratio['theta']:.3g}, alpha "
        f"{ratio['alpha']:.3g} ({'explained' if result.explains else 'NOT explained'}; "
        f"loop: {result.loop})"
    )
    for p in predictions:
        print(
            f"  predicted {p.source}: NRMSE theta {p.nrmse[0]:.3f}, alpha {p.nrmse[1]:.3f}; "
            f"mode {p.mode_hz:.3f} Hz (measured {p.measured_mode_hz:.3f} Hz)"
        )
    figures = "".join(f", predict-{i}.png" for i in range(1, len(predictions) + 1))
    print(f"  wrote {args.out}/scenario.toml, identified.json, fit.png{figures}")
    return 0
