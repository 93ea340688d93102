"""Peak metrics of many crossings of one vehicle in one compiled call (no histories).

This is the throughput path of parametric studies: the runs share the vehicle, the number of
modes and the integrator, and may differ in bridge, speed, acceleration, time step and
(smooth or cosine-dip) surface.  Runs that also share bridge, speed, acceleration and time step
have identical matrices at every step, so the kernel marches them together and factorises
once per step for the group.  Each run gives the same numbers as ``simulate(...).peaks()``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from . import _kernel
from .irregularity import CosineDip, Smooth
from .response import ALL_METRICS, METRICS, static_metrics
from .simulation import SolverSettings, _method, _prepared, time_grid
from .vehicles import GRAVITY


@lru_cache(maxsize=4096)
def _modal(bridge, n):
    Mb, Cb, Kb = bridge.modal_matrices(n)
    return bridge.wavenumbers(n), Mb, Cb, Kb


def supports(irregularity) -> bool:
    """Whether the batch path handles this surface (smooth or cosine dip)."""
    return irregularity is None or isinstance(irregularity, (Smooth, CosineDip))


def crossing_peaks(vehicle, runs, solver: SolverSettings, gravity: float = GRAVITY,
                   extended: bool = False) -> np.ndarray:
    """Peaks of each run: columns :data:`~vbi_study.response.METRICS` (the paper's seven), or
    with ``extended`` :data:`~vbi_study.response.ALL_METRICS` (contact-force extremes over
    every wheelset, all-car acceleration, static peaks and dynamic amplification).

    ``runs`` is a sequence of ``(bridge, speed, acceleration, irregularity, dt)``; ``dt`` may be
    None for ``solver.dt``.  Inputs are assumed valid (the pipeline validates them first).
    """
    vm, arr = _prepared(vehicle, gravity)
    length = vm.length
    n = solver.modes
    groups: dict = {}
    for i, (bridge, speed, a, irr, dt) in enumerate(runs):
        if not supports(irr):
            raise ValueError(f"irregularity: the batch path takes smooth or cosine-dip, got {irr!r}")
        dt = solver.dt if dt is None else float(dt)
        groups.setdefault((bridge, float(speed), float(a), dt), []).append(i)
    G = len(groups)
    order = np.empty(len(runs), dtype=np.int64)
    start = np.zeros(G + 1, dtype=np.int64)
    kw, Mb, Cb, Kb = (np.empty((G, n)) for _ in range(4))
    v0, acc, L, EI, dts, t_cross = (np.empty(G) for _ in range(6))
    nsteps = np.empty(G, dtype=np.int64)
    kind = np.zeros(len(runs), dtype=np.int64)
    par = np.zeros((len(runs), 3))
    pos = 0
    for g, ((bridge, speed, a, dt), members) in enumerate(groups.items()):
        kw[g], Mb[g], Cb[g], Kb[g] = _modal(bridge, n)
        s = solver if dt == solver.dt else SolverSettings(
            method=solver.method, dt=dt, modes=n, theta=solver.theta, beta=solver.beta,
            gamma=solver.gamma, tail=solver.tail)
        t_cross[g], nsteps[g] = time_grid(length, bridge, speed, a, s)
        v0[g], acc[g], L[g], EI[g], dts[g] = speed, a, bridge.span, bridge.EI, dt
        for i in members:
            irr = runs[i][3]
            order[pos] = i
            if isinstance(irr, CosineDip):
                kind[pos] = 1
                par[pos] = irr.depth, irr.length, irr.position
            pos += 1
        start[g + 1] = pos
    out = np.empty((len(runs), 10))
    method, p1, p2 = _method(solver)
    _kernel.batch_peaks(method, p1, p2, start, dts, nsteps, v0, acc, L, kw, Mb, Cb, Kb, arr["offs"],
                        arr["P"], arr["Mw"], arr["Cs"], arr["Ks"], arr["pptr"], arr["pidx"],
                        arr["adof"], arr["KG2"], arr["CG2"], arr["Mv2"], arr["Cv2"], arr["Kv2"],
                        arr["cdof"], kind, par, t_cross, arr["a1"], EI, out, extended)
    result = np.empty_like(out)
    result[order] = out
    if not extended:
        return result[:, :len(METRICS)]
    full = np.empty((len(runs), len(ALL_METRICS)))
    full[:, :10] = result
    static = {}  # once per distinct bridge: it depends on the loads and the span only
    for i, (bridge, *_rest) in enumerate(runs):
        st = static.get(bridge) or static.setdefault(bridge, static_metrics(arr["offs"], arr["P"], bridge))
        full[i, 10] = st["bridge_mid_disp_static"]
        full[i, 11] = st["bridge_mid_moment_static"]
    full[:, 12] = full[:, 4] / full[:, 10]
    full[:, 13] = full[:, 6] / full[:, 11]
    return full
