"""A Monte Carlo study on disk: one file per finished block, resumed after any kill.

Layout of a study directory ``DIR`` (``slfm montecarlo --out DIR``)::

    DIR/.slfm-run            marker (a run directory, sim/run_dir.py)
    DIR/study.json           the study's identity (:func:`study_identity`), written first
    DIR/blocks/000012.csv    block 12's lines of samples.csv, written atomically as it ends
    DIR/samples.csv          header + every block's lines in block order (at the end)
    DIR/figures/*.png
    DIR/summary.json         written last: the study is complete; blocks/ is then removed

A block file is ``# slfm block K samples A..B sha256 HEX`` followed by the block's CSV
lines, exactly as they appear in ``samples.csv``. Because a block is written whole
(:class:`~slfm_mujoco.sim.trace.atomic_path`: a temporary file renamed into place) and the
final file is only ever assembled from block files, in block order, an interrupted study
resumed any number of times gives the same bytes as one that never stopped, whatever
killed it (SIGINT, SIGTERM, SIGKILL, a full disk) and in whatever order the blocks ended.
A block file that does not check (wrong header, hash or sample indices: touched by
something else) is reported on stderr and run again.

A study directory is never taken over by another study: the same command (or ``--resume``)
continues it, a changed one is refused naming what differs (:func:`differences`), because
the blocks already there belong to the first. The identity holds the versions of slfm,
MuJoCo and NumPy, whose change may change the samples' last bits.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import re
import shutil
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from slfm_mujoco.errors import SlfmError
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.trace import atomic_path, write_json
from slfm_mujoco.studies.montecarlo import (
    GridAxis,
    Study,
    Vary,
    block_count,
    block_range,
    csv_columns,
    csv_header,
    format_rows,
    nominal_values,
    parse_row,
)

STUDY_FILE = "study.json"
BLOCKS_DIR = "blocks"
SAMPLES_FILE = "samples.csv"
SUMMARY_FILE = "summary.json"
_HEADER = re.compile(r"^# slfm block (\d+) samples (\d+)\.\.(\d+) sha256 ([0-9a-f]{64})\n")


def study_identity(study: Study) -> dict[str, Any]:
    """What a resumed study must share with the one in ``DIR`` (``study.json``).

    The study's fields, the SHA-256 of its resolved scenario (so that an edited scenario
    file is noticed, not only a renamed one) and the versions that compute the samples.
    """
    from slfm_mujoco.sim.provenance import _versions

    tables = load_scenario(study.scenario, dict(study.overrides)).raw
    digest = hashlib.sha256(json.dumps(tables, sort_keys=True, default=str).encode())
    versions = _versions()
    return {
        "scenario": study.scenario,
        "scenario_sha256": digest.hexdigest(),
        "controller": study.controller,
        "plant": study.plant,
        "samples": study.samples,
        "seed": study.seed,
        "vary": [[v.key, v.distribution, v.p1, v.p2, v.relative] for v in study.vary],
        "grid": [[g.key, g.start, g.stop, g.n] for g in study.grid],
        "set": [[k, v] for k, v in study.overrides],
        "block": study.block,
        "versions": {k: versions[k] for k in ("slfm_mujoco", "mujoco", "numpy")},
    }


def study_from_identity(identity: dict[str, Any]) -> Study:
    """The :class:`Study` that ``study.json`` records (``--resume`` without the flags)."""
    try:
        return Study(
            scenario=identity["scenario"],
            samples=identity["samples"],
            seed=identity["seed"],
            controller=identity["controller"],
            plant=identity["plant"],
            block=identity["block"],
            vary=tuple(Vary(k, d, a, b, r) for k, d, a, b, r in identity["vary"]),
            grid=tuple(GridAxis(k, a, b, n) for k, a, b, n in identity["grid"]),
            overrides=tuple((k, v) for k, v in identity["set"]),
        )
    except SlfmError:
        raise
    except (KeyError, TypeError, ValueError) as exc:
        raise SlfmError(f"{STUDY_FILE} is not a study this version can read ({exc})") from None


def _describe(key: str, value: Any) -> str:
    """A field of an identity as the command line spells it (as stored, if malformed)."""
    try:
        if key == "vary":
            return ", ".join(f"{v[0]}={Vary(*v).describe()}" for v in value) or "none"
        if key == "grid":
            return ", ".join(f"{k}={a:g}:{b:g}:{n}" for k, a, b, n in value) or "none"
        if key == "set":
            return ", ".join(f"{k}={v}" for k, v in value) or "none"
    except (TypeError, ValueError):
        return json.dumps(value)
    return str(value)


def differences(stored: dict[str, Any], identity: dict[str, Any]) -> list[str]:
    """``"seed 3 there, 4 here"`` for each field where two identities differ."""
    out = []
    for key in identity:
        if stored.get(key) == identity[key]:
            continue
        if key == "scenario_sha256":
            out.append("the scenario's content changed")
        elif key == "versions":
            there, here = stored.get(key) or {}, identity[key]
            out += [
                f"{k} {there.get(k)} there, {here[k]} here" for k in here if there.get(k) != here[k]
            ]
        else:
            out.append(
                f"{key} {_describe(key, stored.get(key))} there, "
                f"{_describe(key, identity[key])} here"
            )
    return out


def read_identity(root: Path) -> dict[str, Any] | None:
    """``study.json`` of ``root``, None if there is none; one-line error if unreadable."""
    path = root / STUDY_FILE
    if not path.exists():
        return None
    try:
        identity = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SlfmError(
            f"{str(path)!r} is unreadable ({exc}); delete the directory to start over"
        ) from None
    if not isinstance(identity, dict):
        raise SlfmError(f"{str(path)!r} is not a study record; delete the directory to start over")
    return identity


class StudyStore:
    """The blocks of ``study`` in the study directory ``root`` (already locked).

    Opening it writes ``study.json``, or checks the one there: a different study is a
    one-line error naming every difference.
    """

    def __init__(self, root: Path, study: Study) -> None:
        self.root = Path(root)
        self.study = study
        self.blocks = self.root / BLOCKS_DIR
        if self.blocks.exists() and not self.blocks.is_dir():
            raise SlfmError(
                f"{str(self.blocks)!r} is not a directory of block files; delete "
                f"it to start the study over"
            )
        self.columns = csv_columns(study, nominal_values(study))
        identity = study_identity(study)
        stored = read_identity(self.root)
        if stored is None:
            write_json(self.root / STUDY_FILE, identity)
        elif diff := differences(stored, identity):
            raise SlfmError(
                f"--out {str(self.root)!r} holds another study ({'; '.join(diff)}); "
                f"run the command that began it, or choose another --out"
            )

    @property
    def complete(self) -> bool:
        """Whether ``summary.json`` (written last) is there over a ``samples.csv`` of this layout.

        A ``samples.csv`` of an older column layout (fewer metrics) is run again, with a
        warning.
        """
        if not ((self.root / SUMMARY_FILE).is_file() and (self.root / SAMPLES_FILE).is_file()):
            return False
        with open(self.root / SAMPLES_FILE) as f:
            header = f.readline()
        if header == csv_header(self.columns):
            return True
        warnings.warn(
            f"{str(self.root / SAMPLES_FILE)!r} has another column layout (an older version); "
            "running the study again",
            stacklevel=2,
        )
        return False

    def _path(self, k: int) -> Path:
        return self.blocks / f"{k:06d}.csv"

    def block_text(self, k: int) -> str | None:
        """Block k's CSV lines if its file is there and checks; None otherwise."""
        try:
            raw = self._path(k).read_text()
        except FileNotFoundError:
            return None
        except (OSError, UnicodeDecodeError) as exc:
            self._reject(k, f"unreadable ({exc})")
            return None
        match = _HEADER.match(raw)
        indices = block_range(self.study, k)
        if match is None or [int(g) for g in match.groups()[:3]] != [
            k,
            indices.start,
            indices.stop - 1,
        ]:
            self._reject(k, "its header is not this block's")
            return None
        text = raw[match.end() :]
        if hashlib.sha256(text.encode()).hexdigest() != match.group(4):
            self._reject(k, "its content does not match its checksum")
            return None
        first = next(csv.reader(io.StringIO(text)), None)
        if first is not None and len(first) != len(self.columns):
            self._reject(k, "its columns are another layout (an older version)")
            return None
        return text

    def _reject(self, k: int, why: str) -> None:
        warnings.warn(
            f"block file {self._path(k).name} is corrupt ({why}); running block {k} again",
            stacklevel=2,
        )
        self._path(k).unlink(missing_ok=True)
        return None

    def missing(self) -> list[int]:
        """Blocks without a good file, in order (temporary files of a killed write removed)."""
        if self.blocks.is_dir():
            for stale in self.blocks.glob(".*.part"):
                stale.unlink(missing_ok=True)
        return [k for k in range(block_count(self.study)) if self.block_text(k) is None]

    def write_block(self, k: int, rows: list[dict[str, Any]]) -> None:
        """Block k's file, atomically."""
        text = format_rows(rows, self.columns)
        indices = block_range(self.study, k)
        header = (
            f"# slfm block {k} samples {indices.start}..{indices.stop - 1} sha256 "
            f"{hashlib.sha256(text.encode()).hexdigest()}\n"
        )
        with atomic_path(self._path(k)) as tmp:
            Path(tmp).write_text(header + text)

    def _texts(self) -> Iterator[str]:
        for k in range(block_count(self.study)):
            text = self.block_text(k)
            if text is None:
                raise SlfmError(
                    f"block {k} disappeared from {str(self.blocks)!r} while the "
                    f"study was assembled; run the same command again"
                )
            yield text

    def write_samples(self) -> Path:
        """``samples.csv`` from the blocks, streamed, atomically."""
        path = self.root / SAMPLES_FILE
        with atomic_path(path) as tmp, open(tmp, "w") as f:
            f.write(csv_header(self.columns))
            for text in self._texts():
                f.write(text)
        return path

    def rows(self) -> Iterator[dict[str, Any]]:
        """The rows of ``samples.csv``, in order, parsed back one at a time."""
        with open(self.root / SAMPLES_FILE, newline="") as f:
            reader = csv.reader(f)
            next(reader)
            for fields in reader:
                yield parse_row(self.columns, fields)

    def finish(self, summary: dict[str, Any]) -> None:
        """Write ``summary.json`` (the study is complete), then remove the block files."""
        write_json(self.root / SUMMARY_FILE, summary)
        self.remove_blocks()

    def remove_blocks(self) -> None:
        """Remove ``blocks/`` (also what a process killed while removing it left)."""
        shutil.rmtree(self.blocks, ignore_errors=True)
