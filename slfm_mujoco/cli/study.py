"""slfm study: the findings studies as commands, resumable, at a quick or the full budget.

fair-table2: every controller tuned (seeded TPE, the same trials) on nominal MuJoCo and on
the rig it runs on, then run on held-out plants, paired against the proposed design
(slfm_mujoco.studies.fair_table2). order-sweep: q_filter = q_adapt = q from 0.5 to 1, gains
retuned per order, Monte Carlo plants per order (slfm_mujoco.studies.order_sweep).
robustness: each controller's committed rig tuning on held-out plants under parameter
spreads, payload, hub friction, gauge noise and extra delay (slfm_mujoco.studies.robustness).
margins: each controller's largest extra delay and range of command gain with every
constraint held on the nominal rig, by bisection, and LQR's from its linearization
(slfm_mujoco.studies.margins). ablations: the
proposed design's rig tuning with one ingredient off at a time, paired on the held-out
plants (slfm_mujoco.studies.ablations; --budget quick, subset (50 plants) or full).
fair-table2-steady: no tuning; the committed fair Table 2 gains rerun on the first held-out
plants, ranked on the whole-run RMSE, the RMSE and max error after settling and the
start-up (slfm_mujoco.studies.steady_state; --budget quick, subset (50 plants) or full).
tuning-seeds: the fair Table 2's rig search repeated for tuning seeds 1-3 beside the
committed seed 0, each tuning on the same held-out plants; which orderings survive every
seed (slfm_mujoco.studies.tuning_seeds).

Every tuning keeps its trials in DIR/tunings/.../tune.db and every set of runs its blocks
in its own directory: stopped and started again with the same --out, a study reuses every
finished trial and sample and writes the same tables (slfm_mujoco.studies.study_steps).
Writes DIR/study.json (budget, seeds, tables, the command that remakes it), DIR/NAME.md
and, for the sweep, DIR/order_sweep.png. --budget quick is the same pipeline in seconds.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import importlib
import json
import time
from pathlib import Path
from types import SimpleNamespace

from slfm_mujoco.checks import check_workers
from slfm_mujoco.cli import SUBCOMMANDS
from slfm_mujoco.errors import SlfmError


@dataclasses.dataclass(frozen=True)
class StudyKind:
    """One study, named by where its parts live (imported when it runs, not at start-up).

    ``studies/MODULE.py`` holds ``BUDGETS``, ``identity`` and the ``run`` function;
    ``outputs/OUTPUT.py`` the ``markdown`` function and, if any, the ``figure``. The budget
    names are also given here, so that a mistyped one is refused before the study loads
    (a test keeps them equal to the module's ``BUDGETS``).
    """

    module: str
    run: str
    budgets: tuple[str, ...]
    output: str
    markdown: str
    stem: str
    """Stem of DIR/STEM.md (and DIR/STEM.png)."""
    figure: str | None = None

    def load(self) -> SimpleNamespace:
        """The study's budgets, identity, run, markdown and figure functions."""
        studies = importlib.import_module(f"slfm_mujoco.studies.{self.module}")
        outputs = importlib.import_module(f"slfm_mujoco.outputs.{self.output}")
        return SimpleNamespace(
            budgets=studies.BUDGETS,
            identity=studies.identity,
            run=getattr(studies, self.run),
            markdown=getattr(outputs, self.markdown),
            figure=None if self.figure is None else getattr(outputs, self.figure),
        )


QUICK_FULL = ("quick", "full")
STUDIES = {
    "fair-table2": StudyKind(
        "fair_table2", "run_fair_table2", QUICK_FULL, "findings", "fair_table2_markdown",
        "fair_table2",
    ),
    "order-sweep": StudyKind(
        "order_sweep", "run_order_sweep", QUICK_FULL, "findings", "order_sweep_markdown",
        "order_sweep", "order_sweep_figure",
    ),
    "robustness": StudyKind(
        "robustness", "run_robustness", QUICK_FULL, "robustness", "robustness_markdown",
        "robustness", "robustness_figure",
    ),
    "margins": StudyKind(
        "margins", "run_margins", QUICK_FULL, "margins", "margins_markdown", "margins"
    ),
    "fair-table2-steady": StudyKind(
        "steady_state", "run_steady_state", ("quick", "subset", "full"), "findings",
        "steady_state_markdown", "fair_table2_steady", "steady_state_figure",
    ),
    "ablations": StudyKind(
        "ablations", "run_ablations", ("quick", "subset", "full"), "ablations",
        "ablations_markdown", "ablations", "ablations_figure",
    ),
    "tuning-seeds": StudyKind(
        "tuning_seeds", "run_tuning_seeds", QUICK_FULL, "tuning_seeds",
        "tuning_seeds_markdown", "tuning_seeds", "tuning_seeds_figure",
    ),
}  # fmt: skip
"""Study name → what runs it."""


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``study``."""
    p = sub.add_parser(
        "study",
        help=SUBCOMMANDS["study"][1],
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("name", metavar="NAME", help=f"one of {', '.join(STUDIES)}")
    p.add_argument(
        "--budget",
        default="quick",
        help="quick (seconds), full (hours), or subset (fair-table2-steady); default quick",
    )
    p.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: the cores)"
    )
    p.add_argument(
        "--dask", default=None, metavar="ADDRESS", help="run the samples on a dask scheduler"
    )
    p.add_argument("--out", default=None, metavar="DIR", help="default runs/study-NAME-BUDGET")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """0 once study.json is written; 2 for bad options (before anything runs)."""
    if args.name not in STUDIES:
        raise SlfmError(f"unknown study {args.name!r}; choose from {', '.join(STUDIES)}")
    entry = STUDIES[args.name]
    if args.budget not in entry.budgets:
        raise SlfmError(f"--budget must be {' or '.join(entry.budgets)}, got {args.budget!r}")
    if args.workers is not None and args.dask is not None:
        raise SlfmError("give --workers N or --dask ADDRESS, not both")
    if args.workers is not None:
        check_workers("--workers", args.workers)
    from tqdm import tqdm

    from slfm_mujoco.outputs.plotting import save_figure
    from slfm_mujoco.sim.run_dir import StudyDirectory, check_out
    from slfm_mujoco.studies.montecarlo import connect_dask
    from slfm_mujoco.studies.study_steps import Pieces, Runner, StudyRecord
    from slfm_mujoco.studies.study_store import STUDY_FILE

    out = check_out(args.out or Path("runs") / f"study-{args.name}-{args.budget}")
    kind = entry.load()
    budget = kind.budgets[args.budget]
    command = f"slfm study {args.name} --budget {args.budget} --out {out}"
    identity = {**kind.identity(budget), "budget_name": args.budget}
    start = time.perf_counter()
    directory = StudyDirectory(out, STUDY_FILE)
    client = None
    with directory as root:
        StudyRecord(root, identity)  # refuses another study before anything runs
        directory.keep()
        started = datetime.datetime.now(datetime.UTC).isoformat(timespec="milliseconds")
        pieces = Pieces(root, started, time.perf_counter)
        if args.dask is not None:
            client = connect_dask(args.dask)
        steps = tqdm(desc=f"study {args.name}", unit="step", disable=args.quiet, position=0)
        samples = tqdm(desc="samples", unit="sample", disable=args.quiet, position=1)

        def on_step(name: str) -> None:
            steps.set_postfix_str(name)
            steps.update(1)
            pieces.tick()

        def on_samples(n: int) -> None:
            samples.update(n)
            pieces.tick()

        runner = Runner(
            workers=args.workers,
            dask=client,
            progress=not args.quiet,
            on_samples=on_samples,
            on_step=on_step,
        )
        try:
            with steps, samples:
                tables = kind.run(budget, root, runner)
        finally:
            if client is not None:
                client.close()
        wall = time.perf_counter() - start
        pieces.tick()
        StudyRecord(root, identity).finish(tables, command, round(wall, 1), pieces)
        full = json.loads((root / STUDY_FILE).read_text())
        (root / f"{entry.stem}.md").write_text("\n".join(kind.markdown(full)) + "\n")
        if kind.figure is not None:
            save_figure(kind.figure(full), root / f"{entry.stem}.png")
    print("\n".join(kind.markdown(full)))
    print(f"\n{args.name} ({args.budget}) in {wall:.1f} s; wrote {out}/{STUDY_FILE}")
    return 0
