"""Small helpers that check physical input and raise ``ValueError`` naming the parameter."""

from __future__ import annotations

import math


def finite(name: str, value) -> float:
    """Return ``value`` as float, raising ``ValueError`` if it is not a finite number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return x


def positive(name: str, value) -> float:
    x = finite(name, value)
    if x <= 0.0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    return x


def non_negative(name: str, value) -> float:
    x = finite(name, value)
    if x < 0.0:
        raise ValueError(f"{name} must be non-negative, got {value!r}")
    return x


def integer_at_least(name: str, value, low: int) -> int:
    try:
        ok = not isinstance(value, bool) and float(value).is_integer()
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise ValueError(f"{name} must be an integer, got {value!r}")
    n = int(value)
    if n < low:
        raise ValueError(f"{name} must be >= {low}, got {value!r}")
    return n
