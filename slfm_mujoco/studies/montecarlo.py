"""Monte Carlo studies: one scenario over a spread of parameters, on local workers or Dask.

A :class:`Study` names the scenario, the controller and plant, the number of samples, a
seed, the varied keys (:class:`Vary`, a distribution per dotted scenario key) and an
optional full-factorial grid of one or two keys (:class:`GridAxis`). Sample i draws its
values from ``numpy.random.default_rng(seed_i)``, seed_i from
``numpy.random.SeedSequence(seed).spawn(n)[i]``: a sample's values depend on the seed and
its index alone (:func:`sample_seed`), never on which worker runs it or when, so 1 or N
workers, local processes or a Dask cluster, and a study interrupted and resumed give the
same ``samples.csv``. The samples run in blocks (:func:`block_range`) of ``Study.block``
consecutive indices, one batch (:func:`~slfm_mujoco.sim.closed_loop.simulate_batch`) and
one task each, so a sample is always batched with the same others. :func:`iter_blocks`
yields the blocks as they finish, at most :data:`IN_FLIGHT` per worker queued (bounded
memory); :mod:`slfm_mujoco.studies.study_store` writes them to disk, :func:`run_study` keeps
them in memory (small studies: robust tuning).

Distributions (``--vary KEY=DIST``):

==========================  ==========================================================
``uniform(a, b)``           a ≤ draw < b
``normal(mean, sd)``        sd ≥ 0
``lognormal(mu, sigma)``    exp(N(mu, sigma)), numpy's parameters (median e^mu)
``abs:integers(a, b)``      an integer a ≤ draw < b, absolute only (a noise seed)
==========================  ==========================================================

A plain DIST is relative: the value is the scenario's nominal value × the draw (``plant.k_s
= normal(1, 0.1)`` is K_s ± 10 %); ``abs:DIST`` gives the value itself. A list-valued key
(``proposed.c``) is scaled element by element by one relative draw. ``--grid KEY=a:b:n``
takes n absolute values from a to b (inclusive); with a grid, ``samples`` runs are made at
every grid point.
"""

from __future__ import annotations

import array
import concurrent.futures
import csv
import dataclasses
import io
import math
import os
import re
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from slfm_mujoco.checks import MAX_RUNS, check_count, check_workers
from slfm_mujoco.control import CONTROLLERS
from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.scenario.scenario import load_scenario
from slfm_mujoco.sim.metrics import SAMPLE_COLUMNS, sample_value
from slfm_mujoco.sim.plants import PLANTS
from slfm_mujoco.workers import process_pool

DISTRIBUTIONS = {
    "uniform": ("a", "b"),
    "normal": ("mean", "sd"),
    "lognormal": ("mu", "sigma"),
    "integers": ("a", "b"),
}
"""Distribution name → names of its two parameters."""

Z95 = 1.959963984540054
"""Standard normal quantile for a two-sided 95 % interval."""


_DIST = re.compile(r"^\s*(abs:)?\s*([a-z]+)\s*\(\s*([^,()]+?)\s*,\s*([^,()]+?)\s*\)\s*$")


PARAMETER_LIMIT = 1e6
"""Largest |parameter| of a uniform or normal distribution: every plant value is below 1e6
in its own unit (:data:`~slfm_mujoco.plant.params.PLANT_FIELDS`), so larger draws are out
of range anyway, and ~1e308 would overflow to inf once multiplied by the nominal."""
LOGNORMAL_LIMIT = 20.0
"""Largest |mu| and sigma of a lognormal (e^20 ≈ 5e8; the draws stay finite)."""


@dataclasses.dataclass(frozen=True)
class Vary:
    """One varied key: ``value = nominal × draw`` (relative) or ``value = draw`` (absolute)."""

    key: str
    distribution: str
    p1: float
    p2: float
    relative: bool = True

    def __post_init__(self) -> None:
        if self.distribution not in DISTRIBUTIONS:
            raise ParameterError(
                f"--vary {self.key}: unknown distribution "
                f"{self.distribution!r}; choose from {', '.join(DISTRIBUTIONS)}"
            )
        names = DISTRIBUTIONS[self.distribution]
        limit = LOGNORMAL_LIMIT if self.distribution == "lognormal" else PARAMETER_LIMIT
        for name, v in zip(names, (self.p1, self.p2), strict=True):
            if not (math.isfinite(v) and abs(v) <= limit):
                raise ParameterError(
                    f"--vary {self.key}: {name} must be a number in "
                    f"[-{limit:g}, {limit:g}], got {v!r}"
                )
        if self.distribution in ("uniform", "integers") and not self.p1 < self.p2:
            raise ParameterError(
                f"--vary {self.key}: {self.distribution}(a, b) needs a < b, got "
                f"a = {self.p1:g}, b = {self.p2:g}"
            )
        if self.distribution == "integers" and (
            self.relative or not (float(self.p1).is_integer() and float(self.p2).is_integer())
        ):
            raise ParameterError(
                f"--vary {self.key}: integers(a, b) takes integers a < b and is "
                f"absolute: write abs:integers({self.p1:g}, {self.p2:g})"
            )
        if self.distribution in ("normal", "lognormal") and self.p2 < 0:
            raise ParameterError(f"--vary {self.key}: {names[1]} must be >= 0, got {self.p2:g}")

    @classmethod
    def parse(cls, text: str) -> Vary:
        """``KEY=DIST`` (see the module docstring)."""
        key, sep, dist = text.partition("=")
        key = key.strip()
        match = _DIST.match(dist)
        if not sep or not key or match is None:
            raise ParameterError(
                f"--vary expects KEY=DIST with DIST like normal(1, 0.1) or "
                f"abs:uniform(5, 10), got {text!r}"
            )
        absolute, name, a, b = match.groups()
        try:
            p1, p2 = float(a), float(b)
        except ValueError:
            raise ParameterError(
                f"--vary {key}: parameters must be numbers, got {dist!r}"
            ) from None
        return cls(key, name, p1, p2, relative=absolute is None)

    def draw(self, rng: np.random.Generator) -> float:
        """One draw of the distribution."""
        if self.distribution == "uniform":
            return float(rng.uniform(self.p1, self.p2))
        if self.distribution == "normal":
            return float(rng.normal(self.p1, self.p2))
        if self.distribution == "integers":
            return float(rng.integers(int(self.p1), int(self.p2)))
        return float(rng.lognormal(self.p1, self.p2))

    def describe(self) -> str:
        """The DIST text, normalized."""
        return f"{'' if self.relative else 'abs:'}{self.distribution}({self.p1:g}, {self.p2:g})"


@dataclasses.dataclass(frozen=True)
class GridAxis:
    """``KEY=a:b:n``: n ≥ 1 absolute values from a to b inclusive."""

    key: str
    start: float
    stop: float
    n: int

    @classmethod
    def parse(cls, text: str) -> GridAxis:
        """``KEY=a:b:n``."""
        key, sep, rng = text.partition("=")
        parts = rng.split(":")
        try:
            if not sep or not key.strip() or len(parts) != 3:
                raise ValueError
            a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
        except ValueError:
            raise ParameterError(
                f"--grid expects KEY=a:b:n, e.g. plant.k_s=5:10:6, got {text!r}"
            ) from None
        if not 1 <= n <= MAX_RUNS or not (math.isfinite(a) and math.isfinite(b)):
            raise ParameterError(
                f"--grid {key.strip()}: needs finite a, b and n in [1, {MAX_RUNS}], got {rng!r}"
            )
        return cls(key.strip(), a, b, n)

    @property
    def values(self) -> np.ndarray:
        """The n grid values."""
        return np.linspace(self.start, self.stop, self.n)


MAX_BLOCK = 4096
"""Most samples in one block: a block is one batch in memory and one file; past a few
hundred the batched loop gains nothing (scripts/bench_closed_loop.py), and a larger block only
delays the first file that a resume can keep."""


@dataclasses.dataclass(frozen=True)
class Study:
    """A Monte Carlo study: what runs, how often, and what varies."""

    scenario: str
    """Built-in scenario name or path."""
    samples: int
    """Runs per grid point (the study's size without a grid)."""
    seed: int = 0
    vary: tuple[Vary, ...] = ()
    grid: tuple[GridAxis, ...] = ()
    overrides: tuple[tuple[str, Any], ...] = ()
    """``--set`` pairs applied to every sample before its varied values."""
    controller: str = "proposed"
    plant: str = "mujoco"
    block: int = 32
    """Samples per block (one batch, one task, one file of the study directory): consecutive
    indices, so that a sample is always batched with the same others."""

    def __post_init__(self) -> None:
        check_count("samples", self.samples)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f"seed must be an integer >= 0, got {self.seed!r}")
        check_count("block", self.block, 1, MAX_BLOCK)
        if self.controller not in CONTROLLERS:
            raise ParameterError(
                f"unknown controller {self.controller!r}; choose from {', '.join(CONTROLLERS)}"
            )
        if self.plant not in PLANTS:
            raise ParameterError(f"unknown plant {self.plant!r}; choose from {', '.join(PLANTS)}")
        if len(self.grid) > 2:
            raise ParameterError(f"--grid takes one or two keys, got {len(self.grid)}")
        if self.size > MAX_RUNS:
            raise ParameterError(
                f"the study has samples x grid points = {self.size} runs, "
                f"over the most one command may ask for ({MAX_RUNS})"
            )
        keys = [v.key for v in self.vary] + [g.key for g in self.grid]
        if len(set(keys)) != len(keys):
            raise ParameterError(f"each key may be varied once, got {', '.join(keys)}")

    @property
    def size(self) -> int:
        """Total number of runs: samples × grid points."""
        return self.samples * math.prod(g.n for g in self.grid)

    @property
    def keys(self) -> list[str]:
        """Varied keys, grid keys last."""
        return [v.key for v in self.vary] + [g.key for g in self.grid]


def nominal_values(study: Study) -> dict[str, Any]:
    """The scenario's value of every varied key (after ``--set``); one-line error if unknown.

    Also checks that the scenario, every override and the study's keys are valid, so a bad
    study fails before any run.
    """
    scenario = load_scenario(study.scenario, dict(study.overrides))
    out = {}
    for key in study.keys:
        node: Any = scenario.raw
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                raise ParameterError(f"unknown scenario key {key!r} in --vary/--grid")
            node = node[part]
        if isinstance(node, bool) or not (
            isinstance(node, int | float)
            or (isinstance(node, list) and node and all(isinstance(v, int | float) for v in node))
        ):
            raise ParameterError(
                f"{key!r} is {node!r}: only numbers and lists of numbers can be varied"
            )
        out[key] = node
    for vary in study.vary:
        if isinstance(out[vary.key], list) and not vary.relative:
            raise ParameterError(f"--vary {vary.key}: a list-valued key takes a relative DIST")
    return out


def sample_seed(study: Study, index: int) -> int:
    """seed_i of sample ``index``: ``SeedSequence(seed).spawn(size)[index]``'s first word.

    Built directly from the child's spawn key ``(index,)`` (what ``spawn`` gives it), so one
    seed costs O(1) whatever the study's size.
    """
    child = np.random.SeedSequence(study.seed, spawn_key=(index,))
    return int(child.generate_state(1, dtype=np.uint64)[0])


def sample_seeds(study: Study) -> np.ndarray:
    """seed_i of every sample, (size,)."""
    return np.array([sample_seed(study, i) for i in range(study.size)], dtype=np.uint64)


def sample_values(study: Study, nominal: dict[str, Any], index: int, seed: int) -> dict[str, Any]:
    """The varied values of sample ``index`` (drawn from ``default_rng(seed)``)."""
    rng = np.random.default_rng(int(seed))
    values: dict[str, Any] = {}
    for vary in study.vary:
        draw = vary.draw(rng)
        base = nominal[vary.key]
        if not vary.relative:
            values[vary.key] = draw
        elif isinstance(base, list):
            values[vary.key] = [float(b) * draw for b in base]
        else:
            values[vary.key] = float(base) * draw
    point = index // study.samples
    for axis in reversed(study.grid):  # the last axis varies fastest
        point, i = divmod(point, axis.n)
        values[axis.key] = float(axis.values[i])
    return values


def sample_scenario(study: Study, values: dict[str, Any]):
    """The scenario of one sample, or the one-line reason it is invalid (a result).

    E.g. a normal draw gave K_s < 0: the sample is recorded with status ``invalid``.
    """
    try:
        return load_scenario(study.scenario, {**dict(study.overrides), **values})
    except SlfmError as exc:
        return str(exc)


def run_samples(study: Study, scenarios: Sequence) -> list[Mapping[str, Any]]:
    """Metrics of the samples' scenarios, in order, run in batches of equal batch key."""
    from slfm_mujoco.sim.closed_loop import batch_key, simulate_batch

    metrics: list[Mapping[str, Any] | None] = [None] * len(scenarios)
    groups: dict[tuple, list[int]] = {}
    for j, scenario in enumerate(scenarios):
        if isinstance(scenario, str):
            metrics[j] = {"status": "invalid", "message": scenario}
        else:
            groups.setdefault(batch_key(scenario, study.plant, study.controller), []).append(j)
    for members in groups.values():
        results = simulate_batch(
            [scenarios[j] for j in members], study.plant, study.controller, record=False
        )
        for j, result in zip(members, results, strict=True):
            metrics[j] = result.metrics
    return [m for m in metrics if m is not None]  # every entry is set above


def _row(
    index: int, seed: int, values: dict[str, Any], metrics: Mapping[str, Any]
) -> dict[str, Any]:
    row: dict[str, Any] = {"sample": index, "seed": int(seed)}
    for key, value in values.items():
        if isinstance(value, list):
            row.update({f"{key}[{j}]": v for j, v in enumerate(value)})
        else:
            row[key] = value
    for name in SAMPLE_COLUMNS:
        row[name] = sample_value(metrics, name)
    row["message"] = metrics.get("message", "")
    return row


def block_count(study: Study) -> int:
    """Number of blocks: ``ceil(size / block)``."""
    return math.ceil(study.size / study.block)


def block_range(study: Study, k: int) -> range:
    """Sample indices of block ``k``: ``k·block`` up to ``(k + 1)·block`` (or the end)."""
    return range(k * study.block, min((k + 1) * study.block, study.size))


def run_block(study: Study, k: int) -> tuple[int, list[dict[str, Any]]]:
    """(k, rows of block k): what a worker process or a Dask task runs, one batch."""
    nominal = nominal_values(study)
    indices = block_range(study, k)
    seeds = [sample_seed(study, i) for i in indices]
    values = [sample_values(study, nominal, i, s) for i, s in zip(indices, seeds, strict=True)]
    metrics = run_samples(study, [sample_scenario(study, v) for v in values])
    _return_freed_memory()
    return k, [_row(i, s, v, m) for i, s, v, m in zip(indices, seeds, values, metrics, strict=True)]


def _return_freed_memory() -> None:
    """Give the heap's free pages back to the system (glibc ``malloc_trim``; elsewhere no-op).

    Each MuJoCo sample allocates and frees its model and data, on the rollout's threads;
    glibc keeps the freed pages in per-thread arenas, so without this a worker's RSS kept
    growing (148 to 175 MiB over 160 blocks of 32 short runs, measured for issue 23; back to
    110 MiB after a trim) although nothing was leaked.
    """
    if _LIBC is not None:
        _LIBC.malloc_trim(0)


def _load_libc():
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        return libc if hasattr(libc, "malloc_trim") else None
    except OSError:
        return None


_LIBC = _load_libc()


IN_FLIGHT = 2
"""Blocks queued per worker at most: enough to keep it busy, few enough that the results
waiting for the writer (and the futures) stay bounded whatever the study's size."""


def _local(study: Study, todo: Sequence[int], workers: int) -> Iterator[tuple[int, list]]:
    if workers == 1:
        for k in todo:
            yield run_block(study, k)
        return
    queue, pending = list(reversed(todo)), set[Any]()
    with process_pool(workers) as pool:
        while queue or pending:
            while queue and len(pending) < IN_FLIGHT * workers:
                pending.add(pool.submit(run_block, study, queue.pop()))
            done, pending = concurrent.futures.wait(
                pending, return_when=concurrent.futures.FIRST_COMPLETED
            )
            for future in done:
                try:
                    yield future.result()
                except concurrent.futures.process.BrokenProcessPool:
                    raise SlfmError(
                        "a local worker process died (killed, or out of memory); "
                        "the finished blocks are kept: run the same command to "
                        "resume"
                    ) from None


DASK_TIMEOUT = 3.0
"""Seconds to wait for a Dask scheduler before giving up [s]."""


def connect_dask(address: str):
    """A ``distributed.Client`` of the scheduler at ``address``; one-line error if unreachable."""
    try:
        from distributed import Client
    except ImportError:
        raise SlfmError("--dask needs dask.distributed: pip install 'slfm-mujoco[dask]'") from None
    try:
        return Client(address, timeout=DASK_TIMEOUT)
    except Exception as exc:  # noqa: BLE001 - whatever answers there, it is no scheduler
        # (e.g. a non-Dask server whose reply decodes as an exabyte-long frame: MemoryError)
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SlfmError(
            f"cannot reach a Dask scheduler at {address!r} within {DASK_TIMEOUT:g} s ({reason})"
        ) from None


WORKERLESS_TIMEOUT = 30.0
"""Seconds a Dask study waits with no worker connected before it fails [s] (a worker
restarted by its nanny reconnects within a few seconds)."""
_POLL = 1.0


def _dask(study: Study, todo: Sequence[int], client) -> Iterator[tuple[int, list]]:
    """Blocks on the cluster; a lost worker's blocks are rerun by the scheduler.

    Each block is one task (``pure=False``), its rows returned to this process, which
    alone writes them: a block rerun after a worker died is still counted once.
    """
    from distributed import wait
    from distributed.core import CommClosedError

    queue, pending = list(reversed(todo)), set[Any]()
    alone_since: float | None = None
    try:
        while queue or pending:
            workers = len(client.nthreads())
            limit = IN_FLIGHT * max(workers, 1)
            while queue and len(pending) < limit:
                pending.add(client.submit(run_block, study, queue.pop(), pure=False))
            try:
                done, pending = wait(pending, timeout=_POLL, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            for future in done:
                yield _dask_result(future)
            if done or workers:
                alone_since = None
            elif alone_since is None:
                alone_since = time.monotonic()
            elif time.monotonic() - alone_since > WORKERLESS_TIMEOUT:
                raise SlfmError(
                    f"no Dask worker has been connected for "
                    f"{WORKERLESS_TIMEOUT:g} s; the finished blocks are kept: run "
                    f"the same command to resume"
                )
    except (OSError, CommClosedError) as exc:
        raise SlfmError(
            f"lost the Dask scheduler ({_first_line(exc)}); the finished blocks "
            f"are kept: run the same command to resume"
        ) from None
    finally:
        for future in pending:
            future.cancel()


def _dask_result(future) -> tuple[int, list]:
    """A finished task's result; a task whose workers kept dying is one line."""
    from distributed import KilledWorker

    try:
        return future.result()
    except KilledWorker:
        raise SlfmError(
            "a block's Dask workers died each time it ran (KilledWorker: too "
            "little memory?); the finished blocks are kept: run the same command "
            "to resume"
        ) from None


def _first_line(exc: BaseException) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def default_workers() -> int:
    """The machine's cores available to this process."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def iter_blocks(
    study: Study, todo: Sequence[int] | None = None, workers: int | None = None, dask: Any = None
) -> Iterator[tuple[int, list[dict[str, Any]]]]:
    """(k, rows) of every block in ``todo`` (default all), in the order they finish.

    Args:
        study: What to run.
        todo: Block numbers to run (:func:`block_range`).
        workers: Local worker processes (default :func:`default_workers`); ignored with
            ``dask``.
        dask: Address of a running ``dask.distributed`` scheduler, e.g.
            ``tcp://127.0.0.1:8786``, or a ``distributed.Client`` (left open).
    """
    workers = default_workers() if workers is None else workers
    workers = check_workers("workers", workers)
    nominal_values(study)  # fail on a bad key before any process starts
    todo = list(range(block_count(study))) if todo is None else list(todo)
    client = connect_dask(dask) if isinstance(dask, str) else dask
    try:
        if client is None:
            yield from _local(study, todo, min(workers, max(len(todo), 1)))
        else:
            yield from _dask(study, todo, client)
    finally:
        if isinstance(dask, str):
            client.close()


@dataclasses.dataclass
class StudyResult:
    """Rows ordered by sample index, the summary, and the wall time [s]."""

    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    wall: float


def run_study(
    study: Study,
    workers: int | None = None,
    dask: Any = None,
    progress: Callable[[int], None] | None = None,
) -> StudyResult:
    """Every sample of ``study``, in memory (for a study on disk, see ``studies.study_store``).

    ``workers`` and ``dask`` as for :func:`iter_blocks`; ``progress(n)`` is called as n more
    samples finish.
    """
    start = time.perf_counter()
    rows: list[dict[str, Any]] = []
    for _, block_rows in iter_blocks(study, workers=workers, dask=dask):
        rows += block_rows
        if progress is not None:
            progress(len(block_rows))
    rows.sort(key=lambda r: r["sample"])
    return StudyResult(rows, summarize(study, rows), time.perf_counter() - start)


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (Wilson 1927), z = 1.96 for 95 %."""
    if n <= 0:
        raise ParameterError(f"n must be >= 1, got {n}")
    p = successes / n
    denom = 1.0 + z * z / n
    center = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    # At 0 or n successes the bound is exactly 0 or 1 (centre and half are then equal)
    low = 0.0 if successes == 0 else max(0.0, center - half)
    high = 1.0 if successes == n else min(1.0, center + half)
    return low, high


def held_counts(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Samples, finished runs, runs that held every constraint, P(held) and its Wilson 95 %."""
    held = sum(bool(r["constraints_satisfied"]) for r in rows)
    return {
        "samples": len(rows),
        "finished": sum(r["status"] == "ok" for r in rows),
        "held": held,
        "p_held": held / len(rows),
        "wilson95": list(wilson_interval(held, len(rows))),
    }


def _quantiles(values: Sequence[float]) -> dict[str, float] | None:
    if not len(values):
        return None
    q = np.quantile(np.asarray(values, dtype=float), [0.05, 0.5, 0.95])
    return {"q05": float(q[0]), "q50": float(q[1]), "q95": float(q[2])}


def summarize(study: Study, rows: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """summary.json: P(all constraints held) with its Wilson 95 % interval, quantiles, worst.

    RMSE, peak-torque and TV(u) quantiles are over the samples that ran to the end (status ok);
    the worst sample is a stopped one if any (the earliest stop), else the largest RMSE.
    ``rows`` is read once, in any order (a stream from disk for a large study): what is
    kept is three floats per finished sample (typed arrays, 8 bytes each), not the rows.
    No wall time: the file is the same however the study was run, interrupted and resumed.
    """
    n = held = 0
    statuses: dict[str, int] = {}
    finished = {k: array.array("d") for k in QUANTILE_METRICS}
    worst_stop = worst_ok = None
    for r in rows:
        n += 1
        held += bool(r["constraints_satisfied"])
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
        if r["status"] == "ok":
            for k in QUANTILE_METRICS:
                finished[k].append(math.nan if r[k] is None else r[k])
            if worst_ok is None or (r["rmse"], -r["sample"]) > (
                worst_ok["rmse"],
                -worst_ok["sample"],
            ):
                worst_ok = r
        elif worst_stop is None or (r["t_end"] or 0.0, r["sample"]) < (
            worst_stop["t_end"] or 0.0,
            worst_stop["sample"],
        ):
            worst_stop = r
    lo, hi = wilson_interval(held, n)
    return {
        "scenario": study.scenario,
        "controller": study.controller,
        "plant": study.plant,
        "samples": n,
        "seed": study.seed,
        "vary": {v.key: v.describe() for v in study.vary},
        "grid": {g.key: f"{g.start:g}:{g.stop:g}:{g.n}" for g in study.grid},
        "set": {k: v for k, v in study.overrides},
        "statuses": {k: statuses[k] for k in sorted(statuses)},
        "p_constraints_held": held / n,
        "p_constraints_held_wilson95": [lo, hi],
        **{k: _quantiles(finished[k]) for k in QUANTILE_METRICS},
        "worst_sample": worst_stop if worst_stop is not None else worst_ok,
    }


QUANTILE_METRICS = ("rmse", "peak_torque", "total_variation_u")
"""Metrics whose 5 %, 50 % and 95 % quantiles over the finished samples summary.json holds."""


def csv_columns(study: Study, nominal: dict[str, Any]) -> list[str]:
    """Columns of ``samples.csv``: sample, seed, the varied values, the metrics, message.

    Known before any sample runs (a list-valued key has one column per element), so a
    block's lines can be written as it finishes.
    """
    values: list[str] = []
    for key in study.keys:  # a grid value is a number; a varied list stays a list
        base = nominal[key]
        is_list = isinstance(base, list) and key in {v.key for v in study.vary}
        values += [f"{key}[{j}]" for j in range(len(base))] if is_list else [key]
    return ["sample", "seed", *values, *SAMPLE_COLUMNS, "message"]


def format_rows(rows: Iterable[dict[str, Any]], columns: Sequence[str]) -> str:
    """CSV lines of ``rows`` (no header).

    Floats with 17 significant digits (an exact round trip), None as an empty field.
    """
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    for r in rows:
        writer.writerow(
            [
                "" if r.get(c) is None else (repr(float(r[c])) if isinstance(r[c], float) else r[c])
                for c in columns
            ]
        )
    return buf.getvalue()


def rows_to_csv(rows: list[dict[str, Any]]) -> str:
    """The rows as CSV text with its header (the columns in order of first appearance)."""
    columns: list[str] = []
    for r in rows:
        columns += [c for c in r if c not in columns]
    return csv_header(columns) + format_rows(rows, columns)


def csv_header(columns: Sequence[str]) -> str:
    """The header line of ``samples.csv``."""
    return format_rows([dict(zip(columns, columns, strict=True))], columns)


_TEXT_COLUMNS = ("status", "message")


def parse_row(columns: Sequence[str], fields: Sequence[str]) -> dict[str, Any]:
    """A row from its CSV fields, as :func:`format_rows` wrote it: the inverse, exactly.

    Empty → None, ``True``/``False`` → bool, ``sample``/``seed`` → int, other fields → float
    (``repr`` round trip); ``status`` and ``message`` stay text.
    """
    if len(fields) != len(columns):
        raise ValueError(f"{len(fields)} fields, expected {len(columns)}")
    row: dict[str, Any] = {}
    for c, f in zip(columns, fields, strict=True):
        if c in _TEXT_COLUMNS:
            row[c] = f
        elif f == "":
            row[c] = None
        elif f in ("True", "False"):
            row[c] = f == "True"
        elif c in ("sample", "seed"):
            row[c] = int(f)
        else:
            row[c] = float(f)
    return row


def study_from_table(scenario: str, table: dict[str, Any]) -> dict[str, Any]:
    """Keyword arguments of :class:`Study` from a scenario's ``[montecarlo]`` table.

    Keys: ``samples``, ``seed``, ``controller``, ``plant``, ``vary`` (a table KEY = "DIST")
    and ``grid`` (a table KEY = "a:b:n").
    """
    known = {"samples", "seed", "controller", "plant", "vary", "grid"}
    for key in table:
        if key not in known:
            raise ParameterError(f"unknown key montecarlo.{key}; known: {', '.join(sorted(known))}")
    out: dict[str, Any] = {
        k: table[k] for k in ("samples", "seed", "controller", "plant") if k in table
    }
    out["vary"] = tuple(Vary.parse(f"{k}={v}") for k, v in _flat(table.get("vary", {})))
    out["grid"] = tuple(GridAxis.parse(f"{k}={v}") for k, v in _flat(table.get("grid", {})))
    return out


def _flat(table: dict[str, Any], prefix: str = "") -> Iterator[tuple[str, Any]]:
    """Dotted keys of a nested TOML table (``[montecarlo.vary] plant.k_s = "..."``)."""
    for key, value in table.items():
        if isinstance(value, dict):
            yield from _flat(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value
