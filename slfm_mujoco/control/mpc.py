"""Linear model predictive control (MPC) with the paper's time-varying state bounds.

The controller a control engineer reaches for first when states and input are bounded
(issue 35). Each control period it solves, with OSQP (Stellato et al., Math. Prog. Comp.
12, 2020), the quadratic program

    min  Σ_{j=1}^{N-1} ‖w_j − w_ref,j‖²_Q + ‖w_N − w_ref,N‖²_P + Σ_{j=0}^{N-1} R (u_j − u_ff,j)²
         + ρ Σ_i σ_i
    s.t. w_{j+1} = A_d w_j + B_d u_j,   w_0 = (x̂(t_k), u_{k−1}),
         |u_j| ≤ u_max,
         |x_i,j| ≤ k_ci(t_k + j T) + m_i σ_i,   σ_i ≥ 0,

and applies u_0 (receding horizon). Notation:

=================  =====================  ==========================================
symbol             name                   meaning [unit]
=================  =====================  ==========================================
N                  ``horizon``            prediction horizon [control periods]
T                  ``task.control_period``  the control period [s]
A_d, B_d           :func:`delayed_model`  the rig's torque plant held over T, with the
                                          delay's held inputs u_{k−1} … u_{k−m} as states
Q                  ``state_weights``      diag on x − x_ref [1/rad², s²/rad², ...]
R                  ``torque_weight``      on u − u_ff [1/(N·m)²]
P                  ``terminal``           DARE of (A_d, B_d, Q, R): the unconstrained
                                          infinite-horizon cost-to-go
ρ                  ``slack_weight``       exact (L1) penalty of the softened bounds
m_i                ``constraints.mean``   the bound's mean: σ is dimensionless
x_ref, u_ff        :func:`flat_reference`  the flat reference trajectory of y_d (the
                                          ``lqr`` baseline's)
=================  =====================  ==========================================

**Model.** The ``slfm linearize`` model of the rig (``rig_state_matrices`` with the torque
input): eq. 8 with the link damping B_l = 2 ζ_l √(K_s J_l) of ``[rig]``. The controller
asks for a torque; a ``dc_motor`` rig turns it into a voltage with the back-EMF cancelled
(the compiled loop's actuator input, ``sim/engine.py: _input``), so the torque plant is
the one the loop sees. A delay of d samples of the rig's sample period T_s, τ = d T_s,
is m = ⌈τ/T⌉ control periods long; with τ' = τ − (m − 1) T in (0, T], the command u_{k−m}
acts for the first τ' of period k and u_{k−m+1} for the rest (``sim/engine.py: period``),
so x_{k+1} = Φ x_k + Γ_0 u_{k−m+1} + Γ_1 u_{k−m}, Γ_0 = ∫_0^{T−τ'} e^{As} ds B,
Γ_1 = e^{A(T−τ')} ∫_0^τ' e^{As} ds B; the held inputs u_{k−1} … u_{k−m} are states 5 … 4 + m
(for τ = 0 there is none, for τ ≤ T one, the fifth). The state x̂ is the rig's: its
observer's estimate on a rig with sensors.

**Cost.** The tracking error of the tip angle, x1 − y_d, carries the largest weight; the
others (rate, deflection, deflection rate) are those of the flat reference x_ref =
(y_d, ẏ_d, −ÿ_d/g2, −y⃛_d/g2), the input's about u_ff, as in the ``lqr`` baseline
(Bryson's rule, the same defaults), so that without active bounds the first move is the
LQR of the delayed model (a test checks it). The terminal weight P makes the short
horizon's cost the infinite one's where no bound is active.

**Bounds.** The input bound is hard: ±τ_max for a ``torque`` actuator, for a ``dc_motor``
the torque C1 V_max − C2 |θ̇̂| its voltage limit leaves at the present hub rate, none for the
ideal actuator. The state bounds are the paper's k_ci(t) (eq. 10) at the horizon's times,
known in advance, so they enter OSQP's bound vectors directly. They are soft: the first
predicted state is fixed by the delay and may be beyond a bound (a hard bound would then be
infeasible); σ_i ≥ 0 relaxes bound i over the whole horizon by m_i σ_i at the cost ρ σ_i
(one slack per state, the largest violation on the horizon: four variables, not 4 N), an
exact penalty (Kerrigan and Maciejowski, "Soft constraints and exact penalty functions in model
predictive control", 2000): for ρ above the multipliers of the hard problem the solution is
the hard one whenever that is feasible. How often softening was active (some σ > 1e-6
on the horizon) is in :meth:`MpcController.report`.

**Solver.** The QP's sparsity (P, A) is set up once; each period only q (the reference),
l and u (x̂, the bounds, the input limit) are updated, and OSQP starts from the last
solution (warm start). Its iterations are capped (``max_iter``) rather than timed
(OSQP's ``time_limit``), and its step-size adaptation runs on a fixed interval: a run is
then deterministic, the same on a loaded machine as on an idle one. What depends on k
alone (q, the bound rows) is tabulated :data:`CHUNK` updates at a time from the run's
control grid, by the same BLAS calls per update as a single evaluation (numpy's matmul of
a stack calls gemm or gemv per matrix; one gemm in place of the gemvs would change the last
bits); an update writes only −A_d w_0 and ±u_max into its rows and hands the three vectors
to OSQP's compiled solver (:func:`core_solver`) without the interface's copies: OSQP sees
the very inputs it saw through its interface, and a run is the same bit for bit (a test
pins both). The wall and CPU time of each update (the vectors, including every
:data:`CHUNK`-th update's tabulation, OSQP's update and solve, the move's clip) is
measured; :meth:`MpcController.report` gives its median, 99th percentile and worst against
the control period. About 0.13 ms per update on ``table1-rig`` (N = 10) on the 2-core
development machine, of which OSQP's solve is most; DESIGN.md §10 has the figures.
"""

from __future__ import annotations

import dataclasses
import math
import time
from types import SimpleNamespace
from typing import Any, ClassVar

import numpy as np
from numpy.lib.stride_tricks import as_strided

from slfm_mujoco.checks import check_count, check_positive
from slfm_mujoco.control.base import Controller, positive_vector
from slfm_mujoco.control.search import SearchDim
from slfm_mujoco.errors import ParameterError, SlfmError
from slfm_mujoco.plant.params import PlantParams
from slfm_mujoco.plant.reduced import rig_state_matrices, van_loan
from slfm_mujoco.plant.rig import RigParams

MAX_HORIZON = 200
"""Longest horizon [control periods]: beyond it the QP no longer fits a 1 kHz period."""
SOLVED = ("OSQP_SOLVED", "OSQP_SOLVED_INACCURATE")
"""OSQP statuses (``osqp.SolverStatus`` names) that count as solved; any other (the
iteration cap) is counted apart. Names, so that OSQP and scipy.sparse (a second to import
on a loaded machine) load with the first MPC, not with the controller registry."""
WARMUP_ITER = 10_000
"""Iteration cap of the untimed first solve at reset."""
CHUNK = 32
"""Updates whose QP vectors :class:`MpcQp` tabulates at once."""
SOFT_ACTIVE = 1e-6
"""A slack σ above this counts as softening active (dimensionless, of the bound's mean)."""


@dataclasses.dataclass(frozen=True)
class MpcGains:
    """Horizon, weights and solver settings of the MPC (module docstring)."""

    horizon: int = 10
    """N, the prediction horizon [control periods], an integer in [1, MAX_HORIZON]."""
    state_weights: tuple[float, float, float, float] = (2500.0, 1.0, 494.0, 0.04)
    """diag Q on (x1 − y_d, x2 − ẏ_d, x3 − x3_ref, x4 − x4_ref) [1/rad², s²/rad², ...]."""
    torque_weight: float = 0.04
    """R on u − u_ff [1/(N·m)²]."""
    slack_weight: float = 1e5
    """ρ, the exact penalty per unit of slack σ (a fraction of the bound's mean)."""
    tolerance: float = 1e-4
    """OSQP's eps_abs and eps_rel."""
    max_iter: int = 50
    """Most OSQP iterations per period (the real-time cap; the first solve, at reset and
    untimed, runs to convergence)."""
    polishing: bool = False
    """OSQP's polishing (an active-set refinement of the ADMM solution): off in the loop,
    where it costs time; on for an exact QP solution (the tests)."""

    def __post_init__(self) -> None:
        check_count("mpc.horizon", self.horizon, 1, MAX_HORIZON)
        object.__setattr__(
            self, "state_weights", positive_vector("mpc.state_weights", self.state_weights, 4)
        )
        for name in ("torque_weight", "slack_weight", "tolerance"):
            object.__setattr__(self, name, check_positive(f"mpc.{name}", getattr(self, name)))
        check_count("mpc.max_iter", self.max_iter, 1, 100_000)


def delayed_model(
    plant: PlantParams, rig: RigParams, period: float, delay_time: float
) -> tuple[np.ndarray, np.ndarray]:
    """(A_d (n, n), B_d (n,)) of the torque plant held over ``period`` with the delay.

    The state is w = (x, u_{k−1}, …, u_{k−m}), n = 4 + m, m = ⌈τ/T⌉ held inputs for a delay
    τ = ``delay_time`` ≥ 0 [s] (module docstring): 4 for τ = 0, 5 for τ in (0, T].
    """
    if not (math.isfinite(delay_time) and delay_time >= 0.0):
        raise ParameterError(f"the rig's delay must be a time ≥ 0 s, got {delay_time!r}")
    a, b = rig_state_matrices(plant, dataclasses.replace(rig, actuator="ideal"))
    if delay_time <= 1e-12 * period:
        phi, integral = van_loan(a, period)
        return phi, integral @ b
    held = max(1, math.ceil(delay_time / period * (1 - 1e-12)))
    tau = delay_time - (held - 1) * period  # the part of the delay within a period, (0, T]
    lead = period - tau
    phi_lead, int_lead = (
        van_loan(a, lead) if lead > 1e-12 * period else (np.eye(4), np.zeros((4, 4)))
    )
    phi_tau, int_tau = van_loan(a, tau)
    gamma0, gamma1 = int_lead @ b, phi_lead @ int_tau @ b
    n = 4 + held
    ad, bd = np.zeros((n, n)), np.zeros(n)
    ad[:4, :4], ad[:4, n - 1] = phi_lead @ phi_tau, gamma1  # Γ_1 u_{k−m}
    if held == 1:
        bd[:4] = gamma0  # Γ_0 u_k
    else:
        ad[:4, n - 2] = gamma0  # Γ_0 u_{k−m+1}
    bd[4] = 1.0  # u_k is held next
    for i in range(5, n):
        ad[i, i - 1] = 1.0  # u_{k−j} held one period longer
    return ad, bd


def flat_reference(plant: PlantParams, derivs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x_ref (4, n), u_ff (n,) [N·m]) of the tip reference from y_d..y_d⁗ (5, n).

    The flatness of y = x1 in eq. 8 (the ``lqr`` baseline's, g2 = K_s/J_l):
    x_ref = (y_d, ẏ_d, −ÿ_d/g2, −y⃛_d/g2), u_ff = (f4(x_ref) + y⁗_d/g2)/ω3.
    """
    g2 = plant.link_gain
    x_ref = np.stack([derivs[0], derivs[1], -derivs[2] / g2, -derivs[3] / g2])
    return x_ref, (plant.f4(x_ref) + derivs[4] / g2) / plant.omega3


@dataclasses.dataclass(frozen=True)
class QpLayout:
    """Where each block sits in OSQP's variable z and constraint rows (horizon N, n states).

    z = (w_1 .. w_N (N n), u_0 .. u_{N−1} (N), σ (4)); rows: the dynamics (N n), then the
    input bounds (N), the lower and upper state bounds (4 N each), σ ≥ 0 (4).
    """

    horizon: int
    states: int

    @property
    def w(self) -> slice:
        """The predicted states."""
        return slice(0, self.horizon * self.states)

    @property
    def u(self) -> slice:
        """The inputs."""
        start = self.w.stop
        return slice(start, start + self.horizon)

    @property
    def slack(self) -> slice:
        """The slacks σ."""
        start = self.u.stop
        return slice(start, start + 4)

    @property
    def size(self) -> int:
        """Number of variables."""
        return self.slack.stop

    @property
    def rows(self) -> dict[str, slice]:
        """Constraint rows by block: ``dynamics``, ``input``, ``lower``, ``upper``, ``slack``."""
        n, nw = self.horizon, self.horizon * self.states
        sizes = {"dynamics": nw, "input": n, "lower": 4 * n, "upper": 4 * n, "slack": 4}
        out, start = {}, 0
        for name, size in sizes.items():
            out[name] = slice(start, start + size)
            start += size
        return out


class MpcQp:
    """The MPC's QP: matrices built once, vectors per period (module docstring, "Solver").

    ``ad`` (n, n), ``bd`` (n,), ``q_diag`` (4,), ``r``, ``terminal`` (n, n), ``rho`` and
    ``scale`` (4,) (the bounds' means m_i) define it; ``infinity`` is the solver's (OSQP's
    ``OSQP_INFTY``: a bound beyond it is none). :meth:`tabulate` takes the references and
    bounds on the run's control grid; :meth:`vectors` then gives (q, l, u) of update k.
    """

    def __init__(
        self,
        ad,
        bd,
        q_diag,
        r: float,
        terminal,
        rho: float,
        scale,
        horizon: int,
        infinity: float = np.inf,
    ):
        from scipy import sparse

        n = ad.shape[0]
        self.layout = QpLayout(horizon, n)
        self.ad, self.bd = ad, bd
        stage = np.zeros((n, n))
        stage[:4, :4] = np.diag(q_diag)
        # ½ zᵀ P z: 2 × each weight
        blocks = [2 * stage] * (horizon - 1) + [2 * terminal]
        self.P = sparse.block_diag(
            [*blocks, 2 * r * sparse.eye(horizon), sparse.csc_matrix((4, 4))],
            format="csc",
        )
        self.weights = (stage, terminal, r)
        self.rho = rho
        self.infinity = float(infinity)
        eye_n = sparse.eye(horizon)
        dyn_w = sparse.kron(eye_n, -sparse.eye(n)) + sparse.kron(sparse.eye(horizon, k=-1), ad)
        dyn_u = sparse.kron(eye_n, bd[:, None])
        pick = sparse.kron(eye_n, sparse.eye(4, n))  # x of each w_j, (4N, nN)
        m = sparse.kron(np.ones((horizon, 1)), sparse.diags(np.asarray(scale, dtype=float)))
        zero = sparse.csc_matrix
        self.A = sparse.bmat(
            [
                [dyn_w, dyn_u, zero((n * horizon, 4))],
                [zero((horizon, n * horizon)), eye_n, zero((horizon, 4))],
                [pick, None, m],
                [pick, None, -m],
                [None, None, sparse.eye(4)],
            ],
            format="csc",
        )
        # The vectors of CHUNK updates, (CHUNK, size) and (CHUNK, rows): the entries that
        # depend on k alone filled by _fill, those of w_0 and u_max by each update.
        rows, size, m = self.layout.rows, self.layout.size, self.A.shape[0]
        self._rows = self.layout.u, rows["input"], rows["lower"], rows["upper"]
        self._q = np.zeros((CHUNK, size))
        self._q[:, self.layout.slack] = rho
        self._l, self._u = np.zeros((CHUNK, m)), np.zeros((CHUNK, m))
        self._u[:, rows["lower"]] = self._u[:, rows["slack"]] = self.infinity
        self._l[:, rows["upper"]] = -self.infinity
        item = self._q.itemsize
        # q's w_j rows of each update, (CHUNK, N, n), a view
        self._qw = as_strided(self._q, (CHUNK, horizon, n), (size * item, n * item, item))
        self._neg_ad, self._neg_terminal = -ad, -2 * terminal
        self._chunk = (0, 0)
        """(first update, count) of the updates the buffers hold."""

    def tabulate(self, x_ref: np.ndarray, u_ff: np.ndarray, kc: np.ndarray) -> None:
        """Take x_ref (4, G), u_ff (G,) and k_c (4, G) on the control grid t_i = i T.

        Update k's horizon reaches t_{k+N}: updates k = 0 … G − N − 1 can be asked for
        (:meth:`vectors`). Stored in the layout each update slices: w_ref,i =
        (x_ref(t_i), u_ff(t_{i−1}), …, u_ff(t_{i−m})) by rows (the held inputs at t_i are
        u_{i−1} … u_{i−m}, 0 before the grid's start; without a delay, x_ref alone), k_c
        by rows.
        """
        n_h, n = self.layout.horizon, self.layout.states
        w_ref = np.zeros((x_ref.shape[1], n))
        w_ref[:, :4] = x_ref.T
        for i in range(min(n - 4, u_ff.size - 1)):  # held input i at t_g is u_{g−1−i}
            w_ref[i + 1 :, 4 + i] = u_ff[: u_ff.size - i - 1]  # (0 before the grid's start)
        updates = w_ref.shape[0] - n_h  # those whose horizon is on the grid
        row, item = w_ref.strides[0], w_ref.itemsize
        self._w_ref = w_ref
        """w_ref,i (G, n)."""
        self._windows = as_strided(
            -2 * w_ref[1:], (updates, n_h, n), (row, row, item), writeable=False
        )
        """−2 w_ref of update k's horizon, (updates, N, n), windows of one table."""
        self._last = w_ref[n_h : n_h + updates, :, None]
        """w_ref,N of update k, (updates, n, 1)."""
        q_u = -2 * self.weights[2] * u_ff
        self._q_u = as_strided(q_u, (updates, n_h), (item, item), writeable=False)
        """q's input rows −2 R u_ff of update k, (updates, N)."""
        kc_rows = np.ascontiguousarray(kc.T).ravel()  # i-major: step j's bounds adjacent
        self._bound = as_strided(kc_rows[4:], (updates, 4 * n_h), (4 * item, item), writeable=False)
        """The bound rows k_c(t_{k+j}) of update k, (updates, 4 N)."""
        self._chunk = (0, 0)

    def _fill(self, k: int) -> None:
        """Put the entries of k alone of the updates from k on (CHUNK, or to the grid's end).

        Per update k, the very operations of a single one (the same BLAS calls: numpy's
        matmul of a stack calls them per matrix): q's w_j rows (−2 w_ref) Q, the last
        −2 P w_ref,N; its input rows −2 R u_ff; the bounds ∓k_c; clipped at ±infinity.
        """
        count = min(CHUNK, self._windows.shape[0] - k)
        if count <= 0 or k < 0:
            raise IndexError(f"update {k} is outside the tabulated grid")
        u_rows, _, lower, upper = self._rows
        end = k + count
        np.matmul(self._windows[k:end], self.weights[0], out=self._qw[:count])
        np.matmul(self._neg_terminal, self._last[k:end], out=self._qw[:count, -1, :, None])
        self._q[:count, u_rows] = self._q_u[k:end]
        np.negative(self._bound[k:end], out=self._l[:count, lower])
        self._u[:count, upper] = self._bound[k:end]
        np.maximum(self._l, -self.infinity, out=self._l)
        np.minimum(self._u, self.infinity, out=self._u)
        self._chunk = (k, count)

    def vectors(
        self, k: int, w0: np.ndarray, u_max: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, l, u) of OSQP at update k for w_0 (n,) and u_max [N·m] (after :meth:`tabulate`).

        Step j = 1..N of the horizon is time t_{k+j}, its input u_{j−1} that of t_{k+j−1}.
        The arrays are views of this QP's buffers, valid until the next call. A bound
        beyond ±``infinity`` is clipped to it, as OSQP's interface does (so that the solver
        may be given the vectors as they are).
        """
        i = k - self._chunk[0]
        if not 0 <= i < self._chunk[1]:
            self._fill(k)
            i = 0
        q, lo, hi = self._q[i], self._l[i], self._u[i]
        n, inp = self.layout.states, self._rows[1]
        first = lo[:n]
        np.matmul(self._neg_ad, w0, out=first)  # −w_1 + B_d u_0 = −A_d w_0
        hi[:n] = first
        lo[inp], hi[inp] = -u_max, u_max
        np.maximum(lo, -self.infinity, out=lo)
        np.minimum(hi, self.infinity, out=hi)
        return q, lo, hi


def core_solver(solver: Any) -> Any:
    """The compiled solver under an ``osqp.OSQP`` that is set up, or None.

    osqp 1.x (1.1.3 here) keeps it as ``OSQP._solver`` (the extension's ``OSQPSolver``):
    per update :class:`MpcController` gives it the vectors (``update_data_vec``) and solves
    (``solve``, then ``info`` and ``solution``) with it directly, skipping the interface's
    clip and copies of l and u (:meth:`MpcQp.vectors` clips them as it does) and its copy
    of the whole ``info``: the solver's inputs are the same. It is not a documented part
    of OSQP; where it is missing (another osqp), the documented interface is used.
    """
    core = getattr(solver, "_solver", None)
    needed = ("update_data_vec", "solve", "info", "solution")
    return core if all(hasattr(core, name) for name in needed) else None


class MpcController(Controller):
    """Linear MPC of the rig's model with the bounds k_ci(t) (module docstring)."""

    name = "mpc"
    gains_type: ClassVar[type] = MpcGains
    search_space: ClassVar[tuple[SearchDim, ...]] = (
        SearchDim("horizon", 5, 60, integer=True),
        SearchDim("state_weights[1]", 25.0, 2.5e5, log=True),
        SearchDim("state_weights[3]", 5.0, 5e4, log=True),
        SearchDim("torque_weight", 4e-4, 4.0, log=True),
    )
    """The horizon, and two decades around Bryson's weights as for ``lqr``."""

    def __init__(self, task, table=None, **options) -> None:
        super().__init__(task, table, **options)
        g, rig, period = self.gains, task.rig, task.control_period
        delay = rig.delay * (1.0 / rig.sample_rate if rig.sample_rate else period)
        self.ad, self.bd = delayed_model(task.plant, rig, period, delay)
        q_aug = np.zeros_like(self.ad)
        q_aug[:4, :4] = np.diag(g.state_weights)
        from scipy.linalg import solve_discrete_are

        try:
            terminal = solve_discrete_are(
                self.ad, self.bd[:, None], q_aug, np.array([[g.torque_weight]])
            )
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise SlfmError(f"mpc: no terminal cost for these weights ({exc})") from None
        self.terminal = terminal
        """P (n, n), the terminal weight."""
        import osqp

        self._solver = osqp.OSQP()
        self.qp = MpcQp(
            self.ad,
            self.bd,
            g.state_weights,
            g.torque_weight,
            terminal,
            g.slack_weight,
            task.constraints.mean,
            g.horizon,
            self._solver.constant("OSQP_INFTY"),
        )
        self._solved = frozenset(int(getattr(osqp.SolverStatus, name)) for name in SOLVED)
        lay = self.qp.layout
        self._solver.setup(
            self.qp.P,
            np.zeros(lay.size),
            self.qp.A,
            -np.ones(self.qp.A.shape[0]),
            np.ones(self.qp.A.shape[0]),
            eps_abs=g.tolerance,
            eps_rel=g.tolerance,
            max_iter=g.max_iter,
            rho=1.0,  # fewer iterations than OSQP's 0.1 on these QPs (DESIGN.md §10)
            scaling=25,
            check_termination=10,
            adaptive_rho_interval=25,  # fixed, not timed: deterministic runs
            polishing=bool(g.polishing),
            verbose=False,
            warm_starting=True,
        )
        self._core = core_solver(self._solver)
        """OSQP's compiled solver object, or None: the interface then (module docstring)."""
        self._grid()
        self._u0, self._slack = lay.u.start, lay.slack
        self._w0 = np.zeros(lay.states)
        self.times: list[tuple[float, float]] = []
        """(wall, CPU) time [s] of each update."""

    def _grid(self) -> None:
        """Tabulate x_ref, u_ff and k_c on the control grid, the horizon past the end."""
        task = self.task
        t = task.control_period * np.arange(task.n_control + self.gains.horizon + 1)
        derivs = np.stack([task.reference.value(t, k) for k in range(5)])
        self._x_ref, self._u_ff = flat_reference(task.plant, derivs)
        self._kc = task.constraints.kc_series(t)
        self.qp.tabulate(self._x_ref, self._u_ff, self._kc)

    def torque_bound(self, x: np.ndarray) -> float:
        """u_max [N·m] the actuator allows at the state x (module docstring, "Bounds")."""
        rig = self.task.rig
        if rig.actuator == "torque":
            return rig.torque_limit
        if rig.actuator == "dc_motor":
            return max(rig.motor_gain * rig.voltage_limit - rig.back_emf * abs(x[1] - x[3]), 0.0)
        return np.inf

    def _run(
        self, k: int, x: np.ndarray, u_prev: np.ndarray | float, u_max: float
    ) -> tuple[np.ndarray, Any]:
        """One QP: OSQP's solution z and its (live) info at update k (module docstring)."""
        w0 = self._w0
        w0[:4] = x
        if w0.size > 4:
            w0[4:] = u_prev  # u_{k−1} … u_{k−m}
        q, lo, hi = self.qp.vectors(k, w0, u_max)
        core = self._core
        if core is None:
            self._solver.update(q=q, l=lo, u=hi)
            res = self._solver.solve(raise_error=False)
            return res.x, res.info
        core.update_data_vec(q, lo, hi)
        core.solve()
        return core.solution.x, core.info

    def solve(self, k: int, x: np.ndarray, u_prev: np.ndarray | float) -> tuple[np.ndarray, Any]:
        """OSQP's solution z and info at update k from the estimate x (4,) and u_{k−1}…u_{k−m}.

        ``info`` is a copy of OSQP's (``status``, ``status_val``, ``iter``, ...).
        """
        x = np.asarray(x, dtype=float)
        z, info = self._run(k, x, u_prev, self.torque_bound(x))
        if self._core is not None:  # the interface's copy
            fields = [name for name in type(info).__dict__ if not name.startswith("_")]
            info = SimpleNamespace(**{name: getattr(info, name) for name in fields})
        return z, info

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """The delay line at rest (u_{−1} … u_{−m} = 0), no timings; the QP at x0 solved.

        That first solve is OSQP's warm start for the first update, made before the loop
        starts, as a rig solves its first problem before it closes the loop.
        """
        self._k0 = int(round(t0 / self.task.control_period))
        self._u_prev = np.zeros(max(self.qp.layout.states - 4, 1))
        self._updates = self._softened = self._unsolved = 0
        self.times = []
        lay = self.qp.layout
        self._solver.warm_start(x=np.zeros(lay.size), y=np.zeros(self.qp.A.shape[0]))
        self._solver.update_settings(max_iter=WARMUP_ITER)
        self.solve(0, np.asarray(x0, dtype=float), self._u_prev)
        self._solver.update_settings(max_iter=self.gains.max_iter)
        self.signals = {}

    def update(self, t: float, x: np.ndarray) -> float:
        """u_0 of the QP at t for the estimate x (4,) (module docstring)."""
        start, cpu = time.perf_counter(), time.thread_time()
        k = int(round(t / self.task.control_period)) - self._k0
        x = np.asarray(x, dtype=float)
        u_max = self.torque_bound(x)
        z, info = self._run(k, x, self._u_prev, u_max)
        solved, iterations = info.status_val in self._solved, info.iter
        if np.isfinite(z).all():
            u = float(min(max(z[self._u0], -u_max), u_max))  # np.clip's, to the sign of 0
            slack = float(z[self._slack].max())
        else:
            u, slack = 0.0, np.inf
        self.times.append((time.perf_counter() - start, time.thread_time() - cpu))
        self._updates += 1
        self._softened += slack > SOFT_ACTIVE
        self._unsolved += not solved
        self._u_prev[1:] = self._u_prev[:-1]  # u_{k−1} … u_{k−m} next, in place
        self._u_prev[0] = u
        self.signals = {
            "S": np.array([x[0] - self._x_ref[0, k]]),
            "slack": np.array([slack]),
            "iterations": np.array([float(iterations)]),
        }
        return u

    def report(self) -> dict[str, Any]:
        """Time per update [s] against T, softening and solver failures (module docstring).

        ``solver_time_*`` (median, p99, worst) are wall times, ``solver_cpu_time_*`` the
        CPU time of the thread, of :meth:`update` from its start to the move: the QP's
        vectors (with every :data:`CHUNK`-th update's tabulation), OSQP's update and
        solve, the move's clip and the slack. On a shared machine the worst wall time
        includes the periods the scheduler gave to other processes; ``overruns`` counts
        the updates whose wall time exceeded T.
        """
        times = np.asarray(self.times) if self.times else np.zeros((1, 2))
        period = self.task.control_period
        out: dict[str, Any] = {}
        for label, col in (("solver_time", 0), ("solver_cpu_time", 1)):
            out[f"{label}_median"] = float(np.median(times[:, col]))
            out[f"{label}_p99"] = float(np.percentile(times[:, col], 99))
            out[f"{label}_worst"] = float(np.max(times[:, col]))
        return {
            **out,
            "control_period": period,
            "overruns": int(np.sum(times[:, 0] > period)),
            "softened_updates": int(self._softened),
            "unsolved_updates": int(self._unsolved),
            "updates": int(self._updates),
        }
