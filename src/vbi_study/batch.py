"""Peak metrics of many crossings of one vehicle in one compiled call (no histories).

This is the throughput path of parametric studies: the runs share the vehicle, the number of
modes and the integrator, and may differ in bridge, speed, acceleration, time step, approach and
surface (smooth, cosine dip or random).  Runs that also share bridge, speed, acceleration, time
step and approach have identical matrices at every step (only the surface and hence the loads
differ: the seeds of a Monte-Carlo study at one speed, the dips of a Table 2 sweep), so the kernel
marches them together and factorises once per step for the group.  Each run gives the same
numbers as ``simulate(...).peaks()``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from . import _kernel
from .irregularity import Smooth
from .response import ALL_METRICS, KERNEL_PEAKS, METRICS, derived_metrics, static_metrics
from .simulation import SolverSettings, _method, _prepared, plan_run, surface_encoding
from .vehicles import GRAVITY


@lru_cache(maxsize=4096)
def _modal(bridge, n):
    Mb, Cb, Kb = bridge.modal_matrices(n)
    return bridge.wavenumbers(n), Mb, Cb, Kb


def supports(irregularity) -> bool:
    """Whether the batch path handles this surface: smooth, cosine dip, or a profile the kernel
    reads from a table (random track); sampled profiles need :func:`vbi_study.simulate`."""
    if irregularity is None or hasattr(irregularity, "tabulate"):
        return True
    return surface_encoding(irregularity) is not None


def crossing_peaks(vehicle, runs, solver: SolverSettings, gravity: float = GRAVITY,
                   extended: bool = False, plans=None) -> np.ndarray:
    """Peaks of each run: columns :data:`~vbi_study.response.METRICS` (the paper's seven), or
    with ``extended`` :data:`~vbi_study.response.ALL_METRICS`.

    ``runs`` is a sequence of ``(bridge, speed, acceleration, irregularity, dt)`` or
    ``(bridge, speed, acceleration, irregularity, dt, approach)``; ``dt`` may be None for
    ``solver.dt`` and ``approach`` None for the default.  Inputs are assumed valid (the pipeline
    validates them first).  ``plans`` may hold each run's :func:`~vbi_study.simulation.plan_run`
    already made (with the run's own solver settings), e.g. to report its number of steps.
    """
    vm, arr = _prepared(vehicle, gravity)
    n = solver.modes
    ncar = len(arr["cdof"])
    N = vm.n_dof + n
    solvers: dict = {}
    groups: dict = {}
    planned, plans = plans, []
    for i, run in enumerate(runs):
        bridge, speed, a, irr, dt = run[:5]
        approach = run[5] if len(run) > 5 else None
        irr = Smooth() if irr is None else irr
        if not supports(irr):
            raise ValueError(f"irregularity: the batch path takes smooth, cosine-dip or random, got {irr!r}")
        dt = solver.dt if dt is None else float(dt)
        s = solvers.get(dt) or solvers.setdefault(dt, solver if dt == solver.dt else SolverSettings(
            method=solver.method, dt=dt, modes=n, theta=solver.theta, beta=solver.beta,
            gamma=solver.gamma, tail=solver.tail, sections=solver.sections))
        plan = planned[i] if planned is not None else plan_run(vehicle, bridge, float(speed), float(a), irr, s,
                                                               gravity, approach)
        plans.append(plan)
        key = (bridge, float(speed), float(a), dt, plan.timing.k_entry)
        groups.setdefault(key, []).append(i)
    G = len(groups)
    order = np.empty(len(runs), dtype=np.int64)
    start = np.zeros(G + 1, dtype=np.int64)
    kw, Mb, Cb, Kb = (np.empty((G, n)) for _ in range(4))
    v0, acc, L, EI, dts, t_cross = (np.empty(G) for _ in range(6))
    nsteps, k_entry = np.empty(G, dtype=np.int64), np.empty(G, dtype=np.int64)
    init = np.zeros(G, dtype=np.bool_)
    car_in, car_out = np.zeros((G, ncar)), np.zeros((G, ncar))
    S = solver.section_count()
    sec_x, sec_phi = np.empty((G, S)), np.empty((G, S, n))
    kind = np.zeros(len(runs), dtype=np.int64)
    par = np.zeros((len(runs), 3))
    tab_ptr = np.zeros(len(runs), dtype=np.int64)
    tab_len = np.full(len(runs), 2, dtype=np.int64)
    U0, V0, A0 = (np.zeros((len(runs), N)) for _ in range(3))
    tables, table_at = [np.zeros((2, 4))], {}
    shapes = {}
    rows = 2
    pos = 0
    for g, ((bridge, speed, a, dt, _), members) in enumerate(groups.items()):
        kw[g], Mb[g], Cb[g], Kb[g] = _modal(bridge, n)
        p0 = plans[members[0]]
        t_cross[g], nsteps[g], k_entry[g] = p0.timing.t_cross, p0.timing.nsteps, p0.timing.k_entry
        v0[g], acc[g], L[g], EI[g], dts[g] = speed, a, bridge.span, bridge.EI, dt
        init[g] = p0.init
        car_in[g], car_out[g] = p0.car_in, p0.car_out
        sec_x[g] = p0.sections
        skey = (bridge, p0.sections.tobytes())  # the same sections for every run on a bridge
        if skey not in shapes:
            shapes[skey] = bridge.mode_shapes(p0.sections, n)
        sec_phi[g] = shapes[skey]
        for i in members:
            plan = plans[i]
            order[pos] = i
            kind[pos], par[pos], table = surface_encoding(plan.irregularity)
            if kind[pos] == _kernel.TABLE:
                key = id(table)
                if key not in table_at:
                    table_at[key] = rows
                    tables.append(table)
                    rows += table.shape[0]
                tab_ptr[pos], tab_len[pos] = table_at[key], table.shape[0]
            U0[pos], V0[pos], A0[pos] = plan.U0, plan.V0, plan.A0
            pos += 1
        start[g + 1] = pos
    tab = np.ascontiguousarray(np.concatenate(tables)) if len(tables) > 1 else tables[0]
    out = np.empty((len(runs), _kernel.N_PEAKS))
    method, p1, p2 = _method(solver)
    _kernel.batch_peaks(method, p1, p2, start, dts, nsteps, k_entry, v0, acc, L, kw, Mb, Cb, Kb,
                        arr["offs"], arr["P"], arr["Mw"], arr["Cs"], arr["Ks"], arr["pptr"],
                        arr["pidx"], arr["adof"], arr["KG2"], arr["CG2"], arr["Mv2"], arr["Cv2"],
                        arr["Kv2"], arr["cdof"], car_in, car_out, kind, par, tab, tab_ptr, tab_len,
                        init, U0, V0, A0, t_cross, arr["a1"], EI, sec_phi, sec_x, out, extended)
    result = np.empty_like(out)
    result[order] = out
    if not extended:
        return result[:, :len(METRICS)]
    full = np.empty((len(runs), len(ALL_METRICS)))
    col = {m: i for i, m in enumerate(ALL_METRICS)}
    static = {}  # once per distinct bridge: it depends on the loads and the span only
    for i, run in enumerate(runs):
        bridge = run[0]
        st = static.get(bridge) or static.setdefault(bridge, static_metrics(arr["offs"], arr["P"], bridge))
        row = derived_metrics(dict(zip(KERNEL_PEAKS, result[i]), **st))
        for m, v in row.items():
            full[i, col[m]] = float(v)
    return full
