"""Lou & Zeng (2007) Tables 1 and 2, and an independent Newton–Euler formulation of the car."""

import numpy as np
import pytest

from newton_euler import freight_car_crossing
from vbi_study import LOU_ZENG_2007_BRIDGE, LOU_ZENG_2007_CAR, CosineDip, SolverSettings, simulate

V = 27.78
CAR = dict(mc=7.7e4, Jc=1.2e6, kv=1.064e7, cv=1.4e5, mt=1.13e3, Jt=760.0, mw=1.2e3, L1=4.25, L2=4.25, Lt=0.75)
BRIDGE = dict(L=20.0, EI=2.943e10 * 3.81, m=3.4088e4, zeta=0.025)


def peaks(modes, dt=0.005, irregularity=None):
    return simulate(LOU_ZENG_2007_CAR, LOU_ZENG_2007_BRIDGE, V, irregularity=irregularity,
                    solver=SolverSettings(dt=dt, modes=modes), check_resolution=False).peaks()


@pytest.mark.parametrize("modes", [1, 3, 5, 15])
def test_table1_with_paper_settings(modes, table1):
    p = peaks(modes)
    for metric, cols in table1.items():
        tol = 0.03 if metric == "bridge_mid_acc_max" else 0.01
        assert abs(p[metric] / cols[str(modes)] - 1) <= tol, (metric, p[metric], cols[str(modes)])


@pytest.mark.parametrize("modes,dt", [(1, 5e-4), (3, 2.5e-4)])
def test_matches_newton_euler_formulation(modes, dt):
    r = simulate(LOU_ZENG_2007_CAR, LOU_ZENG_2007_BRIDGE, V, solver=SolverSettings(dt=dt, modes=modes),
                 check_resolution=False)
    ref = freight_car_crossing(r.t, car=CAR, bridge=BRIDGE, v=V, modes=modes)
    on = (ref["x_w1"] >= 0) & (ref["x_w1"] <= 20.0)
    expected = {
        "car_disp_max": ref["car_disp"].max(), "car_acc_max": np.abs(ref["car_acc"]).max(),
        "contact_force_w1_min": ref["contact_w1"][on].min(), "contact_force_w1_max": ref["contact_w1"][on].max(),
        "bridge_mid_disp_max": ref["bridge_mid_disp"].max(),
        "bridge_mid_acc_max": np.abs(ref["bridge_mid_acc"]).max(),
        "bridge_mid_moment_max": ref["bridge_mid_moment"].max(),
    }
    p = r.peaks()
    for k, e in expected.items():
        assert abs(p[k] / e - 1) < 1e-3, (k, p[k], e)
    # the contact-force history itself (derived, not printed in the paper)
    assert np.max(np.abs(r.contact[on, 0] - ref["contact_w1"][on])) < 1e-4 * 2.06e5


def test_table2_smooth_column_is_table1(table2, table1):
    for metric in table1:
        assert table2[metric]["smooth"] == pytest.approx(table1[metric]["1"], rel=1e-3)


@pytest.mark.parametrize("la", [0.5, 1.0, 3.0, 8.5])
def test_table2_dips_computed_at_paper_and_converged_dt(la):
    """Table 2 is computed twice: dt = 0.005 s (paper) and dt = 6.25e-5 s (converged: halving it
    changes every peak by < 0.1 %; the dip's r'' jumps at its ends, so the peak accelerations
    converge slowly).  Neither is tuned to the printed values; the comparison
    report lists the deviations.  Dips shorter than 10 v dt are under-resolved at the paper's dt."""
    dip = CosineDip(depth=1e-3, length=la, position=10.0)
    fine, finer = peaks(1, 6.25e-5, dip), peaks(1, 3.125e-5, dip)
    for k in fine:
        assert abs(fine[k] / finer[k] - 1) < 1e-3, k
    coarse = peaks(1, 0.005, dip)
    # the static part of the contact force bounds its swing: min < static < max
    static = LOU_ZENG_2007_CAR.static_axle_loads()[0]
    for p in (coarse, fine):
        assert p["contact_force_w1_min"] < static < p["contact_force_w1_max"]
