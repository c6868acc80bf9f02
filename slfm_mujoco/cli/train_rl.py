"""slfm train-rl: train the rl policy with PPO on the randomized rig (extra rl).

Writes DIR/model.zip (checkpoint, after every rollout), monitor.csv, policy.npz (the MLP
that --controller rl --set rl.policy=DIR/policy.npz runs with numpy only),
training.json and training_curve.png (slfm_mujoco.interop.rl_train). Run again with the
same DIR and seed and a larger --timesteps to resume.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from slfm_mujoco.checks import check_count
from slfm_mujoco.cli.common import print_json


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``train-rl``."""
    p = sub.add_parser("train-rl", help="train the rl policy (PPO, extra rl)", description=__doc__)
    p.add_argument("--timesteps", required=True, type=int, help="total environment steps")
    p.add_argument("--seed", type=int, default=0, help="seed of PPO and the plants (default 0)")
    p.add_argument("--out", required=True, help="training folder (resumed if it exists)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Train or resume; print the summary. Bad input (or no extra rl) exits 2."""
    from slfm_mujoco.interop.rl_train import FILES, train

    timesteps = check_count("--timesteps", args.timesteps, 1, 100_000_000)
    seed = check_count("--seed", args.seed, 0, 2**31 - 1)
    out = Path(args.out)
    summary = train(timesteps, seed, out)
    if args.json:
        print_json(summary)
        return 0
    print(
        f"PPO on {summary['scenario']}: {summary['timesteps']} steps "
        f"({summary['simulated_seconds']:g} s simulated) in {summary['wall_time_s']:.0f} s"
    )
    print(f"  wrote {out / FILES['policy']}, {out / FILES['figure']}")
    return 0
