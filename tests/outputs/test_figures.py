"""Figures by structure: axes, lines, labels with units, legends, bands; atomic files."""

import json

import numpy as np
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure

from slfm_mujoco.cli import main
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.outputs import comparisons as C
from slfm_mujoco.outputs import figures as F
from slfm_mujoco.outputs import labels as Lb
from slfm_mujoco.outputs import plotting
from slfm_mujoco.sim.trace import Trace


def synthetic_trace(
    n=200,
    duration=2.0,
    controller="proposed",
    plant="mujoco",
    phase=0.0,
    offset=0.0,
    internals=True,
):
    """A Trace of the closed loop's shapes, made of sinusoids."""
    t = np.linspace(0.0, duration, n)
    y_d = np.sin(t) + np.sin(2 * t)
    y = y_d + 0.02 * np.sin(5 * t + phase) + offset
    alpha = 0.03 * np.sin(7 * t + phase)
    x = np.stack([y, np.gradient(y, t), alpha, np.gradient(alpha, t)])
    kc = np.stack(
        [2 + 0.2 * np.sin(t), 4 + 0.4 * np.sin(t), 0.4 + 0.04 * np.sin(t), 25 + 2.5 * np.sin(t)]
    )
    sig = np.stack([0.01 * (k + 1) * np.sin((k + 1) * t) for k in range(4)])
    signals = {
        "S": sig,
        "v": sig,
        "r": 0.1 * sig,
        "kb": 0.9 * kc,
        "Lambda": sig + 0.5,
        "W_norm": sig + 1.0,
        "x_d": np.stack([y_d] * 4),
    }
    if internals == "dsc":
        signals = {"S": sig}
    elif not internals:
        signals = {}
    meta = {
        "scenario": "table1",
        "plant": plant,
        "controller": controller,
        "form": None,
        "params": {},
        "segments": None,
        "status": "ok",
        "message": "",
    }
    return Trace(
        t=t,
        x=x,
        y_d=y_d,
        u=0.5 * np.cos(3 * t + phase),
        kc=kc,
        qpos=np.stack([y - alpha, alpha]),
        internals=signals,
        meta=meta,
    )


def legend_labels(ax):
    legend = ax.get_legend()
    assert legend is not None, f"axes {ax.get_ylabel()!r} has no legend"
    return [text.get_text() for text in legend.get_texts()]


def line_labels(ax):
    return [line.get_label() for line in ax.get_lines() if not line.get_label().startswith("_")]


def has_band(ax):
    return any(isinstance(c, PolyCollection) for c in ax.collections)


@pytest.fixture(scope="module")
def trace():
    return synthetic_trace()


@pytest.mark.parametrize("stem", list(F.RUN_FIGURES))
def test_every_run_figure_is_labelled(trace, stem):
    fig = F.RUN_FIGURES[stem][0](trace)
    assert isinstance(fig, Figure)
    axes = fig.get_axes()
    assert axes
    for ax in axes:
        assert "[" in ax.get_ylabel() and "]" in ax.get_ylabel(), ax.get_ylabel()  # unit
        assert line_labels(ax), f"{stem}: axes without a labelled line"
        assert legend_labels(ax)
    assert axes[-1].get_xlabel() == "t [s]"
    fig.canvas.draw()  # renders without error


def test_tracking_figure(trace):
    fig = F.tracking_figure(trace)
    top, bottom = fig.get_axes()
    assert set(legend_labels(top)) == {"y = x1", "y_d", "±k_c1"}
    assert has_band(top)
    assert "Fig. 4" in top.get_title() and "proposed" in top.get_title()
    assert legend_labels(bottom) == ["S1 = y − y_d"]
    [s1] = [ln for ln in bottom.get_lines() if ln.get_label() == "S1 = y − y_d"]
    np.testing.assert_allclose(s1.get_ydata(), trace.error)


@pytest.mark.parametrize("index", [2, 3, 4])
def test_state_figures_show_their_constraint(trace, index):
    [ax] = F.state_figure(trace, index).get_axes()
    assert set(legend_labels(ax)) == {f"x{index}", f"±k_c{index}"}
    assert has_band(ax)
    [line] = [ln for ln in ax.get_lines() if ln.get_label() == f"x{index}"]
    np.testing.assert_allclose(line.get_ydata(), trace.x[index - 1])
    assert f"Fig. {index + 3}" in ax.get_title()


def test_state_figure_rejects_bad_index(trace):
    with pytest.raises(SlfmError, match="state index must be 1, 2, 3 or 4, got 5"):
        F.state_figure(trace, 5)


def test_weight_norms_default_to_w2_and_w4(trace):
    axes = F.weight_norm_figure(trace).get_axes()
    assert [legend_labels(ax) for ax in axes] == [["‖Ŵ2‖"], ["‖Ŵ4‖"]]


@pytest.mark.parametrize(
    "fn, prefix, banded",
    [
        (F.adaptive_gain_figure, "Λ", False),
        (F.compensation_figure, "r", False),
        (F.compensated_error_figure, "v", True),
    ],
)
def test_four_panel_figures(trace, fn, prefix, banded):
    axes = fn(trace).get_axes()
    assert len(axes) == 4
    for i, ax in enumerate(axes, start=1):
        assert f"{prefix}{i}" in line_labels(ax)
        assert has_band(ax) == banded
        if banded:
            assert f"±k_b{i}" in legend_labels(ax)


def test_control_figure(trace):
    [ax] = F.control_figure(trace).get_axes()
    assert ax.get_ylabel() == "u [N·m]"
    assert legend_labels(ax) == ["u"]


def test_missing_controller_signal_is_one_line_error():
    dsc = synthetic_trace(controller="dsc", internals="dsc")
    with pytest.raises(SlfmError, match=r"no controller signal 'Lambda' \(has: S\)"):
        F.adaptive_gain_figure(dsc)
    assert set(F.run_figures(dsc)) == {
        "fig04_tracking",
        "fig05_x2",
        "fig06_x3",
        "fig07_x4",
        "fig12_u",
        "transient",
    }


def test_compare_figures_one_line_per_controller():
    traces = {
        name: synthetic_trace(controller=name, phase=k)
        for k, name in enumerate(("proposed", "dsc", "smc"))
    }
    [ax] = C.compare_tracking_figure(traces).get_axes()
    assert legend_labels(ax) == ["y_d", "proposed", "dsc", "smc"]
    assert "Fig. 13" in ax.get_title()
    [ax] = C.compare_error_figure(traces).get_axes()
    labels = legend_labels(ax)
    assert [lb.split()[0] for lb in labels] == ["proposed", "dsc", "smc"]
    assert all("RMS" in lb for lb in labels)
    assert ax.get_ylabel() == "S1 = y − y_d [rad]"


def test_plant_overlay_figure_layout():
    traces = {
        "mujoco": synthetic_trace(),
        "integer": synthetic_trace(offset=0.01),
        "fractional": synthetic_trace(phase=0.2, n=150),
    }
    fig = C.plant_overlay_figure(traces)
    axes = fig.get_axes()
    assert len(axes) == 6  # (y, α, u) × (signals, differences)
    for row in range(3):
        left, right = axes[2 * row], axes[2 * row + 1]
        assert line_labels(left) == ["mujoco", "integer", "fractional"]
        assert [lb.split()[0] for lb in legend_labels(right)] == ["integer", "fractional"]
        assert right.get_ylabel().startswith("Δ")
    assert "reference mujoco" in fig._suptitle.get_text()


def test_difference_table_values():
    ref = synthetic_trace()
    shifted = synthetic_trace(offset=0.01)
    table = C.difference_table({"integer": shifted, "mujoco": ref})
    assert list(table) == ["integer"]
    assert table["integer"]["y"]["max"] == pytest.approx(0.01)
    assert table["integer"]["y"]["rms"] == pytest.approx(0.01)
    assert table["integer"]["u"] == {"max": 0.0, "rms": 0.0}
    md = C.format_difference_table(table)
    assert md.count("\n") == 2 and "integer − mujoco" in md


def test_differences_on_a_common_grid():
    """Different sample grids and spans: linear y interpolates exactly; u is held."""

    def ramp(n, t_end):
        tr = synthetic_trace(n=n, duration=t_end)
        tr.x[0] = 2.0 * tr.t
        tr.u = np.floor(tr.t * 4) / 4  # steps at multiples of 0.25 s
        return tr

    ref, other = ramp(201, 2.0), ramp(73, 1.5)
    name, t, diffs = C.differences({"mujoco": ref, "integer": other})
    assert name == "mujoco" and t[0] == 0.0 and t[-1] <= 1.5
    assert np.max(np.abs(diffs["integer"]["y"])) < 1e-12
    np.testing.assert_array_equal(
        C.resample(
            np.array([0.0, 1.0]), np.array([3.0, 4.0]), np.array([0.0, 0.5, 0.99, 1.0]), hold=True
        ),
        [3.0, 3.0, 3.0, 4.0],
    )


def test_difference_errors():
    with pytest.raises(SlfmError, match="reference 'beam' is not among the traces"):
        C.difference_table({"mujoco": synthetic_trace()}, reference="beam")
    late = synthetic_trace()
    late.t = late.t + 10.0
    with pytest.raises(SlfmError, match="share no time span"):
        C.difference_table({"mujoco": synthetic_trace(), "integer": late})


def test_save_figure_is_atomic(tmp_path, trace):
    path = plotting.save_figure(F.control_figure(trace), tmp_path / "sub" / "u.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in path.parent.iterdir()) == ["u.png"]
    with pytest.raises(SlfmError, match="must end in .png"):
        plotting.save_figure(F.control_figure(trace), tmp_path / "u.txt")


def test_plot_run_single_run(tmp_path, trace):
    trace.save(tmp_path / "run")
    paths = F.plot_run(tmp_path / "run", dpi=30)
    assert sorted(p.stem for p in paths) == sorted(F.RUN_FIGURES)
    assert all(p.parent == tmp_path / "run" / "figures" and p.stat().st_size > 0 for p in paths)


def test_plot_run_compare_and_plants_directories(tmp_path):
    for k, name in enumerate(("proposed", "dsc", "smc")):
        signals = True if name == "proposed" else "dsc"
        synthetic_trace(controller=name, phase=k, internals=signals).save(tmp_path / "cmp" / name)
    names = {
        p.relative_to(tmp_path / "out").as_posix()
        for p in F.plot_run(tmp_path / "cmp", tmp_path / "out", dpi=30)
    }
    assert {
        "fig13_compare_tracking.png",
        "fig14_compare_error.png",
        "proposed/fig11_v.png",
        "dsc/fig04_tracking.png",
    } <= names
    assert "plants.png" not in names

    for k, plant in enumerate(("mujoco", "integer", "fractional")):
        synthetic_trace(plant=plant, offset=0.001 * k, internals=False).save(
            tmp_path / "mvp" / f"run_{plant}"
        )
    paths = F.plot_run(tmp_path / "mvp", dpi=30)
    names = {p.name for p in paths}
    assert {"plants.png", "plants_differences.json", "plants_differences.md"} <= names
    table = json.loads((tmp_path / "mvp" / "figures" / "plants_differences.json").read_text())
    assert table["reference"] == "mujoco"
    assert table["differences"]["fractional"]["y"]["max"] == pytest.approx(0.002)


def test_plot_run_errors(tmp_path):
    with pytest.raises(SlfmError, match="does not exist"):
        F.plot_run(tmp_path / "nope")
    with pytest.raises(SlfmError, match="no trace.npz in run directory"):
        F.plot_run(tmp_path)


def test_cli_plot(tmp_path, capsys, trace):
    trace.save(tmp_path / "run")
    out = str(tmp_path / "figs")
    assert main(["plot", str(tmp_path / "run"), "--out", out, "--dpi", "30"]) == 0
    assert f"wrote {len(F.RUN_FIGURES)} file(s)" in capsys.readouterr().out
    assert main(["plot", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("slfm plot: error: ") and err.count("\n") == 1


def test_comparison_marks_stopped_runs_and_keeps_the_scale():
    ok = synthetic_trace(controller="proposed")
    bad = synthetic_trace(controller="dsc", n=50, duration=0.5)
    bad.x[0] = bad.x[0] + 1e3 * bad.t**3
    bad.meta["status"] = "diverged"
    traces = {"proposed": ok, "dsc": bad}
    [ax] = C.compare_error_figure(traces).get_axes()
    assert legend_labels(ax)[1].startswith("dsc [diverged at 0.5 s]")
    assert ax.get_ylim()[1] < 1.0  # set by the completed run, not by the diverged one
    [ax] = C.compare_tracking_figure(traces).get_axes()
    assert ax.get_ylim()[1] < 3.0


def test_plant_overlay_without_common_span_still_draws():
    stopped = synthetic_trace(n=2, duration=1e-4, internals=False)
    fig = C.plant_overlay_figure({"mujoco": synthetic_trace(), "integer": stopped})
    assert any("share no time span" in t.get_text() for t in fig.get_axes()[1].texts)


def test_beam_frequency_figure_structure():
    from types import SimpleNamespace

    from slfm_mujoco.outputs.comparisons import beam_frequency_figure

    n = (5, 10, 20)
    exact = np.array([18.5, 116.0])
    errors = np.array([[9e-3, 3e-2], [2.3e-3, 8e-3], [5.7e-4, 2e-3]])
    table = SimpleNamespace(
        segments=n,
        exact=exact,
        frequencies=exact * (1 + errors),
        errors=errors,
        beam=SimpleNamespace(length=0.5, ei=1.3, rho_a=0.75),
    )
    fig = beam_frequency_figure(table)
    ax_w, ax_e = fig.axes
    assert ax_w.get_ylabel() == "natural frequency ω_n [rad/s]"
    assert "[–]" in ax_e.get_ylabel() and ax_e.get_xscale() == "log"
    labels = [line.get_label() for line in ax_e.get_lines()]
    assert labels == ["mode 1", "mode 2", "slope −2"]
    np.testing.assert_allclose(ax_e.get_lines()[0].get_ydata(), errors[:, 0])


def test_plot_overlays_two_runs_of_one_controller_labelled_by_the_gain(tmp_path, capsys):
    for name, c1 in (("a", 15.0), ("b", 30.0)):
        tr = synthetic_trace(phase=c1)
        tr.meta["scenario_tables"] = {"proposed": {"c": [c1, 60.0]}, "plant": {"k_s": 7.8}}
        tr.save(tmp_path / name)
    out = tmp_path / "overlay"
    assert (
        main(["plot", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out), "--dpi", "30"])
        == 0
    )
    assert "wrote 3 file(s)" in capsys.readouterr().out
    loaded = {n: Trace.load(tmp_path / n) for n in ("a", "b")}
    assert Lb.run_labels(loaded) == {"a": "proposed.c=[15.0, 60.0]", "b": "proposed.c=[30.0, 60.0]"}
    fig = C.compare_error_figure({Lb.run_labels(loaded)[n]: tr for n, tr in loaded.items()})
    labels = line_labels(fig.axes[0])
    assert [label.split(" (")[0] for label in labels] == [
        "proposed.c=[15.0, 60.0]",
        "proposed.c=[30.0, 60.0]",
    ]
    assert main(["plot", str(tmp_path / "a"), str(tmp_path / "a")]) == 0  # same run twice


def test_stopped_run_gets_one_figure_that_names_the_reason():
    tr = synthetic_trace(n=3, duration=0.002)
    tr.meta.update(status="barrier_breach", message="|v2| = 80.61 reached k_b2 at t = 0 s")
    figs = F.run_figures(tr)
    assert list(figs) == ["stopped"]
    texts = " ".join(t.get_text() for ax in figs["stopped"].axes for t in ax.texts)
    assert "barrier_breach: |v2| = 80.61" in texts


def test_transient_figure_shows_the_first_0_3_s(trace):
    fig = F.transient_figure(synthetic_trace(n=2001, duration=20.0))
    t_max = max(line.get_xdata().max() for line in fig.axes[0].get_lines())
    assert 0.29 <= t_max <= 0.3 + 1e-9
    assert [ax.get_ylabel() for ax in fig.axes] == [
        "tip angle [rad]",
        "S1 [rad]",
        "deflection x3 [rad]",
        "u [N·m]",
    ]


@pytest.mark.parametrize("stem", ["fig04_tracking", "fig11_v", "fig12_u"])
def test_a_png_figure_is_its_rendering_in_a_palette(tmp_path, trace, stem):
    """save_figure's palette PNG against matplotlib's own RGBA of the same figure: the
    same size, and the colours moved by at most a few levels in 255 (antialiased edges
    most): over 288 figures of `slfm reproduce` the mean was at most 1.4 and the 99th
    percentile at most 13 (issue 34). A 16-colour palette fails this test."""
    from PIL import Image

    figs = F.run_figures(trace)
    fig = figs[stem]
    path = plotting.save_figure(fig, tmp_path / "f.png", dpi=120)
    png = Image.open(path)
    assert png.mode == "P" and len(png.getcolors(1 << 16)) <= plotting.PNG_COLOURS
    ref = tmp_path / "ref.png"
    fig.savefig(ref, format="png", dpi=120)
    exact = np.asarray(Image.open(ref).convert("RGB"), dtype=int)
    error = np.abs(np.asarray(png.convert("RGB"), dtype=int) - exact).max(axis=2)
    assert error.shape == exact.shape[:2]
    assert error.mean() <= 2.0 and np.percentile(error, 99) <= 16
