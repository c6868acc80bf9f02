"""DSC, SMC and LQR on the beam's redefined output y = θ + λ x3, tuned as the proposed design.

The tuning budget (BEAM.md §12), the same for each baseline and the same kind of budget the
proposed design on y got (§11): a grid of 4 × 3 × 2 × 9 = 216 gain sets on the beam's
linearization (``beam_linear.py``: N = 5, 10, 20 at ζ = 0.034 and N = 10 at ζ = 0.01), the
gain sets with every closed-loop root in Re s < 0 on all four kept and ranked by their
worst rightmost root, and 12 of them, evenly spaced along that ranking, narrowed by two
1 s runs, ``table1-beam-rig`` and ``table1-beam`` at ζ = 0.01 (the start transient, where
the x2 bound is tightest): the one whose runs both finish with the smallest largest
constraint ratio wins. 24 short runs are more than the proposed design's narrowing got (a
handful), so the budget errs in the baselines' favour. (Ranking by the
linear margin alone and keeping the best 5 picked fast gains whose start breaks k_c2, as
c1 = 12 did for the proposed design.) Then every design (the proposed one with its
shipped gains) runs 20 s on ``table1-beam`` (N = 10), N = 20, ζ = 0.01 and
``table1-beam-rig``.

    python scripts/beam_baselines.py --tune     # the grids, the narrowing, the chosen gains
    python scripts/beam_baselines.py --runs     # the table of BEAM.md §12 (scenario gains)
    python scripts/beam_baselines.py --runs --designs dsc_y --only "table1-beam N=20"
"""

from __future__ import annotations

import argparse
import itertools
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import beam_linear  # noqa: E402

from slfm_mujoco.errors import SlfmError  # noqa: E402
from slfm_mujoco.scenario.scenario import load_scenario  # noqa: E402
from slfm_mujoco.sim.closed_loop import simulate  # noqa: E402

BEAMS = ((5, 0.034), (10, 0.034), (20, 0.034), (10, 0.01))
"""(N, ζ) of the linearized beams every gain set must hold (the proposed design's)."""
KAPPA = (0.0, 3.0, 6.0, 12.0, 20.0, 30.0, 40.0, 60.0, 80.0)
"""The 9 values of the deflection gain κ [1/s] (DSC, SMC)."""
GRIDS = {
    # c1, c2, τ = 1/β (the proposed grid's c2 and β; c1 down to the shipped 3), κ
    "dsc_y": {
        "c": [(c1, c2) for c1 in (3.0, 5.0, 10.0, 20.0) for c2 in (20.0, 40.0, 80.0)],
        "filter_tau": (1 / 60, 1 / 150),
        "kappa": KAPPA,
    },
    # λ_s (as c1), k/φ (the reaching rate, as c2: the linearization sees only k/φ), φ, κ
    "smc_y": {
        "pole_rate": [(p, r) for p in (3.0, 5.0, 10.0, 20.0) for r in (20.0, 40.0, 80.0)],
        "boundary": (0.3, 1.0),
        "kappa": KAPPA,
    },
    # Q_y on the y error (Bryson 0.06 ... 0.002 rad) and R, ẏ weight, deflection weight
    "lqr_y": {
        "q_r": [(q, r) for q in (2.8e2, 2.5e3, 2.25e4, 2.0e5) for r in (0.004, 0.04, 0.4)],
        "q_dy": (1.0, 100.0),
        "q_3": tuple(494.0 * 10.0**k for k in np.linspace(-4, 4, 9)),
    },
}
RUNS = {
    "table1-beam N=10": ("table1-beam", 10, {}),
    "table1-beam N=20": ("table1-beam", 20, {}),
    "table1-beam zeta=0.01": ("table1-beam", 10, {"rig.link_damping": 0.01}),
    "table1-beam-rig": ("table1-beam-rig", 10, {}),
}
"""The four runs of the comparison: (scenario, N, overrides)."""
DESIGNS = ("proposed_y", "dsc_y", "smc_y", "lqr_y")


def grid(name: str) -> list[dict]:
    """The 216 gain overrides of controller ``name`` (:data:`GRIDS`)."""
    g = GRIDS[name]
    if name == "dsc_y":
        return [
            {"c": c, "filter_tau": t, "kappa": k}
            for c, t, k in itertools.product(g["c"], g["filter_tau"], g["kappa"])
        ]
    if name == "smc_y":
        return [
            {"pole": p, "k": r * phi, "boundary": phi, "kappa": k}
            for (p, r), phi, k in itertools.product(g["pole_rate"], g["boundary"], g["kappa"])
        ]
    return [
        {"weights": (q, d, q3, 0.04), "torque_weight": r}
        for (q, r), d, q3 in itertools.product(g["q_r"], g["q_dy"], g["q_3"])
    ]


def worst_root(beams, scenario, name: str, over: dict) -> float:
    """Largest real part [1/s] of the closed-loop roots over the linearized beams."""
    ctrl = beam_linear.build_controller(scenario, name, over)
    return max(
        np.linalg.eigvals(beam_linear.loop_jacobian(beam, ctrl)[0]).real.max() for beam in beams
    )


def run(name: str, scenario: str, segments: int, over: dict, t_end: float | None = None):
    """Metrics of one run (a failed build is a status), as ``slfm simulate`` reports them."""
    over = {**over, **({"simulation.t_end": t_end} if t_end else {})}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = simulate(load_scenario(scenario, over), "beam", name, segments=segments)
    except SlfmError as exc:
        return {"status": "error", "message": str(exc)}
    return result.metrics


def tune(name: str, keep: int = 12) -> dict:
    """Grid, rank, narrow (module docstring); prints each step; the chosen overrides."""
    s = load_scenario("table1-beam")
    beams = [beam_linear.beam_linear(beam_linear.damped_beam(s, n, z)) for n, z in BEAMS]
    points = grid(name)
    scored = sorted((worst_root(beams, s, name, p), i) for i, p in enumerate(points))
    stable = [(m, i) for m, i in scored if m < 0]
    print(
        f"{name}: {len(points)} gain sets, {len(stable)} with every root in Re s < 0 on "
        f"the 4 beams; best worst-root {scored[0][0]:+.3g} 1/s",
        flush=True,
    )
    best, chosen = np.inf, None
    picks = np.unique(np.linspace(0, len(stable) - 1, min(keep, len(stable))).round())
    for m, i in [stable[int(k)] for k in picks]:
        p = points[i]
        ratios = []
        for scen, over in (("table1-beam-rig", {}), ("table1-beam", {"rig.link_damping": 0.01})):
            gains = {f"{name}.{k}": v for k, v in p.items()}
            r = run(name, scen, 10, {**over, **gains}, t_end=1.0)
            ratios.append(max(r["constraint_ratio"]) if r["status"] == "ok" else np.inf)
        print(
            f"  {p}: worst root {m:+.3g}; 1 s runs, largest constraint ratio {max(ratios):.3g}",
            flush=True,
        )
        if max(ratios) < best:
            best, chosen = max(ratios), p
    print(
        f"{name} chosen: {chosen} (largest ratio {best:.3g})"
        if chosen
        else f"{name}: no gain set holds the linearized beams and both 1 s runs",
        flush=True,
    )
    return chosen


def table(designs=DESIGNS, runs=tuple(RUNS)) -> str:
    """The markdown table of ``designs`` on the ``runs`` (labels of :data:`RUNS`)."""
    lines = [
        "| design | run | status | constraint ratios x1..x4 | RMSE [rad] | max abs x3 "
        "after settling [rad] | peak applied abs u [N·m] |",
        "|---" * 7 + "|",
    ]
    for name in designs:
        for label in runs:
            scen, seg, over = RUNS[label]
            m = run(name, scen, seg, over)
            if m["status"] == "error":
                lines.append(f"| {name} | {label} | error: {m['message']} | | | | |")
                continue
            ratios = ", ".join(f"{v:.3g}" for v in m["constraint_ratio"])
            tip = m.get("max_abs_tip_deflection_after_settle")
            lines.append(
                f"| {name} | {label} | {m['status']} | {ratios} | {m['rmse']:.4g} | "
                f"{'—' if tip is None else f'{tip:.4g}'} | "
                f"{m['peak_applied_torque']:.3g} |"
            )
            print(lines[-1], flush=True)
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tune", nargs="*", metavar="NAME", help="tune these (default: all three)")
    ap.add_argument("--runs", action="store_true", help="the 20 s comparison table")
    ap.add_argument(
        "--designs",
        nargs="+",
        choices=DESIGNS,
        default=DESIGNS,
        help="with --runs: these designs only",
    )
    ap.add_argument(
        "--only",
        nargs="+",
        choices=tuple(RUNS),
        default=tuple(RUNS),
        metavar="RUN",
        help=f"with --runs: these runs only, of {tuple(RUNS)}",
    )
    args = ap.parse_args()
    if args.tune is not None:
        for name in args.tune or ("dsc_y", "smc_y", "lqr_y"):
            tune(name)
    if args.runs:
        print(table(args.designs, args.only))


if __name__ == "__main__":
    main()
