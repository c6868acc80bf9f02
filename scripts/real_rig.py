"""Calibrate on a real rig's recording and predict its others (ASEN 2003 Lab 6 files).

Usage: python scripts/real_rig.py DATA_DIR --fit NAME [--predict NAME ...] [--key KEY ...]
       [--with-fit-gains] [--json] [--out DIR]

DATA_DIR is a local copy of ``Lab 6: Rotary Arm/`` of the public repository
BenHagenau/ASEN2003 (no licence: never commit its files). Each file is read in the lab's
own format (tab-separated, ``%`` header; time [ms], hub angle [rad], tip deflection [m],
hub rate [rad/s], tip velocity [m/s], reference [rad], voltage [V], K1..K4), turned into a
closed-loop recording (α = d/L, the rates for the start state, the reference, and the
lab's law V = K1 (r − θ) − K2 d − K3 θ̇ − K4 ḋ as ``state_feedback`` with
k = (K1, −K2 L, −K3, −K4 L)) in a temporary folder, and calibrated with
``slfm identify --scenario asen2003-rig`` (closed loop, the keys of ``--key``), predicting
each ``--predict`` file with its own gains. The data-sheet model's predictions are printed
beside the fitted model's, and each prediction's held hub levels (where the hub stopped
after each step of the reference, measured and predicted) with their share of the
prediction's squared error. ``--with-fit-gains`` also replays each predicted file with the
fit file's gains (the fitted model, the predicted file's reference and start): how far the
gains alone move the model's held levels. ``--json`` prints
``{"fitted": {...}, "predictions": [...]}``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from slfm_mujoco.cli import main as slfm
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.identify import fit as ident
from slfm_mujoco.identify import replay
from slfm_mujoco.identify.recording import Recording, read_recording, write_recording
from slfm_mujoco.scenario.scenario import load_scenario

SCENARIO = "asen2003-rig"
LINK_LENGTH = 0.45
"""L [m] of the lab's data sheet: α = d / L."""
KEYS = ("plant.friction", "plant.breakaway", "plant.hub_bias", "rig.motor_gain")
"""Fitted by default: the hub's dry friction and bias and the motor's gain: what sets where
the hub stops (the link's K_s, J_l stay the data sheet's, its mode checked on the
predictions)."""
START = ("plant.friction=0.015", "plant.breakaway=0.06")
"""Where the fit starts the dry friction (the data sheet has none): what the P files show
at the hub's stops, 0.09 V and 0.4 V held at rest times K_g K_m/R_m (RIG.md)."""
CHANNELS = "theta"
"""What the fit compares by default: the hub. The gauge's readings are printed to 1 mm
(2.2 mrad of α against a 5-7 mm ringing) and the ringing's phase over 10 s turns the
residual in K_s and J_l into a washboard; the link's mode is checked on the prediction."""
COLUMNS = 11
"""Columns of a lab file that are read: time .. K4."""


def lab_recording(path: Path) -> Recording:
    """The lab file at ``path`` as a closed-loop recording (module docstring)."""
    try:
        data = np.loadtxt(path, comments="%", usecols=range(COLUMNS), ndmin=2)
    except (OSError, ValueError) as exc:
        raise SlfmError(f"{path}: not a lab recording of ASEN 2003 Lab 6 ({exc})") from None
    if data.shape[0] < 20:
        raise SlfmError(f"{path}: {data.shape[0]} rows; a lab recording has 10,000")
    gains = data[:, 7:11]
    if np.ptp(gains, axis=0).max() > 0:
        raise SlfmError(f"{path}: the gains K1..K4 change during the recording")
    k1, k2, k3, k4 = gains[0]
    k = [float(v) + 0.0 for v in (k1, -k2 * LINK_LENGTH, -k3, -k4 * LINK_LENGTH)]
    t = (data[:, 0] - data[0, 0]) / 1000.0
    return Recording(
        t=t,
        u=data[:, 6],
        theta=data[:, 1],
        alpha=data[:, 2] / LINK_LENGTH,
        source=path.name,
        r=data[:, 5],
        rates=np.stack([data[:, 3], data[:, 4] / LINK_LENGTH]),
        settings=("controller = state_feedback", f"state_feedback.k = {k!r}"),
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path, metavar="DATA_DIR", help="local copy of Lab 6")
    parser.add_argument("--fit", required=True, metavar="NAME", help="the file to fit")
    parser.add_argument("--predict", action="append", default=[], metavar="NAME")
    parser.add_argument("--key", action="append", metavar="KEY", help=f"default {KEYS}")
    parser.add_argument("--max-iters", type=int, default=120, help="(scipy: evaluations)")
    parser.add_argument("--optimizer", choices=("mujoco", "scipy"), default="scipy")
    parser.add_argument(
        "--channels",
        default=CHANNELS,
        help=f"readings fitted (default {CHANNELS}: the gauge prints 1 mm, RIG.md)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a start value of the fit (e.g. plant.friction=0.01), passed to slfm identify",
    )
    parser.add_argument(
        "--with-fit-gains",
        action="store_true",
        help="also replay each predicted file with the fit file's gains",
    )
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--out", type=Path, default=None, help="slfm identify's output dir")
    args = parser.parse_args(argv)
    try:
        if not args.data.is_dir():
            raise SlfmError(f"DATA_DIR {str(args.data)!r} is not a directory")
        names = [args.fit, *args.predict]
        recordings = {name: lab_recording(args.data / name) for name in names}
    except SlfmError as exc:
        print(f"real_rig: error: {exc}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        paths = {}
        for name, rec in recordings.items():
            paths[name] = Path(tmp) / f"{name}.csv"
            write_recording(paths[name], rec)
        out = args.out if args.out is not None else Path(tmp) / "identified"
        argv_id = ["identify", str(paths[args.fit]), "--scenario", SCENARIO, "--json"]
        for key in args.key or KEYS:
            argv_id += ["--fit", key]
        for name in args.predict:
            argv_id += ["--predict", str(paths[name])]
        for item in START + tuple(args.set):
            argv_id += ["--set", item]
        argv_id += ["--max-iters", str(args.max_iters), "--optimizer", args.optimizer]
        argv_id += ["--channels", args.channels]
        argv_id += ["--out", str(out)]
        buffer = io.StringIO()
        with contextlib.redirect_stdout(buffer):
            code = slfm(argv_id)
        if code != 0:
            return code
        summary = json.loads(buffer.getvalue())
        sheet = []
        for name in args.predict:  # the data sheet's model, each file with its own gains
            rec = read_recording(paths[name])
            scenario = load_scenario(SCENARIO, dict(_assign(rec.assignments)))
            sigma = ident.reading_noise(scenario)
            sheet.append(replay.predict(rec, scenario, sigma, ident.START_TOLERANCE))
        fitted = {k: p["value"] for k, p in summary["parameters"].items()}
        swapped = [
            _with_gains(read_recording(paths[name]), recordings[args.fit], fitted)
            for name in args.predict
            if args.with_fit_gains
        ]
    rows = []
    for name, p, s in zip(args.predict, summary["predictions"], sheet, strict=True):
        rows.append(
            {
                "file": name,
                "nrmse_theta": p["nrmse"]["theta"],
                "nrmse_alpha": p["nrmse"]["alpha"],
                "mode_hz": p["mode_hz"],
                "measured_mode_hz": p["measured_mode_hz"],
                "datasheet_nrmse_theta": float(s.nrmse[0]),
                "datasheet_nrmse_alpha": float(s.nrmse[1]),
                "datasheet_mode_hz": s.mode_hz,
                "held_share_of_theta_mse": p["held_share_of_theta_mse"],
                "held_levels_rad": [[h["measured"], h["predicted"]] for h in p["held_levels_rad"]],
            }
        )
    for row, w in zip(rows, swapped, strict=False):
        row["with_fit_gains"] = {
            "nrmse_theta": float(w.nrmse[0]),
            "held_levels_rad": [h.predicted for h in w.held],
        }
    if args.json:
        print(json.dumps({"fitted": fitted, "predictions": rows}, indent=2))
        return 0
    print(f"fitted to {args.fit} (closed loop, {summary['loop']}):")
    for key, p in summary["parameters"].items():
        lo, hi = (f"{v:.5g}" if v is not None else "inf" for v in p["interval_95"])
        print(f"  {key:<18} {p['value']:.5g}  [{lo}, {hi}]  (start {p['start']:.5g})")
    ratio = summary["residual_to_noise"]
    print(f"  residual / reading noise: theta {ratio['theta']:.3g}, alpha {ratio['alpha']:.3g}")
    print(
        f"  {'file':<28} {'NRMSE θ':>8} {'NRMSE α':>8} {'mode':>7} {'measured':>8}  sheet θ"
        "  held share"
    )
    for r in rows:
        print(
            f"  {r['file']:<28} {r['nrmse_theta']:8.3f} {r['nrmse_alpha']:8.3f} "
            f"{r['mode_hz']:7.3f} {r['measured_mode_hz']:8.3f}  {r['datasheet_nrmse_theta']:.3f}"
            f"  {r['held_share_of_theta_mse']:10.2f}"
        )
    print("  held hub levels [rad], measured / predicted, per step of the reference:")
    for r in rows:
        levels = ", ".join(f"{m:+.3f}/{q:+.3f}" for m, q in r["held_levels_rad"])
        print(f"  {r['file']:<28} {levels}")
        if "with_fit_gains" in r:
            w = r["with_fit_gains"]
            levels = ", ".join(f"{q:+.3f}" for q in w["held_levels_rad"])
            print(
                f"  {'  with the fit file’s gains':<28} {levels}  (NRMSE θ {w['nrmse_theta']:.3f})"
            )
    return 0


def _with_gains(rec: Recording, gains_of: Recording, fitted: dict[str, float]):
    """``rec`` replayed on the fitted model with the gains of the recording ``gains_of``."""
    items = dict(_assign(rec.assignments))
    items.update(_assign(gains_of.assignments))
    items.update(fitted)
    scenario = load_scenario(SCENARIO, items)
    sigma = ident.reading_noise(scenario)
    return replay.predict(rec, scenario, sigma, ident.START_TOLERANCE)


def _assign(items):
    from slfm_mujoco.cli.common import parse_assignments

    return parse_assignments(items).items()


if __name__ == "__main__":
    sys.exit(main())
