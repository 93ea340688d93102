"""Time-step convergence: Table 1 peaks and the observed order of both integrators."""

import numpy as np
import pytest

from closed_forms import sprung_mass_on_beam
from vbi_study import (LOU_ZENG_2007_BRIDGE, LOU_ZENG_2007_CAR, LOU_ZENG_2007_SECTION4_BRIDGE, METRICS,
                       LOU_ZENG_2007_SECTION4_CAR, SolverSettings, simulate)


@pytest.mark.parametrize("modes", [1, 3, 5, 15])
def test_halving_dt_changes_table1_peaks_below_0p1_percent(modes):
    # converged at dt = 3.125e-4 s (16 x finer than the paper's): halving it moves every peak by
    # < 0.1 %.  Displacements, forces and moments are converged already at 2.5e-3 s; the peak
    # accelerations of the higher modes (sampled maxima of a fast signal) need the finer step.
    def p(dt):
        return simulate(LOU_ZENG_2007_CAR, LOU_ZENG_2007_BRIDGE, 27.78,
                        solver=SolverSettings(dt=dt, modes=modes), check_resolution=False).peaks()
    a, b = p(3.125e-4), p(1.5625e-4)
    for k in METRICS:  # the Table 1 peaks (deck_acc_at is a position that jumps between sections)
        assert abs(a[k] / b[k] - 1) < 1e-3, (k, a[k], b[k])


@pytest.mark.parametrize("method", ["wilson-theta", "newmark"])
def test_observed_order_is_two(method):
    """Section 4 sprung mass (smooth, entry at t = 0 on the grid): max-norm error of the modal
    amplitude and the sprung-mass displacement over 0 <= t <= 0.5 s against solve_ivp, for
    dt = 0.5/N; the slope of log(error) against log(dt) is the observed order."""
    car = LOU_ZENG_2007_SECTION4_CAR
    errs, dts = [], []
    for N in (100, 200, 400, 800):
        dt = 0.5 / N
        r = simulate(car, LOU_ZENG_2007_SECTION4_BRIDGE, 27.78, solver=SolverSettings(method=method, dt=dt))
        k = int(round(0.5 / dt))
        assert r.t[k] == pytest.approx(0.5)
        z, _, A, _ = sprung_mass_on_beam(r.t[:k + 1], mc=car.mc, k=2 * car.kv, mu=4 * car.mw + 2 * car.mt,
                                         L=30.0, EI=2.87e9 * 2.90, m=2.303e3, v=27.78)
        errs.append(np.abs(r.modal[:k + 1, 0] - A).max() / np.abs(A).max()
                    + np.abs(r.car_displacement()[:k + 1] - z).max() / np.abs(z).max())
        dts.append(dt)
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert 1.9 < slope < 2.1, slope
