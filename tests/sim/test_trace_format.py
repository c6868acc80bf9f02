"""The two formats of trace.npz (sim/trace.py): compact by default, full with --full-trace.

Requirements of issue 34 item 4: the traces compressed and the drawn-only signals stored
as small as the figures allow, the full resolution one option away, the metrics the same
either way, and every reader reading both formats (and the run directories written before).
"""

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from slfm_mujoco.cli import main
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.sim import trace as trace_module
from slfm_mujoco.sim.trace import (
    DRAWN_TOLERANCE,
    ENCODING,
    EXACT,
    METRICS_FILE,
    TRACE_FILE,
    Trace,
    pack,
    quantized,
    unpack,
)

SHORT = "simulation.t_end=0.3"
"""Long enough for every signal to move, short enough for a unit test."""


def _simulate(out: Path, scenario: str, *options: str) -> dict:
    argv = ["simulate", "--scenario", scenario, "--quiet", "--set", SHORT, "--out", str(out)]
    assert main([*argv, *options]) == 0
    return json.loads((out / METRICS_FILE).read_text())


@pytest.fixture(scope="module")
def rig_runs(tmp_path_factory):
    """table1-rig (sensors, delay, torque limit; rates by filter, as identify needs), twice."""
    root = tmp_path_factory.mktemp("rig")
    hpf = ("--set", "rig.velocity=hpf")
    _simulate(root / "compact", "table1-rig", *hpf)
    _simulate(root / "full", "table1-rig", *hpf, "--full-trace")
    return root / "compact", root / "full"


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.int64, np.int32, np.uint8])
@pytest.mark.parametrize("zigzag", [False, True])
def test_pack_restores_every_bit_pattern(dtype, zigzag):
    """Second differences modulo 2^bits (zigzag or not): any bits back exactly (-0.0,
    denormals, extremes)."""
    rng = np.random.default_rng(34)
    size = np.dtype(dtype).itemsize
    bits = rng.integers(0, 256, size=(3, 257 * size), dtype=np.uint8)
    value = bits.view(dtype).reshape(3, 257)
    back = unpack(pack(value, zigzag), np.dtype(dtype), value.shape, zigzag)
    assert back.dtype == value.dtype and back.tobytes() == value.tobytes()


def test_zigzag_leaves_small_differences_of_either_sign_without_high_bytes():
    steps = np.array([0, 0, 1, 3, 4, 4, 2, -1, -3], dtype=np.int32)  # |2nd difference| <= 3
    planes = pack(steps, zigzag=True)
    assert planes.shape == (4, steps.size) and not planes[1:].any() and planes[0].max() <= 6


def test_compact_keeps_the_computed_rows_exact_and_the_drawn_ones_within_tolerance(rig_runs):
    compact, full = (Trace.load(d) for d in rig_runs)
    assert compact.meta == full.meta
    assert (
        compact.internals.keys() == full.internals.keys() and compact.rig.keys() == full.rig.keys()
    )
    signals = {name: getattr(full, name) for name in trace_module.SIGNALS}
    signals.update({f"ctrl/{k}": v for k, v in full.internals.items()})
    signals.update({f"rig/{k}": v for k, v in full.rig.items()})
    got = {name: getattr(compact, name) for name in trace_module.SIGNALS}
    got.update({f"ctrl/{k}": v for k, v in compact.internals.items()})
    got.update({f"rig/{k}": v for k, v in compact.rig.items()})
    for name, value in signals.items():
        mine = got[name]
        assert mine.dtype == value.dtype and mine.shape == value.shape, name
        rows, back = value.reshape(-1, value.shape[-1]), mine.reshape(-1, value.shape[-1])
        for i, (row, row_back) in enumerate(zip(rows, back, strict=True)):
            if i in EXACT.get(name, ()):
                assert row_back.tobytes() == row.tobytes(), f"{name}[{i}] must be exact"
            else:
                assert np.max(np.abs(row_back - row)) <= DRAWN_TOLERANCE * np.ptp(row), name
    # The full format is the in-memory trace bit for bit, plain .npy members (numpy.load).
    with np.load(rig_runs[1] / TRACE_FILE) as data:
        assert ENCODING not in data.files
        assert data["x"].tobytes() == full.x.tobytes()
        assert data["ctrl/S"].dtype == np.float64
    assert (rig_runs[0] / TRACE_FILE).stat().st_size < (rig_runs[1] / TRACE_FILE).stat().st_size


@pytest.mark.parametrize("scenario", ["table1-tuned", "table1-rig", "table1-fo", "table1-beam"])
def test_metrics_are_the_same_with_a_compact_or_a_full_trace(tmp_path, scenario):
    """metrics.json is computed from the trace in memory: the file's format moves nothing."""
    extra = ["--plant", "beam", "--controller", "proposed_y"] if scenario == "table1-beam" else []
    compact = _simulate(tmp_path / "compact", scenario, *extra)
    full = _simulate(tmp_path / "full", scenario, *extra, "--full-trace")
    for m in (compact, full):
        m.pop("wall_time_s")
        m.pop("provenance")  # the command line differs by --full-trace
    assert compact == full


def test_every_reader_reads_both_formats(rig_runs, tmp_path):
    """Figures, overlays and their differences, run pages, identify's recordings."""
    from slfm_mujoco.identify.recording import read_recording
    from slfm_mujoco.outputs.comparisons import difference_table, plot_overlay
    from slfm_mujoco.outputs.figures import plot_run

    compact, full = rig_runs
    stems = [sorted(p.name for p in plot_run(run, tmp_path / run.name, dpi=20)) for run in rig_runs]
    assert stems[0] == stems[1] and "rig_torque.png" in stems[0]
    assert plot_overlay([compact, full], tmp_path / "overlay", dpi=20)
    table = difference_table({"full": Trace.load(full), "compact": Trace.load(compact)}, "full")
    assert all(v["max"] == 0.0 for v in table["compact"].values())
    a, b = read_recording(compact), read_recording(full)
    for field in ("t", "u", "theta", "alpha"):
        assert getattr(a, field).tobytes() == getattr(b, field).tobytes(), field


def test_an_ideal_rig_stores_its_measurements_once(tmp_path):
    _simulate(tmp_path / "run", "table1-tuned")
    with np.load(tmp_path / "run" / TRACE_FILE) as data:
        table = json.loads(str(data[ENCODING]))
        assert "rig/x_measured.npy" not in zipfile.ZipFile(tmp_path / "run" / TRACE_FILE).namelist()
    assert table["rig/x_measured"] == {"alias": "x"}
    assert table["qpos"]["rows"][1] == {"alias": ["x", 2]}, "MuJoCo's α is x3: one row"
    trace = Trace.load(tmp_path / "run")
    assert trace.rig["x_measured"].tobytes() == trace.x.tobytes()
    assert trace.qpos[1].tobytes() == trace.x[2].tobytes()


def test_equal_rows_of_one_signal_are_stored_once(tmp_path):
    n = 50
    trace = Trace(
        t=np.arange(n) * 1e-3,
        x=np.tile(np.linspace(0.1, 0.2, n), (4, 1)),
        y_d=np.zeros(n),
        u=np.linspace(0.0, 1.0, n),
        kc=np.ones((4, n)),
        qpos=np.zeros((2, n)),
    )
    trace.save(tmp_path)
    with np.load(tmp_path / TRACE_FILE) as data:
        rows = json.loads(str(data[ENCODING]))["x"]["rows"]
    assert rows == ["<f8", {"alias": ["x", 0]}, {"alias": ["x", 0]}, {"alias": ["x", 0]}]
    assert Trace.load(tmp_path).x.tobytes() == trace.x.tobytes()


def _rewrite_encoding(path: Path, change) -> None:
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    table = json.loads(str(arrays[ENCODING]))
    change(table, arrays)
    arrays[ENCODING] = np.array(json.dumps(table))
    trace_module.write_npz(path, arrays)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda t, a: t.update(x={"alias": "nope"}), "signal 'x' is an alias of no earlier signal"),
        (lambda t, a: t["u"].update(codec="zstd"), "encoding['u'] is not a packed signal"),
        (lambda t, a: t["u"].update(shape=[7]), "signal 'u' must be packed as 56 bytes"),
        (lambda t, a: a.pop("u"), "no member for signal 'u'"),
        (lambda t, a: t.update(u=3), "encoding['u'] must be an object, got 3"),
        (
            lambda t, a: t["qpos"]["rows"].__setitem__(1, {"alias": ["x", 9]}),
            "signal 'qpos' has a row alias of no earlier row",
        ),
        (
            lambda t, a: t["x"]["rows"].__setitem__(1, {"grid": [0.0, -1.0]}),
            "encoding['x'] is not a packed signal",
        ),
        (
            lambda t, a: t["x"]["rows"].__setitem__(1, {"grid": [0.0]}),
            "encoding['x'] is not a packed signal",
        ),
    ],
)
def test_a_bad_encoding_is_one_line(tmp_path, change, message):
    _simulate(tmp_path / "run", "table1-tuned")
    _rewrite_encoding(tmp_path / "run" / TRACE_FILE, change)
    with pytest.raises(SlfmError, match=message.replace("[", r"\[").replace("]", r"\]")):
        Trace.load(tmp_path / "run")


def test_a_drawn_row_on_its_grid_moves_by_half_a_step_at_most():
    """quantized: whole steps of DRAWN_TOLERANCE × range from the minimum, read back as
    minimum + steps × step; None where a row cannot be held so."""
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 20.0, 20001)
    for row in (
        np.sin(t) + 0.01 * rng.standard_normal(t.size),
        1e3 + 1e-3 * np.cos(7 * t),
        np.where(t < 10, 0.0, 5.0),
        -1e-300 * np.sin(t),
    ):
        steps, low, step = quantized(row)
        assert steps.dtype == np.int32 and step == DRAWN_TOLERANCE * np.ptp(row)
        back = low + steps.astype(np.float64) * step
        assert np.max(np.abs(back - row)) <= DRAWN_TOLERANCE * np.ptp(row)
        assert np.max(np.abs(back - row)) <= 0.5 * step * (1 + 1e-6) or np.ptp(row) < 1e-200
    assert quantized(np.full(9, 3.0)) is None
    assert quantized(np.array([0.0, np.nan, 1.0])) is None
    assert quantized(np.array([0.0, np.inf])) is None
    assert quantized(1e15 + np.array([0.0, 1e-4, 3e-4])) is None  # below the values' rounding


def test_the_drawn_rows_take_less_room_on_their_grid(rig_runs):
    """The compact trace's drawn rows are grids (issue 34: reproduce's traces 46 MB) and
    its computed rows are packed bits."""
    with np.load(rig_runs[0] / TRACE_FILE) as data:
        table = json.loads(str(data[ENCODING]))
    assert table["x"]["rows"][0] == "<f8" and "grid" in table["x"]["rows"][1]
    assert all("grid" in r for r in table["ctrl/S"]["rows"])


def test_a_compact_trace_of_float32_rows_written_before_the_grids_still_loads(
    rig_runs, tmp_path, monkeypatch
):
    """The former compact format (drawn rows in float32 where invisible) reads as before."""
    full = Trace.load(rig_runs[1])
    monkeypatch.setattr(trace_module, "quantized", lambda row: None)
    full.save(tmp_path / "old")
    with np.load(tmp_path / "old" / TRACE_FILE) as data:
        table = json.loads(str(data[ENCODING]))
    assert table["x"]["rows"][1] == "<f4"  # as the former encoder wrote it
    monkeypatch.undo()
    old = Trace.load(tmp_path / "old")
    assert old.x[0].tobytes() == full.x[0].tobytes()
    assert np.max(np.abs(old.x[1] - full.x[1])) <= DRAWN_TOLERANCE * np.ptp(full.x[1])
