"""Controllers whose arithmetic is one compiled kernel over rows of samples.

A :class:`KernelController` (the proposed design, DSC, SMC, LQR, the RL policy) holds its
parameters as one row ``params`` (stacked (B, k) by :meth:`Controller.stack`), its
fractional states in ``stepper`` (None without any), and its reference signals tabulated on
the control grid (:meth:`KernelController._tabulate`); :func:`kernel_rows` runs its
``update_rows`` kernel from Python, and the compiled engine (:mod:`slfm_mujoco.sim.engine`)
reads the same ``params`` and table.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, ClassVar, NamedTuple

import numpy as np

from slfm_mujoco.control.base import Controller, Task
from slfm_mujoco.errors import SlfmError
from slfm_mujoco.jit import njit

if TYPE_CHECKING:
    from slfm_mujoco.fractional.caputo import CaputoStepper, MixedStepper

PROPOSED, DSC, SMC, LQR, STATE_FEEDBACK, PROPOSED_Y, DSC_Y, SMC_Y, RL = range(9)
"""Kernel codes (``KernelController.kernel_code``): the compiled loop's branch for each
(``lqr_y`` runs the tip LQR's kernel with its own K; ``RL`` the trained policy's MLP)."""


class CtrlArrays(NamedTuple):
    """A reset controller as the compiled loop runs it: its kernel, parameters and memories.

    The arrays are the controller's own (its states y are stepped in place).
    """

    code: int
    """The kernel, one of :data:`PROPOSED` … :data:`SMC_Y`."""
    implicit: bool
    """The linearly implicit filter step of the proposed design."""
    params: np.ndarray
    """(k,) the kernel's parameters."""
    table: np.ndarray
    """(rows, n + 2) the reference rows on the control grid."""
    y: np.ndarray
    """(n_states,) the fractional states."""
    dims: np.ndarray
    weights: np.ndarray
    fold: np.ndarray
    state: np.ndarray
    """Each order group's memory (:mod:`slfm_mujoco.fractional.memory`), stacked, padded."""
    idx: np.ndarray
    """(groups, width) int64: the states of each group."""
    sizes: np.ndarray
    """(groups,) int64: how many states each group has."""
    c0: np.ndarray
    """(n_states,) the weight of the newest node of each state (implicit step)."""


@njit
def nan_guard(u, deriv) -> None:
    """A row b whose derivative deriv[b] (B, n) is not finite gets u[b] = NaN, deriv[b] = 0.

    The loop's monitor then stops that sample, and the others of its batch go on.
    """
    for b in range(deriv.shape[0]):
        finite = True
        for i in range(deriv.shape[1]):
            finite = finite and np.isfinite(deriv[b, i])
        if not finite:
            deriv[b, :] = 0.0
            u[b] = np.nan


def _pad(arrays: list[np.ndarray], dtype=float) -> np.ndarray:
    """The 2-D arrays stacked on a new first axis, zero-padded to one shape."""
    shape = tuple(max(a.shape[i] for a in arrays) for i in range(2))
    out = np.zeros((len(arrays), *shape), dtype=dtype)
    for g, a in enumerate(arrays):
        out[g, : a.shape[0], : a.shape[1]] = a
    return out


class KernelController(Controller):
    """A controller of ``params``, a stepper and a reference table (module docstring)."""

    params: np.ndarray
    """The kernel's parameters, (k,), or (B, k) when stacked."""
    stepper: CaputoStepper | MixedStepper | None = None
    """The controller's own (fractional) states, all samples side by side; None without."""
    kernel_code: ClassVar[int]
    """The compiled loop's kernel of this class (:data:`PROPOSED` …), declared by the class
    that writes the kernel: a subclass that changes the arithmetic does not inherit it."""
    kernel_signals: ClassVar[tuple[tuple[str, int, int], ...]]
    """(name, first, end) of the signals in the kernel's signal vector."""

    @classmethod
    def compiled(cls) -> bool:
        """True when the compiled loop runs this class (it declares ``kernel_code`` itself)."""
        return "kernel_code" in vars(cls)

    def engine_arrays(self) -> CtrlArrays:
        """The reset, unstacked controller as the compiled loop runs it (live states)."""
        from slfm_mujoco.fractional.caputo import MixedStepper

        stepper = self.stepper
        if stepper is None:
            y, dims = np.zeros(0), np.zeros((0, 6), dtype=np.int64)
            weights = fold = state = np.zeros((0, 1, 1))
            idx, sizes, c0 = np.zeros((0, 1), np.int64), np.zeros(0, np.int64), np.zeros(0)
        else:
            y = stepper.y
            groups = (
                [(i, s.memory) for i, s in stepper.groups]
                if isinstance(stepper, MixedStepper)
                else [(np.arange(stepper.n_states), stepper.memory)]
            )
            dims = np.stack([m.dims.copy() for _, m in groups])
            weights = _pad([m.weights for _, m in groups])
            fold = _pad([m.fold for _, m in groups])
            state = _pad([m.state for _, m in groups])
            idx = _pad([i[None, :] for i, _ in groups], dtype=np.int64)[:, 0]
            sizes = np.array([i.size for i, _ in groups], dtype=np.int64)
            c0 = stepper.c0 if isinstance(stepper, MixedStepper) else np.zeros(y.size)
        code = type(self).kernel_code
        return CtrlArrays(
            code=code,
            implicit=code in (PROPOSED, PROPOSED_Y) and self.gains.filter_step == "implicit",
            params=np.ascontiguousarray(self.params),
            table=np.ascontiguousarray(self._table),
            y=y,
            dims=dims,
            weights=weights,
            fold=fold,
            state=state,
            idx=idx,
            sizes=sizes,
            c0=c0,
        )

    def _advance(
        self, u: np.ndarray, deriv: np.ndarray, solve: Callable | None = None
    ) -> np.ndarray | float:
        """Advance ``self.stepper`` by ``deriv`` (..., n); return u, (B,) or a float.

        ``solve``: the linearly implicit correction of ``MixedStepper.advance``, if any.
        The non-finite samples: :func:`nan_guard` (the compiled loop's own).
        """
        deriv = np.array(deriv, dtype=float)  # copies: the guard writes
        us = np.array(u, dtype=float).reshape(-1)
        nan_guard(us, deriv.reshape(-1, deriv.shape[-1]))
        u = us.reshape(np.shape(u))
        from slfm_mujoco.fractional.caputo import MixedStepper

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
