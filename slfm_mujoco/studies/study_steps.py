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
import json
import math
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


PIECES_FILE = "pieces.json"
"""``DIR/pieces.json``: the wall time of every run of the study in ``DIR`` (:class:`Pieces`)."""


class Pieces:
    """The wall times of a study run in pieces (stopped, killed, resumed).

    Each run of ``slfm study`` in one ``DIR`` is a piece, named by its start (UTC, ISO
    8601). :meth:`tick` writes the piece's time so far to ``DIR/pieces.json`` as steps and
    blocks finish, so a piece that is killed keeps its time to its last finished block;
    :meth:`total` is the sum over every piece, the study's whole wall time, which
    ``study.json`` records beside this run's own (``wall_s_pieces``, ``wall_s_total``).
    """

    def __init__(self, root: Path, started: str, clock: Callable[[], float]) -> None:
        self.path = Path(root) / PIECES_FILE
        self.pieces = self._read()
        while started in self.pieces:  # two runs begun in the same millisecond
            started += "+"
        self.started, self.clock, self.zero = started, clock, clock()
        self.tick()

    def _read(self) -> dict[str, float]:
        try:
            stored = json.loads(self.path.read_text())
        except (OSError, ValueError):
            return {}
        ok = isinstance(stored, dict) and all(
            isinstance(v, float | int) and not isinstance(v, bool) and math.isfinite(v) and v >= 0
            for v in stored.values()
        )  # anything else (an edited or broken file) starts the record afresh
        return {str(k): float(v) for k, v in stored.items()} if ok else {}

    def tick(self) -> float:
        """Write this piece's wall time so far [s]; return it."""
        wall = round(self.clock() - self.zero, 1)
        self.pieces[self.started] = wall
        write_json(self.path, self.pieces)
        return wall

    def total(self) -> float:
        """The wall time of every piece so far [s]."""
        return round(sum(self.pieces.values()), 1)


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

    def finish(
        self, tables: dict[str, Any], command: str, wall_s: float, pieces: Pieces | None = None
    ) -> Path:
        """``study.json`` with the tables, the command that remakes it and this run's time.

        With ``pieces``, also every run's time (``wall_s_pieces``, by start) and their sum
        (``wall_s_total``): the study's own wall time where it ran in pieces.
        """
        timing: dict[str, Any] = {"wall_s": wall_s}
        if pieces is not None:
            timing |= {"wall_s_pieces": dict(pieces.pieces), "wall_s_total": pieces.total()}
        return write_json(
            self.root / STUDY_FILE,
            {**self.identity, "command": command, **timing, "tables": tables},
        )
