"""Standard trains as moving-force axle lists: the EN 1991-2 HSLM-A universal trains.

Figures from EN 1991-2, 6.4.6.1.1 as quoted in public notes; check them against the standard
before any design use.
"""

from __future__ import annotations

import numpy as np

from ._validate import InputError
from .vehicles import MovingForces

#: HSLM-A trains: name -> (N intermediate coaches, coach length D [m], bogie axle spacing d [m], P [kN])
HSLM_A = {
    "A1": (18, 18.0, 2.0, 170.0), "A2": (17, 19.0, 3.5, 200.0), "A3": (16, 20.0, 2.0, 180.0),
    "A4": (15, 21.0, 3.0, 190.0), "A5": (14, 22.0, 2.0, 170.0), "A6": (13, 23.0, 2.0, 180.0),
    "A7": (13, 24.0, 2.0, 190.0), "A8": (12, 25.0, 2.5, 190.0), "A9": (11, 26.0, 2.0, 210.0),
    "A10": (11, 27.0, 2.0, 210.0),
}


def hslm_a_axles(name: str) -> tuple[np.ndarray, float]:
    """Axle positions [m] from the leading axle and the axle load [N] of HSLM train ``name``.

    Recipe: power car 0, 3, 14, 17 m; end coach's own bogie at 20.525 and + d; N + 1 shared
    (articulated) bogies at pitch D starting (D - 1.5 d - 3.525/2) after it; the trailing end
    coach mirrors the leading one; trailing power car at + 3.525, + 3, + 11, + 3 m.
    """
    if name not in HSLM_A:
        raise InputError("vehicle.train", f"unknown HSLM-A train {name!r} (A1..A10)", sep=": ")
    N, D, d, P = HSLM_A[name]
    gap = D - 1.5 * d - 3.525 / 2
    x = [0.0, 3.0, 14.0, 17.0, 20.525, 20.525 + d]
    b = x[-1] + gap
    for _ in range(N + 1):
        x += [b, b + d]
        b += D
    x += [x[-1] + gap, x[-1] + gap + d]
    last = x[-1]
    x += [last + 3.525, last + 6.525, last + 17.525, last + 20.525]
    return np.round(np.array(x), 9), P * 1e3


def hslm_a(name: str) -> MovingForces:
    """HSLM train ``name`` (A1..A10) as moving forces."""
    x, P = hslm_a_axles(name)
    return MovingForces(tuple(x), (P,) * len(x))


def regular_spacing(name: str) -> float:
    """The coach length D [m], the regular load spacing of the resonance formula v = n0 D / i."""
    return HSLM_A[name][1]
