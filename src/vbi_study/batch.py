"""Peak metrics of many crossings of one vehicle in one compiled call (no histories).

This is the throughput path of parametric studies: the runs share the vehicle, the number of
modes and the integrator, and may differ in bridge, speed, acceleration, time step and
(smooth or cosine-dip) surface.  Each run gives the same numbers as ``simulate(...).peaks()``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from . import _kernel
from .irregularity import CosineDip, Smooth
from .response import METRICS
from .simulation import SolverSettings, _method, _prepared, time_grid
from .vehicles import GRAVITY


@lru_cache(maxsize=4096)
def _modal(bridge, n):
    Mb, Cb, Kb = bridge.modal_matrices(n)
    return bridge.wavenumbers(n), Mb, Cb, Kb


def supports(irregularity) -> bool:
    """Whether the batch path handles this surface (smooth or cosine dip)."""
    return irregularity is None or isinstance(irregularity, (Smooth, CosineDip))


def crossing_peaks(vehicle, runs, solver: SolverSettings, gravity: float = GRAVITY) -> np.ndarray:
    """Peaks (rows in the order of :data:`~vbi_study.response.METRICS`) of each run.

    ``runs`` is a sequence of ``(bridge, speed, acceleration, irregularity, dt)``; ``dt`` may be
    None for ``solver.dt``.  Inputs are assumed valid (the pipeline validates them first).
    """
    vm, arr = _prepared(vehicle, gravity)
    n = solver.modes
    R = len(runs)
    kw = np.empty((R, n))
    Mb = np.empty((R, n))
    Cb = np.empty((R, n))
    Kb = np.empty((R, n))
    v0 = np.empty(R)
    acc = np.empty(R)
    L = np.empty(R)
    EI = np.empty(R)
    dts = np.empty(R)
    nsteps = np.empty(R, dtype=np.int64)
    t_cross = np.empty(R)
    kind = np.zeros(R, dtype=np.int64)
    par = np.zeros((R, 3))
    for i, (bridge, speed, a, irr, dt) in enumerate(runs):
        s = solver if dt is None or dt == solver.dt else SolverSettings(
            method=solver.method, dt=dt, modes=n, theta=solver.theta, beta=solver.beta,
            gamma=solver.gamma, tail=solver.tail)
        kw[i], Mb[i], Cb[i], Kb[i] = _modal(bridge, n)
        t_cross[i], nsteps[i] = time_grid(vm.length, bridge, speed, a, s)
        v0[i], acc[i], L[i], EI[i], dts[i] = speed, a, bridge.span, bridge.EI, s.dt
        if isinstance(irr, CosineDip):
            kind[i] = 1
            par[i] = irr.depth, irr.length, irr.position
        elif not supports(irr):
            raise ValueError(f"irregularity: the batch path takes smooth or cosine-dip, got {irr!r}")
    out = np.empty((R, len(METRICS)))
    method, p1, p2 = _method(solver)
    _kernel.batch_peaks(method, p1, p2, dts, nsteps, v0, acc, L, kw, Mb, Cb, Kb, arr["offs"],
                        arr["P"], arr["Mw"], arr["Cs"], arr["Ks"], arr["pptr"], arr["pidx"],
                        arr["adof"], arr["KG2"], arr["CG2"], arr["Mv2"], arr["Cv2"], arr["Kv2"],
                        arr["cdof"], kind, par, t_cross, arr["a1"], EI, out)
    return out
