"""The strip chart under a video's arms: y and y_d, and u, against time, with a time cursor.

Drawn once with matplotlib's Agg canvas into an RGB array; each frame copies that array and
paints the cursor's pixel columns, so the panel costs a copy per frame, not a redraw.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from slfm_mujoco.sim.trace import Trace

PANEL_FRACTION = 0.5
"""Panel height as a fraction of the arm view's height."""
CURSOR_RGB = (220, 30, 30)
"""Colour of the time cursor (uint8 RGB)."""
CURSOR_WIDTH = 2
"""Cursor width [px]."""
DPI = 100.0
REFERENCE_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.0}


def panel_height(height: int) -> int:
    """Panel height [px] under an arm view ``height`` px high (even, for H.264)."""
    return max(2, 2 * round(PANEL_FRACTION * height / 2))


class StripChart:
    """y and y_d (left) and u (right) of each run over [start, end] [s], one colour per run.

    Args:
        traces: The runs, in legend order.
        labels: Legend label per run.
        width: Panel width [px].
        height: Panel height [px].
        start: Left end of the time axis [s].
        end: Right end of the time axis [s].
        colours: RGB (0-1) per run.
    """

    def __init__(
        self,
        traces: Sequence[Trace],
        labels: Sequence[str],
        width: int,
        height: int,
        start: float,
        end: float,
        colours: Sequence[Sequence[float]],
    ) -> None:
        self.width, self.height = int(width), int(height)
        fig = Figure(figsize=(self.width / DPI, self.height / DPI), dpi=DPI)
        canvas = FigureCanvasAgg(fig)
        font = max(5.0, min(9.0, self.height / 28))
        ax_y, ax_u = fig.subplots(1, 2)
        for tr, label, colour in zip(traces, labels, colours, strict=False):
            keep = (tr.t >= start - 1e-9) & (tr.t <= end + 1e-9)
            ax_y.plot(tr.t[keep], tr.x[0, keep], color=colour, linewidth=1.2, label=label)
            ax_u.plot(tr.t[keep], tr.u[keep], color=colour, linewidth=1.0)
        first = traces[0]
        keep = (first.t >= start - 1e-9) & (first.t <= end + 1e-9)
        ax_y.plot(first.t[keep], first.y_d[keep], label="y_d", **REFERENCE_STYLE)
        for ax, title in ((ax_y, "tip angle y [rad]"), (ax_u, "torque u [N m]")):
            ax.set_xlim(start, end)
            ax.set_title(title, fontsize=font, pad=2)
            ax.tick_params(labelsize=font * 0.9, pad=1, length=2)
            ax.set_xlabel("t [s]", fontsize=font * 0.9, labelpad=0)
            ax.grid(True, alpha=0.3)
        ax_y.legend(fontsize=font * 0.8, loc="best", frameon=False, handlelength=1.5)
        fig.subplots_adjust(left=0.07, right=0.98, bottom=0.22, top=0.88, wspace=0.2)
        canvas.draw()
        self.background = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        self._axes = []  # (transform of t to display x, top row, bottom row)
        for ax in (ax_y, ax_u):
            box = ax.get_window_extent()
            rows = (self.height - int(round(box.y1)), self.height - int(round(box.y0)))
            self._axes.append((ax.transData, max(rows[0], 0), min(rows[1], self.height)))

    def cursor_columns(self, t: float) -> list[int]:
        """Left pixel column of the cursor at time t [s] in each axes."""
        return [int(round(trans.transform((t, 0.0))[0])) for trans, _, _ in self._axes]

    def frame(self, t: float) -> np.ndarray:
        """The panel (height, width, 3) uint8 with the cursor at time t [s]."""
        out = self.background.copy()
        for column, (_, top, bottom) in zip(self.cursor_columns(t), self._axes, strict=True):
            lo = min(max(column - CURSOR_WIDTH // 2, 0), self.width - CURSOR_WIDTH)
            out[top:bottom, lo : lo + CURSOR_WIDTH] = CURSOR_RGB
        return out
