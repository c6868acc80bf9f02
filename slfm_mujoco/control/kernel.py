"""Controllers whose arithmetic is one compiled kernel over rows of samples.

A :class:`KernelController` (the proposed design, DSC, SMC, LQR) holds its parameters as
one row ``params`` (stacked (B, k) by :meth:`Controller.stack`), its fractional states in
``stepper`` (None without any), and its reference signals tabulated on the control grid
(:meth:`KernelController._tabulate`); :func:`kernel_rows` runs its ``update_rows`` kernel
from Python, and the compiled engine (:mod:`slfm_mujoco.sim.engine`) reads the same
``params`` and table.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from slfm_mujoco.control.base import Controller, Task
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.fractional.caputo import CaputoStepper, MixedStepper


class KernelController(Controller):
    """A controller of ``params``, a stepper and a reference table (module docstring)."""

    params: np.ndarray
    """The kernel's parameters, (k,), or (B, k) when stacked."""
    stepper: CaputoStepper | MixedStepper | None = None
    """The controller's own (fractional) states, all samples side by side; None without."""

    def _advance(
        self, u: np.ndarray, deriv: np.ndarray, solve: Callable | None = None
    ) -> np.ndarray | float:
        """Advance ``self.stepper`` by ``deriv`` (..., n); return u, (B,) or a float.

        ``solve``: the linearly implicit correction of ``MixedStepper.advance``, if any.
        A sample whose derivative is not finite gets u = NaN (the loop's monitor stops it)
        and a zero derivative, so that the others of its batch go on.
        """
        bad = ~np.isfinite(deriv).all(axis=-1)
        if bad.any():
            deriv = np.where(bad[..., None], 0.0, deriv)
            u = np.where(bad, np.nan, u)
        if isinstance(self.stepper, MixedStepper):
            self.stepper.advance(deriv.ravel(), solve)
        elif self.stepper is not None and solve is None:
            self.stepper.advance(deriv.ravel())
        else:
            raise SlfmError(f"{self.name}: no stepper for a linearly implicit step (reset first)")
        return u if self.tasks is not None else float(u)

    def _states(self) -> np.ndarray:
        """The stepper's states y, every sample side by side, flat (made by ``reset``)."""
        if self.stepper is None:
            raise SlfmError(f"{self.name}: update() before reset()")
        return self.stepper.y

    def _tabulate(self, t0: float, fn: Callable[[Task, np.ndarray], list]) -> None:
        """Tabulate ``fn(task, t)`` (k rows) on the control grid from t0 for every sample.

        The table is (k, n) for a single controller, (B, k, n) when stacked; see
        :meth:`_lookup`. Used for the reference signals, computed once per run.
        """
        task = self.task
        self._t0 = t0
        self._grid = t0 + task.control_period * np.arange(task.n_control + 2)
        self._fn = fn
        rows = [np.stack(fn(tk, self._grid)) for tk in (self.tasks or (task,))]
        self._table = np.stack(rows) if self.tasks is not None else rows[0]

    def _lookup(self, t: float) -> np.ndarray:
        """The tabulated rows at t, (..., k): from the table on the grid, else computed."""
        k = int(round((t - self._t0) / self.task.control_period))
        if 0 <= k < self._grid.size and abs(self._grid[k] - t) <= 1e-9:
            return self._table[..., k]
        times = np.asarray(t, dtype=float)
        rows = [np.stack(self._fn(tk, times)) for tk in (self.tasks or (self.task,))]
        return np.stack(rows) if self.tasks is not None else rows[0]


def kernel_rows(
    rows: Callable[..., None],
    ctrl: KernelController,
    t: float,
    x: np.ndarray,
    signals: Sequence[tuple[str, int, int]],
    y: np.ndarray | None = None,
    du: Any = 0.0,
    ref: np.ndarray | None = None,
) -> tuple[Any, ...]:
    """Run a controller's compiled ``update_rows`` kernel from Python on one or B samples.

    ``rows(t, x, y, p, ref, du, deriv, sig, u)`` takes (B, ...) arrays; x is (4,) or
    (B, 4), y the controller's states (n,) or (B, n) (none by default), ``ctrl.params``
    its parameters, ``ref`` the reference row at t (default: ``ctrl._lookup(t)``).
    ``signals`` names the columns of sig: (name, first, end). Returns (u (B,), signals)
    for rows of y's or x's batch, plus deriv (B, n) when y is given.
    """
    xs = np.atleast_2d(np.asarray(x, dtype=float))
    ys = np.zeros((xs.shape[0], 0)) if y is None else np.atleast_2d(y)
    n = max(xs.shape[0], ys.shape[0])
    ref = ctrl._lookup(t) if ref is None else ref
    args = [
        np.ascontiguousarray(np.broadcast_to(a, (n, *np.shape(a)[-1:])), dtype=float)
        for a in (xs, ys, np.atleast_2d(ctrl.params), np.atleast_2d(ref))
    ]
    dus = np.ascontiguousarray(np.broadcast_to(du, (n,)), dtype=float)
    deriv, u = np.empty(args[1].shape), np.empty(n)
    sig = np.empty((n, signals[-1][2]))
    rows(float(t), *args, dus, deriv, sig, u)
    named = {name: sig[:, a:b] for name, a, b in signals}
    if ctrl.tasks is None and np.ndim(x) == 1 and (y is None or np.ndim(y) == 1):
        named = {k: v[0] for k, v in named.items()}
    return (u, named) if y is None else (u, deriv, named)
