"""Linear state feedback on the rig's readings: the controller of a rig's own lab.

The law a teaching lab runs on a rotary flexible link (Quanser's, CU Boulder's ASEN 2003)::

    u = k1 (r − θ) + k2 α + k3 θ̇ + k4 α̇

on the readings (θ, α) and the rig's rate estimates (θ̇, α̇: ``rig.velocity``), with r the
hub's reference. u is the actuator's input itself (:attr:`actuator_input`): a voltage [V]
on a ``dc_motor`` rig, a torque [N·m] otherwise. The gains are SI: k1 [V/rad], k2 [V/rad],
k3 [V·s/rad], k4 [V·s/rad] (N·m instead of V on a torque rig).

A lab that feeds back the tip deflection d = L α in metres with gains K1..K4 on
(r − θ, d, θ̇, ḋ) and the sign convention V = K1 (r − θ) − K2 d − K3 θ̇ − K4 ḋ (ASEN 2003:
measured, RIG.md "A real rig") has k1 = K1, k2 = −K2 L, k3 = −K3, k4 = −K4 L.

The reference is the scenario's y_d(t) (``[reference]``), or a recorded r (the column
``r`` of a recording, held between its samples) given as ``reference``: what
``slfm identify`` replays in closed loop.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from slfm_mujoco.control.kernel import STATE_FEEDBACK, KernelController, kernel_rows
from slfm_mujoco.control.layout import Layout
from slfm_mujoco.control.search import SearchDim
from slfm_mujoco.errors import ParameterError
from slfm_mujoco.jit import njit

PARAMS = Layout(("k", 4))
"""The kernel's per-sample parameters p: (k1, k2, k3, k4)."""
(P_K,) = PARAMS.offset("k")
SIGNAL = Layout(("e", 1))
"""The kernel's signals sig: e = r − θ [rad]."""
SIGNALS = SIGNAL.signals()
(SIG_E,) = SIGNAL.offset("e")


@dataclasses.dataclass(frozen=True)
class StateFeedbackGains:
    """The ``[state_feedback]`` table."""

    k: tuple[float, float, float, float] = (6.0, 0.0, 0.0, 0.0)
    """(k1, k2, k3, k4) on (r − θ, α, θ̇, α̇) [V/rad, V/rad, V·s/rad, V·s/rad; N·m on a
    torque rig]; the default is ASEN 2003's hub P gain alone."""

    def __post_init__(self) -> None:
        values = np.atleast_1d(np.asarray(self.k, dtype=object))
        if values.ndim != 1 or values.size != 4:
            raise ParameterError(
                f"state_feedback.k must be 4 numbers (k1, k2, k3, k4), got {self.k!r}"
            )
        out = []
        for i, v in enumerate(values):
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
                raise ParameterError(f"state_feedback.k[{i}] must be a finite number, got {v!r}")
            out.append(float(v))
        object.__setattr__(self, "k", tuple(out))


@njit
def evaluate_kernel(t: float, x, y, p, ref, du: float, deriv, sig) -> float:
    """U = k1 (r − θ) + k2 α + k3 θ̇ + k4 α̇ of the paper-coordinate reading x (module).

    θ = x1 − x3, α = x3, θ̇ = x2 − x4, α̇ = x4 (eq. 8); p (:data:`PARAMS`), ref = (r,);
    y, deriv and du unused (memoryless); sig = (r − θ,).
    """
    e = ref[0] - (x[0] - x[2])
    sig[SIG_E] = e
    k = p[P_K : P_K + 4]
    return k[0] * e + k[1] * x[2] + k[2] * (x[1] - x[3]) + k[3] * x[3]


@njit
def update_rows(t: float, x, y, p, ref, du, deriv, sig, u) -> None:
    """:func:`evaluate_kernel` for B samples (leading axis B on every array)."""
    for b in range(x.shape[0]):
        u[b] = evaluate_kernel(t, x[b], y[b], p[b], ref[b], du[b], deriv[b], sig[b])


class StateFeedbackController(KernelController):
    """u = k1 (r − θ) + k2 α + k3 θ̇ + k4 α̇, the actuator's input (module docstring).

    Args:
        task, table: As every controller; ``table`` is ``[state_feedback]``.
        reference: (times [s] (m,), r [rad] (m,)) of a recorded reference, held from each
            time to the next; None: the scenario's y_d(t).
    """

    name = "state_feedback"
    kernel_code = STATE_FEEDBACK
    kernel_signals = SIGNALS
    gains_type: ClassVar[type] = StateFeedbackGains
    batched = ("params",)
    actuator_input = True
    tracks = "hub"
    search_space: ClassVar[tuple[SearchDim, ...]] = (  # around the lab's gains
        SearchDim("k[1]", 0.5, 50.0, log=True),
        SearchDim("k[2]", -10.0, 10.0),
    )

    def __init__(self, task, table=None, reference=None, **options) -> None:
        super().__init__(task, table, **options)
        self.params = PARAMS.pack(k=self.gains.k)
        """(k1, k2, k3, k4); (B, 4) when stacked."""
        self.reference = None
        if reference is not None:
            times, values = (np.asarray(a, dtype=float) for a in reference)
            if times.ndim != 1 or times.shape != values.shape or times.size < 1:
                raise ParameterError(
                    "state_feedback reference must be (times, r) of one length, "
                    f"got shapes {times.shape} and {values.shape}"
                )
            self.reference = (times, values)

    def reference_at(self, t: np.ndarray) -> np.ndarray:
        """Return the reference [rad] at t: the recorded one held, or y_d(t)."""
        if self.reference is None:
            return self.task.reference.value(t)
        times, values = self.reference
        k = np.searchsorted(times, np.asarray(t) + 1e-9, side="right") - 1
        return values[np.clip(k, 0, values.size - 1)]

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Tabulate r on the control grid."""
        self._tabulate(t0, lambda task, t: [self.reference_at(t)])
        self.signals = {}

    def update(self, t: float, x: np.ndarray) -> np.ndarray | float:
        """The actuator input u (:func:`evaluate_kernel`)."""
        u, self.signals = kernel_rows(update_rows, self, t, x, SIGNALS)
        return u if self.tasks is not None else float(u[0])
