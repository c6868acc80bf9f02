"""Checks of single numbers: each returns a float or raises a one-line ParameterError."""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from typing import Any

from slfm_mujoco.errors import ParameterError


def check_positive(name: str, value: Any) -> float:
    """Return ``value`` as a float, or raise a one-line error unless it is finite and > 0."""
    v = check_finite(name, value)
    if v <= 0.0:
        raise ParameterError(f"{name} must be > 0, got {v:g}")
    return v


def check_nonnegative(name: str, value: Any) -> float:
    """Return ``value`` as a float, or raise a one-line error unless it is finite and >= 0."""
    v = check_finite(name, value)
    if v < 0.0:
        raise ParameterError(f"{name} must be >= 0, got {v:g}")
    return v


def check_choice(name: str, value: Any, choices: Iterable[str]) -> str:
    """Return ``value`` unless it is not one of ``choices`` (a one-line error naming them)."""
    choices = tuple(choices)
    if not isinstance(value, str) or value not in choices:
        raise ParameterError(
            f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}"
        )
    return value


def check_finite(name: str, value: Any) -> float:
    """Return ``value`` as a float, or raise a one-line error unless it is a finite number."""
    if isinstance(value, bool):
        raise ParameterError(f"{name} must be a finite number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a finite number, got {value!r}") from None
    if not math.isfinite(v):
        raise ParameterError(f"{name} must be a finite number, got {v}")
    return v


MAX_RUNS = 100_000
"""Most simulation runs one command may ask for (Monte Carlo samples × grid points, tuning
trials, robust samples per trial). At the default 20 s scenario a run takes seconds, so
100 000 runs are days of CPU: a larger number is a typo, not a study."""

WORKERS_PER_CORE = 4
"""Most worker processes per core: each holds MuJoCo and numpy (a few hundred MB), so more
only add memory, and a typo like ``--workers 100000`` would fork the machine to a halt."""


def check_count(name: str, value: Any, low: int = 1, high: int = MAX_RUNS) -> int:
    """``value`` as an int, or a one-line error unless it is an integer in [low, high]."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ParameterError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return value


def cores() -> int:
    """The cores available to this process (its CPU affinity where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def max_workers() -> int:
    """:data:`WORKERS_PER_CORE` × the cores available to this process."""
    return WORKERS_PER_CORE * cores()


def check_workers(name: str, value: Any) -> int:
    """A count of worker processes: an integer in [1, :func:`max_workers`]."""
    return check_count(name, value, 1, max_workers())
