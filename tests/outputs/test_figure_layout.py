"""Run figures at a fixed layout with decimated lines (issue 34, item 3): the same picture.

A decimated line must cover the pixels the full line covers, and a fixed layout must fit
every title, label and tick label inside the figure without one axes' text running into
another's, on a 20 s run, a short run and a stopped one.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from slfm_mujoco.outputs import plotting
from slfm_mujoco.outputs.comparisons import compare_error_figure, compare_tracking_figure
from slfm_mujoco.outputs.figures import run_figures
from slfm_mujoco.sim.trace import Trace


def _pixels(fig: Figure) -> np.ndarray:
    canvas = FigureCanvasAgg(fig)
    fig.set_dpi(120)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].astype(int)


def _signal(n: int = 40_000, dt: float = 5e-4) -> tuple[np.ndarray, np.ndarray]:
    """A slow swing, gauge noise, and a 48 Hz ringing in the second half (sub-pixel detail)."""
    rng = np.random.default_rng(34)
    t = np.arange(n) * dt
    y = np.sin(2 * t) + 0.05 * rng.standard_normal(n) + (t > t[-1] / 2) * 0.3 * np.sin(300 * t)
    return t, y


@pytest.mark.parametrize("kind", ["line", "held"])
def test_a_decimated_line_draws_the_pixels_of_the_full_line(kind):
    t, y = _signal()
    if kind == "held":
        y = np.round(y, 1)  # a quantized signal held between updates

    def picture(decimate: bool) -> np.ndarray:
        fig, axes = plotting.run_figure(plotting.FIGSIZE_ONE)
        ax = axes[0, 0]
        if decimate:
            getattr(plotting, kind)(ax, t, y, color="C0", linewidth=1.0)
        elif kind == "held":
            ax.step(t, y, where="post", color="C0", linewidth=1.0)
        else:
            ax.plot(t, y, color="C0", linewidth=1.0)
        ax.set_xlim(t[0], t[-1])
        ax.set_ylim(-1.6, 1.6)
        return _pixels(fig)

    full, cut = picture(False), picture(True)
    differ = np.abs(full - cut).max(axis=2)
    # antialiasing at bin edges moves a few pixels by a few levels; no stroke goes missing
    assert (differ > 32).mean() < 0.005, (differ > 32).mean()
    assert (differ > 128).mean() < 0.0005, (differ > 128).mean()


def test_decimation_keeps_each_bins_extremes_ends_and_gaps():
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.5, 1.5, 50_000))  # uneven sampling
    y = rng.standard_normal(t.size)
    y[1234] = np.nan
    bins = 1000
    ts, ys = plotting.decimated(t, y, bins)
    assert len(ts) <= 4 * bins and np.all(np.diff(ts) >= 0)
    assert (ts[0], ts[-1]) == (t[0], t[-1]) and (ys[0], ys[-1]) == (y[0], y[-1])
    assert np.isnan(ys).any()  # the gap stays a gap
    edges = np.linspace(t[0], t[-1], bins + 1)
    k = 500  # one bin away from the NaN: its lowest and highest sample are kept
    inside = (t >= edges[k]) & (t < edges[k + 1])
    kept = ys[(ts >= edges[k]) & (ts < edges[k + 1])]
    assert kept.min() == y[inside].min() and kept.max() == y[inside].max()
    short_t, short_y = t[:100], y[:100]
    assert plotting.decimated(short_t, short_y, bins)[0] is short_t  # nothing to cut


def _run(n: int, status: str = "ok") -> Trace:
    t = np.arange(n) * 5e-4
    y_d = 0.5 * np.sin(t)
    x1 = y_d + 0.2 * np.exp(-5 * t) + 1e-3 * np.sin(50 * t)
    x = np.stack([x1, np.gradient(x1), 0.02 * np.sin(11 * t), 0.2 * np.cos(11 * t)])
    internals = {
        name: np.stack([(k + 1) * 1e-3 * np.cos(t + k) for k in range(4)])
        for name in ("W_norm", "Lambda", "r", "v")
    }
    internals["kb"] = np.full((4, n), 0.5)
    meta = {
        "controller": "proposed",
        "plant": "mujoco",
        "scenario": "table1-tuned",
        "status": status,
        "message": "barrier breach of x3 at t = 0.0105 s: |x3| = 0.21 > k_c3 = 0.2" * 2,
    }
    kc = np.stack([np.full(n, b) for b in (1.5, 6.0, 0.2, 8.0)])
    return Trace(
        t=t,
        x=x,
        y_d=y_d,
        u=np.clip(40 * np.cos(3 * t), -5, 5),
        kc=kc,
        qpos=x[[0, 2]],
        internals=internals,
        meta=meta,
    )


def _text_boxes(fig: Figure):
    """Every text drawn in the figure (tick labels in view), its axes and window box [px]."""
    canvas = FigureCanvasAgg(fig)
    fig.set_dpi(120)
    canvas.draw()
    renderer = canvas.get_renderer()
    for ax in fig.axes:
        texts = [ax.title, *ax.texts]
        if ax.axison:  # an axes turned off draws no axis text
            texts += [ax.xaxis.label, ax.yaxis.label]
            texts += [ax.xaxis.get_offset_text(), ax.yaxis.get_offset_text()]
            (x0, x1), (y0, y1) = sorted(ax.get_xlim()), sorted(ax.get_ylim())
            texts += [lb for lb in ax.get_xticklabels() if x0 <= lb.get_position()[0] <= x1]
            texts += [lb for lb in ax.get_yticklabels() if y0 <= lb.get_position()[1] <= y1]
        for text in texts:
            if text.get_visible() and text.get_text():
                yield ax, text, text.get_window_extent(renderer)
    if fig._suptitle is not None:  # noqa: SLF001
        yield None, fig._suptitle, fig._suptitle.get_window_extent(renderer)  # noqa: SLF001


CASES = {"20 s run": (40_000, "ok"), "0.3 s run": (600, "ok"), "stopped": (21, "barrier_breach")}


@pytest.mark.parametrize("case", CASES)
def test_every_run_figure_fits_its_text_at_the_fixed_layout(case):
    trace = _run(*CASES[case])
    figs = run_figures(trace)
    if case != "stopped":
        other = _run(CASES[case][0])
        other.meta = {**other.meta, "controller": "dsc"}
        figs["fig13"] = compare_tracking_figure({"proposed": trace, "dsc": other})
        figs["fig14"] = compare_error_figure({"proposed": trace, "dsc": other})
    for stem, fig in figs.items():
        assert fig.get_layout_engine() is None, stem
        width, height = fig.get_size_inches() * 120
        boxes = list(_text_boxes(fig))
        for _, text, box in boxes:
            inside = box.x0 >= -1 and box.y0 >= -1 and box.x1 <= width + 1 and box.y1 <= height + 1
            assert inside, f"{stem}: {text.get_text()!r} at {box} outside {width}x{height}"
        for ax, text, box in boxes:  # no text of one axes over another axes' plot area
            for other_ax in fig.axes:
                if other_ax is ax or not other_ax.axison:
                    continue
                area = other_ax.get_window_extent()
                assert not box.overlaps(area), f"{stem}: {text.get_text()!r} over another axes"
        titles = [(t, b) for a, t, b in boxes if a is None or t is a.title]
        for (t1, b1), (t2, b2) in itertools.combinations(titles, 2):
            assert not b1.overlaps(b2), f"{stem}: {t1.get_text()!r} over {t2.get_text()!r}"
