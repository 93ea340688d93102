"""The solver against the separately written Newton–Euler formulation (``tests/newton_euler.py``):
smooth track, a surface profile r(x) and a constant longitudinal acceleration; and the evidence
that this comparison catches every single term of Eq. 50 / Eq. 52 when it is deleted.

The reference shares nothing with the package: its own equations of motion (rigid bodies with
the contact and bogie forces as multipliers), its own wheel kinematics (chain rule written out in
``newton_euler.py``) and scipy's DOP853 at rtol 1e-11.  The remaining difference to the solver is
the solver's time discretisation: second order in dt, plus the instants where an axle enters or
leaves the span between two steps (the wheel velocity ``v phi' A`` jumps there), which is why the
peak errors do not fall exactly as dt^2.
"""

from functools import lru_cache

import numpy as np
import pytest

from mutated_reference import TERMS, OneTermOff
from newton_euler import ProfileSum, SineFourthBump, freight_car_crossing
from vbi_study import LOU_ZENG_2007_BRIDGE, LOU_ZENG_2007_CAR, SolverSettings, simulate
from vbi_study.reference import simulate_reference
from vbi_study.response import METRICS

# the paper's car and bridge, typed again from the paper (Sec. 5.1), not read from the package
CAR = dict(mc=7.7e4, Jc=1.2e6, kv=1.064e7, cv=1.4e5, mt=1.13e3, Jt=760.0, mw=1.2e3, L1=4.25, L2=4.25, Lt=0.75)
BRIDGE = dict(L=20.0, EI=2.943e10 * 3.81, m=3.4088e4, zeta=0.025)
LENGTH = CAR["L1"] + CAR["L2"] + 2 * CAR["Lt"]  # first to last axle [m]
STATIC_W1 = (CAR["mc"] / 2 + CAR["mt"] + 2 * CAR["mw"]) * 9.81 / 2  # 206 157 N

# zero for x <= 0 (the car starts on flat track at rest) and beyond the span; r, r', r'' continuous:
# a 1 mm, 4 m dip starting at 6 m and a 0.5 mm, 2 m hump starting at 12 m (downward positive)
BUMPS = ProfileSum(SineFourthBump(1e-3, 4.0, 6.0), SineFourthBump(-0.5e-3, 2.0, 12.0))
CASES = {  # speed [m/s], acceleration [m/s^2], profile
    "smooth": (27.78, 0.0, None),
    "bump": (27.78, 0.0, BUMPS),
    "accelerating": (15.0, 3.0, None),
    "bump-accelerating": (30.0, 3.0, BUMPS),  # exercises the a r' terms
}
DT = 5e-5


def crossing_time(v0, a, distance):
    """Closed form: distance = v0 t + a t^2 / 2."""
    return distance / v0 if a == 0 else (np.sqrt(v0 * v0 + 2 * a * distance) - v0) / a


def reference_peaks(ref, v0, a):
    """The seven Table 1 metrics of a Newton–Euler history, over the crossing window (first axle
    on to last axle off: span + LENGTH) and, for the contact force, while wheelset 1 is on."""
    w = ref["t"] <= crossing_time(v0, a, BRIDGE["L"] + LENGTH) * (1 + 1e-12)
    on = w & (ref["x_w1"] >= 0) & (ref["x_w1"] <= BRIDGE["L"])
    return {
        "car_disp_max": ref["car_disp"][w].max(), "car_acc_max": np.abs(ref["car_acc"][w]).max(),
        "contact_force_w1_min": ref["contact_w1"][on].min(), "contact_force_w1_max": ref["contact_w1"][on].max(),
        "bridge_mid_disp_max": ref["bridge_mid_disp"][w].max(),
        "bridge_mid_acc_max": np.abs(ref["bridge_mid_acc"][w]).max(),
        "bridge_mid_moment_max": ref["bridge_mid_moment"][w].max(),
    }, on


@lru_cache(maxsize=None)
def newton_euler(case, modes, dt):
    v, a, prof = CASES[case] if case in CASES else MUTATION_CASE
    t = np.arange(int(np.ceil(crossing_time(v, a, BRIDGE["L"] + LENGTH) / dt - 1e-9)) + 1) * dt
    ref = freight_car_crossing(t, car=CAR, bridge=BRIDGE, v=v, a=a, profile=prof, modes=modes)
    return ref, *reference_peaks(ref, v, a)


def deviations(r, case, modes, dt):
    """(worst relative peak deviation, its metric, max contact-force-history deviation [N])."""
    ref, expected, on = newton_euler(case, modes, dt)
    assert np.allclose(r.t, ref["t"], rtol=0, atol=1e-12)
    p = r.peaks()
    dev = {k: p[k] / expected[k] - 1 for k in METRICS}
    worst = max(dev, key=lambda k: abs(dev[k]))
    return abs(dev[worst]), worst, float(np.max(np.abs(r.contact[on, 0] - ref["contact_w1"][on])))


# Set from the largest error observed at DT = 5e-5 s over CASE_MODES (printed with -s):
# worst relative peak deviation: Newmark 1.45e-5 (accelerating, n = 3, bridge_mid_acc_max),
# Wilson-theta 2.71e-5 (smooth, n = 3, bridge_mid_acc_max); margin about 1.4x.
PEAK_TOL = {"newmark": 2e-5, "wilson-theta": 4e-5}
# contact force of wheelset 1 on the span, max |solver - reference|: Newmark 0.021 N, Wilson-theta
# 0.171 N (Wilson-theta interpolates its step-end accelerations from the solution at t + theta dt);
# margin about 2x.  These are 2.4e-7 and 1.5e-6 of the static wheelset load STATIC_W1.
CONTACT_TOL = {"newmark": 0.05, "wilson-theta": 0.3}


# (the accelerating run over the bumps reaches 33 m/s; with 3 modes it needs a finer step, so it is
# held at one mode, where it exercises the a r' and a phi' terms of the solver)
CASE_MODES = [(c, n) for c in CASES for n in (1, 3) if (c, n) != ("bump-accelerating", 3)]


@pytest.mark.parametrize("method", ["newmark", "wilson-theta"])
@pytest.mark.parametrize("case,modes", CASE_MODES)
def test_solver_matches_newton_euler(case, modes, method):
    v, a, prof = CASES[case]
    r = simulate(LOU_ZENG_2007_CAR, LOU_ZENG_2007_BRIDGE, v, acceleration=a, irregularity=prof,
                 solver=SolverSettings(method=method, dt=DT, modes=modes), check_resolution=False)
    peak, metric, contact = deviations(r, case, modes, DT)
    print(f"\n{case} n={modes} {method}: worst peak {peak:.2e} ({metric}), contact history {contact:.3g} N")
    assert peak <= PEAK_TOL[method], (metric, peak)
    assert contact <= CONTACT_TOL[method], contact


# --- every term of Eq. 50 / 52 matters: delete it and the comparison fails ------------------
# One case that excites every term: the bump profile and a constant acceleration, one mode,
# Newmark at dt = 1e-4 s (the dense assembly runs in Python, about 2 s per crossing).
MUTATION_CASE = (30.0, 3.0, BUMPS)
MUTATION_DT = 1e-4
MUTATION_SOLVER = SolverSettings(method="newmark", dt=MUTATION_DT, modes=1)
# The unmutated dense formulation at this dt: worst peak 8.2e-6 (bridge_mid_acc_max), contact
# history 0.025 N.  Tolerances 1e-5 on every peak (the issue's; margin 1.2x on a deterministic
# computation) and 0.06 N (margin 2.4x):
MUTATION_PEAK_TOL = 1.0e-5
MUTATION_CONTACT_TOL = 0.06


def _dense(model=None):
    v, a, prof = MUTATION_CASE
    return simulate_reference(LOU_ZENG_2007_CAR, LOU_ZENG_2007_BRIDGE, v, acceleration=a,
                              irregularity=prof, solver=MUTATION_SOLVER, model=model)


def test_every_term_of_eq50_and_eq52_is_caught_when_deleted():
    v, a, prof = MUTATION_CASE
    peak, metric, contact = deviations(_dense(), "mutation", 1, MUTATION_DT)
    assert peak <= MUTATION_PEAK_TOL and contact <= MUTATION_CONTACT_TOL, (peak, metric, contact)
    rows = [("(none: the dense formulation as written)", peak, metric, contact)]
    missed = []
    for block, term in TERMS:
        model = OneTermOff(LOU_ZENG_2007_CAR, LOU_ZENG_2007_BRIDGE, 1, v, a, prof, term=term, factor=0.0)
        p, m, c = deviations(_dense(model), "mutation", 1, MUTATION_DT)
        rows.append((f"{block}: {term}", p, m, c))
        if p <= MUTATION_PEAK_TOL and c <= MUTATION_CONTACT_TOL:
            missed.append(term)
    print(f"\n| term deleted | worst peak deviation vs Newton-Euler (metric) | tolerance | "
          f"contact-force history deviation [N] | tolerance [N] | fails? |")
    for name, p, m, c in rows:
        fails = "yes" if p > MUTATION_PEAK_TOL or c > MUTATION_CONTACT_TOL else "no"
        print(f"| {name} | {p:.2e} ({m}) | {MUTATION_PEAK_TOL:.1e} | {c:.3g} | {MUTATION_CONTACT_TOL} | {fails} |")
    assert not missed, missed
