"""Section 4: one-axle sprung mass on the 30 m beam, against an independent formulation."""

import numpy as np
import pytest

from closed_forms import sprung_mass_on_beam
from vbi_study import LOU_ZENG_2007_SECTION4_BRIDGE, LOU_ZENG_2007_SECTION4_CAR, SolverSettings, simulate

CAR = LOU_ZENG_2007_SECTION4_CAR
V = 27.78
TOL = 1.2e-5


@pytest.fixture(scope="module")
def reference():
    def run(t):
        return sprung_mass_on_beam(t, mc=CAR.mc, k=2 * CAR.kv, mu=4 * CAR.mw + 2 * CAR.mt, L=30.0,
                                   EI=2.87e9 * 2.90, m=2.303e3, v=V)
    return run


@pytest.mark.parametrize("method", ["wilson-theta", "newmark"])
def test_section4_matches_independent_sprung_mass(method, reference):
    # dt = 5e-4 s against solve_ivp (DOP853, rtol 1e-12).  Observed relative peak errors
    # (deflection, sprung-mass displacement, acceleration): Wilson-theta 3.1e-6, 8.2e-6, 5.9e-6;
    # Newmark 7.2e-7, 5.4e-6, 2.3e-6.  They come from the time step (halving it divides each by
    # about 4: Wilson 8.0e-7, 2.0e-6, 1.3e-6).  Tolerance 1.2e-5: margin 1.5x on the largest.
    r = simulate(CAR, LOU_ZENG_2007_SECTION4_BRIDGE, V, solver=SolverSettings(method=method, dt=5e-4))
    z, zdd, A, _ = reference(r.t)
    assert r.crossing_time == pytest.approx(30.0 / V)
    assert abs(r.deflection().max() / A.max() - 1) < TOL
    assert abs(r.car_displacement().max() / z.max() - 1) < TOL
    assert abs(np.abs(r.car_acceleration()).max() / np.abs(zdd).max() - 1) < TOL


def test_degenerate_limit_load_ratios_and_no_pitch():
    # L1 = L2 = Lt = 0: ratios 0.5, Jt/Lt^2 terms dropped, so the car body does not pitch
    assert CAR.load_ratios() == (0.5, 0.5)
    r = simulate(CAR, LOU_ZENG_2007_SECTION4_BRIDGE, V)
    assert np.all(r.car_pitch() == 0.0)
    # total static load = (mc + 2 mt + 4 mw) g
    assert CAR.static_axle_loads().sum() == pytest.approx((CAR.mc + 2 * CAR.mt + 4 * CAR.mw) * 9.81)
