"""Caputo time stepping, D^q y = f(t, y), 0 < q <= 1, with full or compressed memory.

The equation is solved in its Volterra form y(t) = y0 + ∫_0^t k(t - s) f(s, y(s)) ds,
k(t) = t^(q-1)/Γ(q), on the grid t_n = t0 + n h, by product integration
(:mod:`slfm_mujoco.fractional.kernels` holds the weights). Every step needs the "lag sum"

    S_n = h^q/Γ(q+2) Σ_(j<=n) a_j f_j,

the product-trapezoid integral over [t0, t_(n+1)] of the piecewise-linear interpolant of f
without the contribution of the not yet known node f_(n+1) (whose weight is h^q/Γ(q+2)).
A memory object owns the past f_j and returns S_n when f_n is pushed:

* ``"full"``: all f_j are kept, S_n is one dot product of length n (O(n) per step).
* ``"fast"``: the last ``n_exact`` intervals are summed exactly; older intervals are
  integrated against a sum of exponentials Σ_k w_k exp(-s_k t) of the kernel
  (:func:`~slfm_mujoco.fractional.kernels.soe_kernel`), each mode updated by one exact
  recurrence per step. Cost and memory per step are O(n_modes + n_exact), independent of n.

With S_n, two step rules share the memory (Diethelm, Ford, Freed 2002, §3, with the
predictor below in place of their product rectangle):

* :meth:`CaputoStepper.step`, PECE: predictor y^P = y0 + S_n + c0 f_n (product trapezoid on
  the history, product rectangle on the last interval), corrector
  y_(n+1) = y0 + S_n + c0 f(t_(n+1), y^P), c0 = h^q/Γ(q+2). For q = 1 this is Heun's method
  (explicit trapezoid) exactly. Order min(2, 1+q) when D^q y ∈ C²[0, T] (Diethelm, Ford,
  Freed 2004, Numer. Algorithms 36, 31–52); lower for solutions like E_q(-λ t^q), see
  ``tests/fractional/test_caputo.py``.
* :meth:`CaputoStepper.advance`, explicit: the caller supplies f_n and gets
  y_(n+1) = y0 + S_n + c0 f_n (the predictor alone). For q = 1 this is the two-step
  Adams–Bashforth method (AB2) started by forward Euler. The last-interval rectangle has a
  local quadrature error O(h^(1+q)) and the history O(h²), so the order is min(2, 1+q)
  for D^q y ∈ C² (checked in the tests, not taken from a paper).

At q = 1 both methods keep the history as one running sum (``_RunningMemory``): the same
rule, O(1) per step, and exactly the rounding of each state alone when many are stepped
side by side.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from slfm_mujoco.checks import check_choice, check_finite, check_positive
from slfm_mujoco.errors import Divergence, ParameterError
from slfm_mujoco.fractional import kernels, memory

Rhs = Callable[[float, np.ndarray], Any]


class _Memory:
    """A memory in the flat layout of :mod:`~slfm_mujoco.fractional.memory`, stepped there.

    Every memory shares this contract: ``push(f_left, f_right, explicit)`` stores the
    value f_n that starts the interval [t_n, t_(n+1)] and the value that ends
    [t_(n-1), t_n] (ignored for n = 0), and returns y0 + S_n for the target t_(n+1), plus
    c0 f_left when ``explicit``; ``reset()`` forgets everything. ``dims``, ``weights``,
    ``fold`` and ``state`` are the arrays a compiled loop steps in place.
    """

    n_modes = 0

    def __init__(
        self,
        kind: int,
        y0: np.ndarray,
        c0: float,
        weights: np.ndarray,
        rows: int,
        cap: int = 0,
        block: int = 0,
        n_exact: int = 0,
        fold: np.ndarray | None = None,
    ) -> None:
        self.y0, self.n_states, self.c0 = y0, y0.size, c0
        self.weights = weights
        self.fold = np.zeros((1, 1)) if fold is None else fold
        self.dims = np.array([kind, cap, block, n_exact, self.n_modes, 0], dtype=np.int64)
        self._rows = rows
        self.reset()

    def reset(self) -> None:
        self.state = np.zeros((self._rows, self.n_states))
        self.state[0] = self.y0
        self.dims[memory.COUNTER] = 0

    def push(self, f_left: np.ndarray, f_right: np.ndarray, explicit: bool) -> np.ndarray:
        out = np.empty(self.n_states)
        memory.push(self.dims, self.weights, self.fold, self.state, f_left, f_right, explicit, out)
        return out


class _FullMemory(_Memory):
    """All past values; S_n by two dot products with the exact interval weights."""

    def __init__(self, q: float, h: float, y0: np.ndarray, capacity: int) -> None:
        self.q, self.h = q, h
        cap = max(capacity, 16)
        super().__init__(
            memory.FULL, y0, h**q / math.gamma(q + 2.0), self._weights(cap), 2 * cap + 3, cap
        )

    def _weights(self, cap: int) -> np.ndarray:
        c0 = self.h**self.q / math.gamma(self.q + 2.0)
        left, right = kernels.interval_weights(self.q, cap + 1)
        out = np.zeros((3, cap + 1))
        out[0] = c0 * left[::-1]  # c0 L̃_cap .. c0 L̃_0
        out[1] = c0 * right[::-1]  # c0 R̃_cap .. c0 R̃_0
        out[2, 0] = c0  # the rectangle of the explicit step
        return out

    def push(self, f_left: np.ndarray, f_right: np.ndarray, explicit: bool) -> np.ndarray:
        cap, m = int(self.dims[memory.CAP]), int(self.dims[memory.COUNTER])
        if m > cap:  # grow: twice the capacity, the values kept
            old, new_cap = self.state, 2 * cap
            self.weights = self._weights(new_cap)
            self.state = np.zeros((2 * new_cap + 3, self.n_states))
            self.state[: cap + 2] = old[: cap + 2]
            self.state[new_cap + 2 : new_cap + 3 + cap] = old[cap + 2 :]
            self.dims[memory.CAP] = new_cap
            self._rows = 2 * new_cap + 3
        return super().push(f_left, f_right, explicit)


class _SoeMemory(_Memory):
    """Recent intervals exact, older ones through exponential modes (O(1) per step).

    ``state`` holds, by rows: y0 (row 0), the mode integrals w_k H_k (n_modes rows),
    and windows of the left and right values of the last r = n_exact .. n_exact + block
    nodes. The H_k are referred to the time t_J at which the window starts; every ``block``
    steps the oldest ``block`` intervals are folded into the modes by one matrix product and
    the windows slide. y0 + S_n is then one row of a precomputed table (indexed by r) times
    ``state``.
    """

    def __init__(
        self,
        q: float,
        h: float,
        y0: np.ndarray,
        n_exact: int,
        block: int,
        n_max: int,
        tol: float,
    ) -> None:
        self.q, self.h = q, h
        c0 = h**q / math.gamma(q + 2.0)
        ne, nb = n_exact, block
        cap = ne + nb  # window capacity
        t_max = max(n_max, ne + 1) * h
        s, w = kernels.soe_kernel(q, ne * h, t_max, tol)
        self.n_modes = nm = s.size
        z = s * h  # (nm,)
        phi_l, phi_r = kernels.soe_interval_coefficients(z)

        # fold: H <- e^(-z nb) H + G_l @ f_(J..J+nb-1) + G_r @ r_(J+1..J+nb), where interval
        # i = [t_(J+i), t_(J+i+1)] ends nb-1-i steps before t_(J+nb); the decay last
        lag = (w * h)[:, None] * np.exp(-np.outer(z, nb - 1 - np.arange(nb)))  # (nm, nb)
        fold = np.hstack(
            [phi_l[:, None] * lag, phi_r[:, None] * lag, np.exp(-z * nb)[:, None]]
        )  # (nm, 2 nb + 1)

        left, right = kernels.interval_weights(q, cap)
        r = np.arange(1, cap + 1)
        o_f, o_r = 1 + nm, 1 + nm + cap  # first rows of the two windows in the state
        table = np.zeros((cap, 1 + nm + 2 * cap))  # row r-1: nodes J .. J+r-1 in the window
        table[:, 0] = 1.0
        table[:, 1 : 1 + nm] = np.exp(-np.outer(r, z))  # modes seen from t_(J+r)
        for rr in r:
            k = np.arange(rr)  # node J + k is d = rr - k steps before the target
            table[rr - 1, o_f + k] = c0 * left[rr - 1 - k]
            # the oldest node's right value ends an interval already in the modes
            table[rr - 1, o_r + k[1:]] = c0 * right[rr - k[1:]]
        explicit = table.copy()
        explicit[r - 1, o_f + r - 1] += c0  # rectangle on the last interval
        super().__init__(
            memory.SOE, y0, c0, np.vstack([table, explicit]), 1 + nm + 2 * cap, cap, nb, ne, fold
        )


class _RunningMemory(_Memory):
    """q = 1: the product-trapezoid history is a running sum, O(1) per step.

    At q = 1 the kernel is 1 and every weight is h/2, so y0 + S_n = y0 + Σ_(j<n) h/2
    (f_j + f_(j+1)) + h/2 f_n is kept as one running sum (``state`` row 0; row 1 holds
    f_n): the numbers of ``"full"`` up to the order of the additions, for either method.
    Elementwise, so a state vector holding B samples side by side rounds each sample
    exactly as it would alone.
    """

    def __init__(self, h: float, y0: np.ndarray) -> None:
        self.h = h
        super().__init__(memory.RUNNING, y0, h / 2.0, np.array([[h / 2.0]]), 2)


METHODS = {"full": _FullMemory, "fast": _SoeMemory}
"""Memory variants by name: ``"full"`` (reference, O(n) per step), ``"fast"`` (SOE)."""


class CaputoStepper:
    """One-step-at-a-time solver of D^q y = f(t, y), y(t0) = y0, 0 < q <= 1 (Caputo).

    Two ways to step, which may be mixed: :meth:`step` evaluates ``fun`` itself (PECE),
    :meth:`advance` takes f_n from the caller (explicit; for a right-hand side that depends
    on a measurement only available at t_n). See the module docstring for the formulas and
    orders.

    Attributes:
        q: Caputo order, 0 < q <= 1.
        dt: Step h [s].
        method: ``"full"`` or ``"fast"``.
        n_states: Length of y.
        n_modes: Number of exponential modes of the compressed history (0 for ``"full"``).
        nfev: Number of calls of ``fun``.
    """

    def __init__(
        self,
        fun: Rhs | None,
        t0: float,
        y0: Any,
        q: float,
        dt: float,
        *,
        method: str = "fast",
        t_end: float | None = None,
        tol: float = 1e-12,
        n_exact: int = 32,
        block: int = 32,
    ) -> None:
        """Set up the stepper at (t0, y0).

        Args:
            fun: Right-hand side ``fun(t, y) -> (n_states,)``, or None if only
                :meth:`advance` is used.
            t0: Initial time [s].
            y0: Initial state, shape (n_states,) (a scalar counts as one state).
            q: Caputo order, 0 < q <= 1.
            dt: Step h > 0 [s].
            method: ``"full"`` (every past value kept, O(n) per step) or ``"fast"``
                (compressed history, O(1) per step).
            t_end: Last time [s] that will be reached; required for ``"fast"`` (the
                exponential sum is built for kernel arguments in [n_exact·dt, t_end - t0]),
                optional for ``"full"`` (preallocates the memory).
            tol: Max relative error of the exponential sum of the kernel, ``"fast"`` only.
            n_exact: Least number of recent intervals summed exactly by ``"fast"``, >= 1.
            block: ``"fast"`` folds this many intervals into the modes at once, >= 1 (the
                exact window holds n_exact .. n_exact + block intervals).

        Raises:
            ParameterError: A parameter outside its allowed range.
        """
        check_choice("method", method, METHODS)
        if fun is not None and not callable(fun):
            raise ParameterError(f"fun must be callable or None, got {type(fun).__name__}")
        self.q = kernels.check_order(q)
        self.dt = check_positive("dt", dt)
        self._t0 = check_finite("t0", t0)
        y0 = np.atleast_1d(np.array(y0, dtype=float))
        if y0.ndim != 1:
            raise ParameterError(f"y0 must be a 1-D array of states, got shape {y0.shape}")
        if not np.all(np.isfinite(y0)):
            raise ParameterError(f"y0 must be finite, got {np.array2string(y0, threshold=6)}")
        self._y0 = y0
        self.n_states = y0.size
        self.fun = fun
        self.method = method
        self._n_max: int | None = None
        if t_end is not None:
            t_end = check_finite("t_end", t_end)
            if t_end <= self._t0:
                raise ParameterError(f"t_end must be > t0 = {self._t0:g}, got {t_end:g}")
            self._n_max = math.ceil((t_end - self._t0) / self.dt * (1.0 - 1e-12))
        if method == "fast":
            if self._n_max is None:
                raise ParameterError("t_end is required for method 'fast' (it sizes the memory)")
            for name, v in (("n_exact", n_exact), ("block", block)):
                if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                    raise ParameterError(f"{name} must be an integer >= 1, got {v!r}")
        if self.q == 1.0:
            self._mem: Any = _RunningMemory(self.dt, y0)
        elif method == "fast":
            n_max = self._n_max
            assert n_max is not None  # checked above
            self._mem = _SoeMemory(self.q, self.dt, y0, int(n_exact), int(block), n_max, tol)
        else:
            self._mem = _FullMemory(self.q, self.dt, y0, self._n_max or 1024)
        self.n_modes = self._mem.n_modes
        self._c0 = self._mem.c0
        self.reset()

    def reset(self) -> None:
        """Return to (t0, y0) and forget the history."""
        self._mem.reset()
        self._n = 0
        self._y = self._y0.copy()
        self._f_pred: np.ndarray | None = None
        self.nfev = 0

    @property
    def t(self) -> float:
        """Current time t_n [s]."""
        return self._t0 + self._n * self.dt

    @property
    def y(self) -> np.ndarray:
        """Current state y_n, shape (n_states,) (a copy)."""
        return self._y.copy()

    @property
    def n_steps(self) -> int:
        """Number of steps taken since construction or :meth:`reset`."""
        return self._n

    def engine_arrays(self) -> tuple[np.ndarray, _Memory, float]:
        """(y, memory, c0): the live state and the memory a compiled loop steps in place."""
        return self._y, self._mem, self._c0

    @property
    def memory(self) -> _Memory:
        """The memory, whose ``dims``, ``weights``, ``fold``, ``state`` a compiled loop steps."""
        return self._mem

    def count(self, steps: int) -> None:
        """Count ``steps`` steps a compiled loop made on :meth:`engine_arrays` (y is current)."""
        self._n += steps
        self._f_pred = None

    def step(self) -> np.ndarray:
        """Take one PECE step with the ``fun`` given at construction.

        Returns:
            y_(n+1), shape (n_states,) (a copy); :attr:`t` and :attr:`y` move on by one step.
        """
        if self.fun is None:
            raise ParameterError("fun is None: construct with fun to use step(), or use advance()")
        self._check_horizon()
        f_n = self._eval(self._t0 + self._n * self.dt, self._y.copy())
        f_end = f_n if self._f_pred is None else self._f_pred
        base = self._mem.push(f_n, f_end, False)  # y0 + S_n
        y_pred = base + self._c0 * f_n
        f_pred = self._eval(self._t0 + (self._n + 1) * self.dt, y_pred)
        self._y = base + self._c0 * f_pred
        self._f_pred = f_pred
        self._n += 1
        return self._y.copy()

    def advance(self, f_n: Any) -> np.ndarray:
        """Take one explicit step with the caller's derivative value f_n = f(t_n, y_n).

        Args:
            f_n: D^q y at the current time t_n, shape (n_states,).

        Returns:
            y_(n+1), shape (n_states,) (a copy); :attr:`t` and :attr:`y` move on by one step.
        """
        f = np.asarray(f_n, dtype=float)
        if f.shape != self._y0.shape:
            raise ParameterError(f"f_n must have shape {self._y0.shape}, got {f.shape}")
        if not math.isfinite(f.sum()):
            raise Divergence(f"non-finite derivative f_n at t = {self.t:g}")
        self._check_horizon()
        y = self._mem.push(f, f, True)
        self._y = y
        self._f_pred = None
        self._n += 1
        return y.copy()

    def _check_horizon(self) -> None:
        if self._n_max is not None and self._n >= self._n_max and self.method == "fast":
            t_end = self._t0 + self._n_max * self.dt
            raise ParameterError(
                f"t_end = {t_end:g} reached: method 'fast' is built up to t_end; "
                "construct the stepper with a larger t_end"
            )

    def _eval(self, t: float, y: np.ndarray) -> np.ndarray:
        if self.fun is None:
            raise ParameterError("step() needs a right-hand side fun; without one use advance()")
        f = np.asarray(self.fun(t, y), dtype=float)
        self.nfev += 1
        if f.shape != self._y0.shape:
            raise ParameterError(f"fun must return shape {self._y0.shape}, got {f.shape}")
        if not math.isfinite(f.sum()):  # one reduction; nan/inf anywhere propagates
            raise Divergence(f"fun returned a non-finite value at t = {t:g}")
        return f


class MixedStepper:
    """Explicit stepper for a state vector whose components have different Caputo orders.

    D^{α_k} y_k = f_k, k = 1..n. With explicit steps (:meth:`advance`), f_n is given, so the
    components only meet through f: the states of one order are stepped by one
    :class:`CaputoStepper` of that order, and a vector of equal orders is exactly one
    :class:`CaputoStepper`.

    Attributes:
        orders: α_k, shape (n_states,), each in (0, 1].
        groups: ``(indices, stepper)`` per distinct order, in order of first appearance.
    """

    def __init__(self, t0: float, y0: Any, orders: Any, dt: float, **options: Any) -> None:
        """Set up one :class:`CaputoStepper` per distinct order; ``options`` go to each."""
        y0 = np.atleast_1d(np.array(y0, dtype=float))
        self.orders = np.broadcast_to(np.asarray(orders, dtype=float), y0.shape).copy()
        self.groups: list[tuple[np.ndarray, CaputoStepper]] = []
        for q in dict.fromkeys(self.orders.tolist()):
            idx = np.flatnonzero(self.orders == q)
            self.groups.append((idx, CaputoStepper(None, t0, y0[idx], q, dt, **options)))
        self._y = y0.copy()
        self._c0 = np.empty(y0.shape)
        for idx, stepper in self.groups:
            self._c0[idx] = stepper._c0

    @property
    def y(self) -> np.ndarray:
        """Current state, shape (n_states,) (a copy)."""
        return self._y.copy()

    @property
    def c0(self) -> np.ndarray:
        """Weight h^α/Γ(α+2) of the newest node f_(n+1) for each state, shape (n_states,)."""
        return self._c0.copy()

    def advance(
        self, f_n: Any, solve: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
    ) -> np.ndarray:
        """One step of every group with f_n (n_states,); returns y_(n+1) (a copy).

        Explicit without ``solve``. With it, linearly implicit: the unknown node value
        f_(n+1) of the last interval is f_n + J (y_(n+1) − y_n) for the Jacobian J of a
        part of f that the caller knows (a linear filter, say), so y_(n+1) − y_n solves
        (I − diag(c0) J) Δ = Δ_explicit; ``solve(Δ_explicit, c0)`` returns that Δ. For
        D^α y = −λ y this is the implicit product trapezoid, stable for every λ h^α > 0.
        """
        f = np.asarray(f_n, dtype=float)
        if f.shape != self._y.shape:
            raise ParameterError(f"f_n must have shape {self._y.shape}, got {f.shape}")
        y_n = self._y.copy()
        for idx, stepper in self.groups:
            self._y[idx] = stepper.advance(f[idx])
        if solve is not None:
            self._y = y_n + solve(self._y - y_n, self._c0)
            for idx, stepper in self.groups:
                stepper._y = self._y[idx].copy()
        return self._y.copy()


@dataclasses.dataclass(frozen=True)
class CaputoResult:
    """Solution of :func:`caputo_solve` on the grid t_j = t0 + j dt."""

    t: np.ndarray
    """Times [s], shape (n_times,)."""
    y: np.ndarray
    """States, shape (n_states, n_times), index order (state, time) as in scipy."""
    q: float
    """Caputo order."""
    dt: float
    """Step used [s] (t_span divided into an integer number of steps)."""
    method: str
    """``"full"`` or ``"fast"``."""
    nfev: int
    """Number of right-hand-side evaluations."""
    n_modes: int
    """Exponential modes of the compressed history (0 for ``"full"``)."""


def caputo_solve(
    fun: Rhs,
    t_span: tuple[float, float],
    y0: Any,
    q: float,
    dt: float,
    method: str = "fast",
    **options: Any,
) -> CaputoResult:
    """Solve D^q y = fun(t, y), y(t_span[0]) = y0, with fixed steps (PECE).

    Args:
        fun: Right-hand side ``fun(t, y) -> (n_states,)``.
        t_span: ``(t0, t1)`` [s], t1 > t0.
        y0: Initial state, shape (n_states,).
        q: Caputo order, 0 < q <= 1.
        dt: Largest step [s]; the step used is (t1 - t0)/N with N = ceil((t1 - t0)/dt).
        method: ``"full"`` or ``"fast"`` (see :class:`CaputoStepper`).
        **options: ``tol``, ``n_exact`` and ``block``, passed to :class:`CaputoStepper`.

    Returns:
        A :class:`CaputoResult` with ``t`` (N+1,) and ``y`` (n_states, N+1).
    """
    try:
        t0, t1 = (float(v) for v in t_span)
    except (TypeError, ValueError):
        raise ParameterError(f"t_span must be a pair (t0, t1), got {t_span!r}") from None
    t0 = check_finite("t_span[0]", t0)
    t1 = check_finite("t_span[1]", t1)
    if t1 <= t0:
        raise ParameterError(f"t_span[1] must be > t_span[0] = {t0:g}, got {t1:g}")
    dt = check_positive("dt", dt)
    unknown = set(options) - {"tol", "n_exact", "block"}
    if unknown:
        raise ParameterError(f"unknown option(s) {sorted(unknown)}; allowed: tol, n_exact, block")
    n = max(1, math.ceil((t1 - t0) / dt * (1.0 - 1e-12)))
    h = (t1 - t0) / n
    stepper = CaputoStepper(fun, t0, y0, q, h, method=method, t_end=t1, **options)
    y = np.empty((stepper.n_states, n + 1))
    y[:, 0] = stepper.y
    for j in range(1, n + 1):
        y[:, j] = stepper.step()
    t = t0 + h * np.arange(n + 1)
    return CaputoResult(t, y, stepper.q, h, method, stepper.nfev, stepper.n_modes)
