"""Small helpers that check physical input and raise ``ValueError`` naming the parameter.

The error they raise is an :class:`InputError`: a ``ValueError`` (so callers of the core catch
it as before, and its text is unchanged) that also carries the parameter's dotted name
(``field``) and the problem, so that the study loader reports ``file:line: field: problem``
without reading the field back out of the message text.
"""

from __future__ import annotations

import math


class InputError(ValueError):
    """An invalid input value: ``field`` (dotted name, e.g. ``solver.dt``) and ``problem``
    (``must be positive, got 0``).  ``str()`` is ``"<field> <problem>"``."""

    def __init__(self, field: str, problem: str, sep: str = " "):
        self.field, self.problem = field, problem
        super().__init__(f"{field}{sep}{problem}")


def finite(name: str, value) -> float:
    """Return ``value`` as float, raising ``ValueError`` if it is not a finite number."""
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError):
        raise InputError(name, f"must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise InputError(name, f"must be finite, got {value!r}")
    return x


def positive(name: str, value) -> float:
    x = finite(name, value)
    if x <= 0.0:
        raise InputError(name, f"must be positive, got {value!r}")
    return x


def non_negative(name: str, value) -> float:
    x = finite(name, value)
    if x < 0.0:
        raise InputError(name, f"must be non-negative, got {value!r}")
    return x


def integer_at_least(name: str, value, low: int) -> int:
    try:
        ok = not isinstance(value, bool) and float(value).is_integer()
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise InputError(name, f"must be an integer, got {value!r}")
    n = int(value)
    if n < low:
        raise InputError(name, f"must be >= {low}, got {value!r}")
    return n
