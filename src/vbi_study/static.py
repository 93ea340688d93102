"""Static reference responses of a simply supported beam under the same axle loads.

Used for the dynamic amplification ``dynamic peak / static peak``.  Exact beam theory
(influence lines), not the truncated modal series: for a unit load at ``a`` the midspan
deflection is ``a (3 L^2 - 4 a^2) / (48 EI)`` (``a <= L/2``, symmetric) and the midspan moment
``a / 2`` (``a <= L/2``, symmetric).  Downward deflection and sagging moment positive.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np


def midspan_influence(a, span: float, EI: float):
    """(deflection [m/N], moment [m]) at midspan for unit loads at positions ``a`` (0 off span)."""
    a = np.asarray(a, dtype=float)
    on = (a >= 0.0) & (a <= span)
    b = np.minimum(a, span - a)
    y = np.where(on, b * (3 * span**2 - 4 * b**2) / (48.0 * EI), 0.0)
    m = np.where(on, b / 2.0, 0.0)
    return y, m


@lru_cache(maxsize=1024)
def _static_peaks(offsets: tuple, loads: tuple, span: float, EI: float):
    off = np.array(offsets)
    P = np.array(loads)
    length = off.max() - off.min()
    # candidates: every axle at midspan (exact for the moment) plus a fine scan (deflection)
    s = np.concatenate([np.linspace(0.0, span + length, 4001), off + span / 2])
    y, m = midspan_influence(s[:, None] - off[None, :], span, EI)
    return float((y @ P).max()), float((m @ P).max())


def static_midspan_peaks(offsets, loads, span: float, EI: float) -> tuple[float, float]:
    """Largest static midspan deflection [m] and sagging moment [N m] as the loads cross."""
    return _static_peaks(tuple(map(float, offsets)), tuple(map(float, loads)), float(span), float(EI))
