"""Property-based tests (Hypothesis) of the promise of issue 10.

1. Generated scenario tables and ``--set`` values (wrong types, extreme floats, wrong
   lengths, unknown keys) either load into a valid scenario or raise one
   :class:`SlfmError` line; never another exception.
2. Generated traces (short, NaN-laden, wrong shapes, odd metadata) either plot or give
   the one-line error.
3. The run-directory writer, interrupted at a random line of its code (as SIGINT would be:
   never while it holds signals back), leaves the old run or the new one, never a mix.

The default profile keeps the default test run short; ``-m slow`` runs the same
properties with many more examples.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from slfm_mujoco.cli.common import parse_assignments
from slfm_mujoco.errors import SlfmError, signals_are_held
from slfm_mujoco.scenario.scenario import Scenario, load_scenario, scenario_from_dict
from slfm_mujoco.scenario.tables import TABLES, known_tables, table_fields
from slfm_mujoco.sim import run_dir, trace
from slfm_mujoco.sim.trace import METRICS_FILE, Trace

FAST = settings(
    max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
LONG = settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _one_line(exc: BaseException) -> None:
    text = str(exc)
    assert text and "\n" not in text and "Traceback" not in text, text


# -- 1. scenario tables and --set values --------------------------------------------------

floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e308, -1e308, 1e-300, 5e4, 1e-12, 0.5, 2.0]),
)
scalars = st.one_of(
    floats,
    st.integers(-(10**30), 10**30),
    st.booleans(),
    st.text(max_size=8),
    st.sampled_from(["plant", "fast", "rk4", "false"]),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=6), st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=8,
)


def _keys() -> list[str]:
    keys = []
    for table in known_tables():
        keys += [f"{table}.{k}" for k in table_fields(table)]
    return keys


KNOWN_KEYS = _keys()
key_names = st.one_of(
    st.sampled_from(KNOWN_KEYS),
    st.sampled_from(KNOWN_KEYS).map(lambda k: k[:-1] or "x"),
    st.text(min_size=1, max_size=12),
    st.sampled_from(["name", "description", "extends", "plant", "paper.x.y", "a.b.c"]),
)


def _valid(s: Scenario) -> None:
    """What a loaded scenario guarantees: finite clocks inside their budget, x0 inside k_c."""
    sim = s.simulation
    assert all(math.isfinite(v) and v > 0 for v in (sim.t_end, sim.dt, sim.control_period))
    assert sim.n_control >= 1 and sim.t_end / sim.dt <= sim.step_budget
    assert np.all(np.abs(s.x0) < s.constraints.kc(0.0))
    for name in ("j_eq", "j_l", "k_s", "link_length"):
        assert math.isfinite(getattr(s.plant, name)) and getattr(s.plant, name) > 0
    assert 0 < s.q <= 1 and isinstance(s.disturbance, bool)


def _load_or_one_line(make) -> None:
    try:
        scenario = make()
    except SlfmError as exc:
        _one_line(exc)
    else:
        _valid(scenario)


@FAST
@given(st.dictionaries(key_names, values, max_size=4))
def test_overrides_load_or_one_line(overrides):
    _load_or_one_line(lambda: load_scenario("table1-tuned", overrides))


def _toml_text(value) -> st.SearchStrategy[str]:
    return st.sampled_from(
        [
            "1",
            "1e308",
            "nan",
            "-inf",
            "true",
            '"0.5"',
            "[1, 2]",
            '[1, "a", 3, 4]',
            "[true, 1, 1, 1]",
            "{a = 1}",
            "",
            "abc",
            "[1e308, 1e308, 1e308, 1e308]",
            "0",
            "-1",
            "[]",
            '"plant"',
        ]
    )


@FAST
@given(st.lists(st.tuples(key_names, _toml_text(None)), max_size=4))
def test_set_strings_load_or_one_line(items):
    """``--set KEY=VALUE`` as the CLI reads it: TOML values, bare words as strings."""

    def make():
        return load_scenario("table2-tuned", parse_assignments([f"{k}={v}" for k, v in items]))

    _load_or_one_line(make)


tables = st.dictionaries(
    st.one_of(
        st.sampled_from([*TABLES, *known_tables(), "simulaton", "proposd", "name"]),
        st.text(max_size=6),
    ),
    st.one_of(
        st.dictionaries(
            st.one_of(
                st.sampled_from(KNOWN_KEYS).map(lambda k: k.split(".", 1)[1]), st.text(max_size=6)
            ),
            values,
            max_size=4,
        ),
        scalars,
    ),
    max_size=5,
)


@FAST
@given(tables)
def test_scenario_tables_load_or_one_line(data):
    """A whole scenario file (as TOML parses it) on top of table1-tuned's tables."""
    from slfm_mujoco.scenario.scenario import SCENARIO_DIR, _read_toml

    base = _read_toml(SCENARIO_DIR / "table1-tuned.toml")
    for key, value in data.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            base[key] = {**base[key], **value}
        else:
            base[key] = value
    _load_or_one_line(lambda: scenario_from_dict(base))


@pytest.mark.slow
@LONG
@given(st.dictionaries(key_names, values, max_size=5), tables)
def test_scenarios_load_or_one_line_long(overrides, data):
    _load_or_one_line(lambda: load_scenario("table1-tuned", overrides))
    _load_or_one_line(lambda: scenario_from_dict({**data, "name": "x"}))


# -- 2. generated traces ------------------------------------------------------------------


def _array(n: int, rows: int | None, draw) -> np.ndarray:
    shape = (n,) if rows is None else (rows, n)
    if draw(st.integers(0, 9)) == 0:  # a wrong shape, sometimes
        shape = draw(st.sampled_from([(n + 1,), (max(n - 1, 0),), (3, n), (n, 4), (), (2, 2, n)]))
    a = np.asarray(
        draw(st.lists(st.floats(-10, 10), min_size=1, max_size=1))[0]
        + np.linspace(0.0, 1.0, int(np.prod(shape)))
    ).reshape(shape)
    if a.size and draw(st.integers(0, 5)) == 0:
        a.flat[draw(st.integers(0, a.size - 1))] = draw(st.sampled_from([np.nan, np.inf]))
    return a


@st.composite
def trace_files(draw) -> dict:
    n = draw(st.integers(0, 25))
    t = np.arange(n) * 1e-3
    order = draw(st.sampled_from(["increasing", "reversed", "repeated"]))
    if order == "reversed":
        t = t[::-1].copy()
    elif order == "repeated" and n:
        t[-1] = t[0]
    arrays = {
        "t": t,
        "x": _array(n, 4, draw),
        "y_d": _array(n, None, draw),
        "u": _array(n, None, draw),
        "kc": np.abs(_array(n, 4, draw)) + 1.0,
        "qpos": _array(n, 2, draw),
    }
    if draw(st.booleans()):
        arrays["ctrl/S"] = _array(n, 4, draw)
    meta = draw(
        st.one_of(
            st.fixed_dictionaries(
                {
                    "plant": st.sampled_from(["integer", "mujoco", 3, None]),
                    "controller": st.sampled_from(["proposed", "smc", ["x"]]),
                    "status": st.sampled_from(["ok", "diverged", 1]),
                }
            ),
            st.lists(st.integers(), max_size=2),
            st.integers(),
        )
    )
    arrays["meta"] = np.array(json.dumps(meta))
    drop = draw(st.sampled_from([None, None, None, "t", "meta", "x"]))
    if drop:
        del arrays[drop]
    return arrays


def _plot_or_one_line(arrays: dict, truncate: bool) -> None:
    from slfm_mujoco.outputs.figures import plot_run

    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        run.mkdir()
        path = run / trace.TRACE_FILE
        trace.write_npz(path, arrays)
        if truncate:
            path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
        try:
            written = plot_run(run, Path(tmp) / "figures", dpi=20)
        except SlfmError as exc:
            _one_line(exc)
            assert not list(Path(tmp).rglob("*.part"))
        else:
            assert written and all(p.is_file() for p in written)


@settings(
    max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(trace_files(), st.booleans())
def test_traces_plot_or_one_line(arrays, truncate):
    _plot_or_one_line(arrays, truncate)


@pytest.mark.slow
@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trace_files(), st.booleans())
def test_traces_plot_or_one_line_long(arrays, truncate):
    _plot_or_one_line(arrays, truncate)


# -- 3. the run-directory writer under interruption --------------------------------------

WATCHED = {run_dir.__file__, trace.__file__}


class _Interrupter:
    """A trace function that raises KeyboardInterrupt at the k-th line executed in the
    writer's modules, as SIGINT would: while SIGINT is held back, it waits."""

    def __init__(self, k: int) -> None:
        self.k, self.count, self.fired = k, 0, False

    def __call__(self, frame, event, arg):
        if event == "call":  # (Python drops what __del__ raises: not an interruption point)
            return (
                self
                if frame.f_code.co_filename in WATCHED and frame.f_code.co_name != "__del__"
                else None
            )
        if event == "line" and not self.fired:
            self.count += 1
            if self.count >= self.k and not signals_are_held():
                self.fired = True
                raise KeyboardInterrupt
        return self


class _Result:
    def __init__(self, tag: float) -> None:
        n = 30
        self.trace = Trace(
            t=np.arange(n) * 1e-3,
            x=np.full((4, n), tag),
            y_d=np.zeros(n),
            u=np.full(n, tag),
            kc=np.ones((4, n)),
            qpos=np.zeros((2, n)),
            meta={"tag": tag},
        )
        self.metrics = {"tag": tag, "steps": n}


def _tag(out: Path) -> float:
    tr = Trace.load(out)
    metrics = json.loads((out / METRICS_FILE).read_text())
    assert tr.meta["tag"] == metrics["tag"] == float(tr.u[0]), "a mix of two runs"
    return metrics["tag"]


def _interrupted_write(k: int, exchange: bool) -> None:
    """``exchange`` False: the fallback of two renames, as where renameat2 is missing."""
    with pytest.MonkeyPatch.context() as mp, tempfile.TemporaryDirectory() as tmp:
        if not exchange:
            mp.setattr(run_dir, "_exchange", lambda a, b: False)
        out = Path(tmp) / "run"
        run_dir.write_run(out, _Result(1.0))
        interrupter = _Interrupter(k)
        sys.settrace(interrupter)
        try:
            run_dir.write_run(out, _Result(2.0))
        except KeyboardInterrupt:
            pass
        finally:
            sys.settrace(None)
        assert _tag(out) in ((1.0, 2.0) if interrupter.fired else (2.0,))
        run_dir.write_run(out, _Result(3.0))  # the next writer cleans whatever was left
        assert _tag(out) == 3.0
        assert sorted(p.name for p in Path(tmp).iterdir()) == ["run"]


@settings(
    max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(st.integers(1, 400), st.booleans())
def test_interrupted_writer_leaves_old_or_new(k, exchange):
    _interrupted_write(k, exchange)


@pytest.mark.slow
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 1500), st.booleans())
def test_interrupted_writer_leaves_old_or_new_long(k, exchange):
    _interrupted_write(k, exchange)
