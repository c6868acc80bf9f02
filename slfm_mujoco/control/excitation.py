"""Open-loop excitation signals to record a rig with: a PRBS, a chirp, a bump.

Registered like controllers (``slfm simulate --controller prbs``), so that the one loop
records them on the simulated rig (sensors, delay, actuator) as it records a controller;
``slfm identify`` then fits the plant to the recording. Each signal is fixed before the run
(it ignores the measured state) and is the actuator's input itself
(:attr:`~slfm_mujoco.control.base.Controller.actuator_input`): a voltage [V] on a
``dc_motor`` rig, a torque [N·m] otherwise, held over each control period; the actuator
still clamps it to its limit.

- ``prbs``: a maximum-length pseudo-random binary sequence (``scipy.signal.max_len_seq``,
  10 bits, period 1023 bits), ±``amplitude``, one bit per ``bit_time`` [s]. Its spectrum
  is flat up to about 0.44/``bit_time`` Hz, so it excites the hub and the link mode at once.
- ``chirp``: ``amplitude`` sin(φ(t)), the frequency swept logarithmically from ``f0`` to
  ``f1`` [Hz] over the run (``scipy.signal.chirp``).
- ``bump``: Quanser's bump test, ``amplitude`` from ``start`` for ``width`` seconds, 0
  otherwise.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from slfm_mujoco.checks import check_positive
from slfm_mujoco.control.base import Controller
from slfm_mujoco.errors import ParameterError

PRBS_BITS = 10
"""Register length of the maximum-length sequence (period 2¹⁰ − 1 = 1023 bits)."""


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value):
        raise ParameterError(f"{name} must be a finite number, got {value!r}")
    return value


@dataclasses.dataclass(frozen=True)
class PrbsGains:
    """The ``[prbs]`` table."""

    amplitude: float = 2.0
    """Level ±a of the sequence [V on a dc_motor, N·m otherwise]."""
    bit_time: float = 0.02
    """Duration of one bit [s], a multiple of the control period (rounded to one)."""
    seed: int = 1
    """Initial register state (1 .. 2¹⁰ − 1): which shift of the sequence is played."""

    def __post_init__(self) -> None:
        check_positive("prbs.amplitude", self.amplitude)
        check_positive("prbs.bit_time", self.bit_time)
        if (
            isinstance(self.seed, bool)
            or not isinstance(self.seed, int)
            or not (1 <= self.seed < 2**PRBS_BITS)
        ):
            raise ParameterError(
                f"prbs.seed must be an integer in [1, {2**PRBS_BITS - 1}], got {self.seed!r}"
            )


@dataclasses.dataclass(frozen=True)
class ChirpGains:
    """The ``[chirp]`` table."""

    amplitude: float = 2.0
    """Amplitude [V on a dc_motor, N·m otherwise]."""
    f0: float = 0.5
    """Start frequency [Hz]."""
    f1: float = 10.0
    """End frequency [Hz], reached at the end of the run."""

    def __post_init__(self) -> None:
        check_positive("chirp.amplitude", self.amplitude)
        check_positive("chirp.f0", self.f0)
        check_positive("chirp.f1", self.f1)


@dataclasses.dataclass(frozen=True)
class BumpGains:
    """The ``[bump]`` table."""

    amplitude: float = 2.0
    """Height of the step [V on a dc_motor, N·m otherwise] (may be negative)."""
    start: float = 0.5
    """When the step begins [s]."""
    width: float = 1.0
    """How long it lasts [s]."""

    def __post_init__(self) -> None:
        _finite("bump.amplitude", self.amplitude)
        if _finite("bump.start", self.start) < 0.0:
            raise ParameterError(f"bump.start must be >= 0 s, got {self.start:g}")
        check_positive("bump.width", self.width)


class Excitation(Controller):
    """A signal fixed before the run: u_k = ``signal[k]`` at t_k = k T_c, whatever x.

    Subclasses define :meth:`values` (the signal at the update times). The signal is the
    actuator's input (module docstring).
    """

    actuator_input = True
    feedback = False
    batched = ("signal",)

    def __init__(self, task, table=None, **options) -> None:
        super().__init__(task, table, **options)
        self.signal = self.values(task.control_period * np.arange(task.n_control + 1))
        """The input at every update [V or N·m], (n + 1,); (B, n + 1) when stacked."""

    def values(self, t: np.ndarray) -> np.ndarray:
        """The signal at the update times t [s] (n,)."""
        raise NotImplementedError

    def batch_key(self) -> tuple:
        """One length per batch."""
        return (self.task.control_period, self.task.n_control)

    def reset(self, t0: float, x0: np.ndarray) -> None:
        """Nothing to reset: the signal is fixed; remember the start time."""
        self._t0 = t0
        self.signals = {}

    def update(self, t: float, x: np.ndarray) -> np.ndarray | float:
        """The signal's sample at t."""
        k = min(int(round((t - self._t0) / self.task.control_period)), self.signal.shape[-1] - 1)
        u = self.signal[..., k]
        return np.array(u, dtype=float).ravel() if self.tasks is not None else float(u)


class PrbsExcitation(Excitation):
    """±a maximum-length sequence, one bit per ``bit_time`` (module docstring)."""

    name = "prbs"
    gains_type = PrbsGains

    def values(self, t: np.ndarray) -> np.ndarray:
        """The sequence ±a by bit; it repeats after 1023 bits."""
        g = self.gains
        bits = max(1, int(round(g.bit_time / self.task.control_period)))
        state = np.array([(g.seed >> i) & 1 for i in range(PRBS_BITS)], dtype=np.int8)
        from scipy.signal import max_len_seq  # scipy.signal takes ~0.5 s to import

        sequence, _ = max_len_seq(PRBS_BITS, state=state)
        index = (np.arange(t.size) // bits) % sequence.size
        return g.amplitude * (2.0 * sequence[index] - 1.0)


class ChirpExcitation(Excitation):
    """a sin of a logarithmic sweep from f0 to f1 over the run (module docstring)."""

    name = "chirp"
    gains_type = ChirpGains

    def values(self, t: np.ndarray) -> np.ndarray:
        """The sweep a sin(φ(t)), φ(0) = 0."""
        g = self.gains
        end = max(float(t[-1]), self.task.control_period)
        from scipy.signal import chirp

        return g.amplitude * chirp(t, g.f0, end, g.f1, method="logarithmic", phi=-90.0)


class BumpExcitation(Excitation):
    """a on [start, start + width), 0 elsewhere (module docstring)."""

    name = "bump"
    gains_type = BumpGains

    def values(self, t: np.ndarray) -> np.ndarray:
        """The rectangular pulse."""
        g = self.gains
        eps = 1e-9 * self.task.control_period
        return np.where((t >= g.start - eps) & (t < g.start + g.width - eps), g.amplitude, 0.0)


EXCITATIONS = {"prbs": PrbsExcitation, "chirp": ChirpExcitation, "bump": BumpExcitation}
"""The excitation signals by name, registered as controllers (``control/__init__.py``)."""
