"""Checks of single numbers: each returns a float or raises a one-line ParameterError."""

from __future__ import annotations

import math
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
