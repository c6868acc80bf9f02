"""A long study as resumable steps: tunings in Optuna's RDB, samples in block files.

A study (``slfm study NAME --out DIR``) is a sequence of two kinds of step, each in its own
subdirectory of ``DIR`` and each resumed by what it already holds:

- :func:`tune_step`: a :func:`~slfm_mujoco.studies.tune.tune` search whose trials are in
  ``WHERE/tune.db`` (SQLite); a rerun continues it to its budget, and a finished one runs
  no trial (each trial's sampler is seeded by the trial's number, so the result is the
  uninterrupted one);
- :func:`sample_step`: a Monte Carlo :class:`~slfm_mujoco.studies.montecarlo.Study` kept by a
  :class:`~slfm_mujoco.studies.study_store.StudyStore` in ``WHERE`` (one file per finished
  block); a rerun runs only the missing blocks and assembles the same ``samples.csv``.

``DIR/study.json`` (:class:`StudyRecord`) holds the study's identity (name, budget, seeds,
versions) from the first step on, and its tables and the command that remakes it at the
end; an ``--out`` holding another study is refused naming what differs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.sim.trace import write_json
from slfm_mujoco.studies.montecarlo import Study, block_range, iter_blocks, summarize
from slfm_mujoco.studies.study_store import STUDY_FILE, StudyStore, differences, read_identity
from slfm_mujoco.studies.tune import TUNE_DB, TuneResult, TuneSpec, tune, write_tuning


@dataclasses.dataclass
class Runner:
    """How the steps run: local workers or a Dask client, and the progress callbacks."""

    workers: int | None = None
    """Local worker processes for the samples (None: the machine's cores)."""
    dask: Any = None
    """A ``distributed.Client`` (left open), or None for local workers."""
    progress: bool = False
    """Show the tuner's bar (one per tuning)."""
    on_samples: Callable[[int], None] | None = None
    """Called with n as n more samples are run (a study-wide bar)."""
    on_step: Callable[[str], None] | None = None
    """Called with the step's name as it begins."""


def tune_step(spec: TuneSpec, where: Path, runner: Runner) -> TuneResult:
    """``spec`` tuned in ``where`` (trials in ``where/tune.db``), written by ``write_tuning``."""
    if runner.on_step is not None:
        runner.on_step(f"tune {where.name}")
    where.mkdir(parents=True, exist_ok=True)
    result = tune(spec, runner.progress, f"sqlite:///{(where / TUNE_DB).resolve()}")
    write_tuning(result, where)
    return result


def sample_step(study: Study, where: Path, runner: Runner) -> list[dict[str, Any]]:
    """The rows of ``study`` kept in ``where``, in sample order; runs the missing blocks."""
    if runner.on_step is not None:
        runner.on_step(f"samples {where.name}")
    where.mkdir(parents=True, exist_ok=True)
    store = StudyStore(where, study)
    if not store.complete:
        todo = store.missing()
        for k, rows in iter_blocks(study, todo, runner.workers, runner.dask):
            store.write_block(k, rows)
            if runner.on_samples is not None:
                runner.on_samples(len(block_range(study, k)))
        store.write_samples()
        store.finish(summarize(study, store.rows()))
    return list(store.rows())


class StudyRecord:
    """``DIR/study.json``: the identity, written first and checked on a rerun."""

    def __init__(self, root: Path, identity: dict[str, Any]) -> None:
        self.root = Path(root)
        self.identity = identity
        stored = read_identity(self.root)
        if stored is None:
            write_json(self.root / STUDY_FILE, identity)
        elif stored.get("study") != identity.get("study"):
            raise SlfmError(
                f"--out {str(self.root)!r} holds another study ({stored.get('study')} there, "
                f"{identity.get('study')} here); choose another --out"
            )
        elif not isinstance(stored.get("budget_name"), str):
            raise SlfmError(
                f"--out {str(self.root)!r} holds a study.json of this study with no budget "
                f"name (an older or edited record); choose another --out"
            )
        elif stored.get("budget_name") != identity.get("budget_name"):
            raise SlfmError(
                f"--out {str(self.root)!r} holds the {stored.get('budget_name')} budget of this "
                f"study, not {identity.get('budget_name')}; rerun it with --budget "
                f"{stored.get('budget_name')}, or choose another --out"
            )
        elif diff := differences(
            {k: stored.get(k) for k in identity}, identity
        ):  # the tables written at the end are not part of the identity
            raise SlfmError(
                f"--out {str(self.root)!r} holds another study ({'; '.join(diff)}); "
                f"run the command that began it, or choose another --out"
            )

    def finish(self, tables: dict[str, Any], command: str, wall_s: float) -> Path:
        """``study.json`` with the tables, the command that remakes it and this run's time."""
        return write_json(
            self.root / STUDY_FILE,
            {**self.identity, "command": command, "wall_s": wall_s, "tables": tables},
        )
