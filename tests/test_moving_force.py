"""A moving constant force against Frýba's closed-form modal solution."""

import numpy as np
import pytest

from closed_forms import fryba_midspan_deflection, rayleigh_zetas
from vbi_study import Bridge, MovingForces, SolverSettings, simulate

L, E, I, m, P, V = 20.0, 2.943e10, 3.81, 3.4088e4, 56407.5, 27.78


@pytest.mark.parametrize("method", ["wilson-theta", "newmark"])
@pytest.mark.parametrize("zeta", [0.0, 0.025])
@pytest.mark.parametrize("modes", [1, 3])
def test_peak_midspan_deflection_matches_fryba(method, zeta, modes):
    # dt = 1e-4 s (10 800 steps over the crossing): 1e-4 relative on the peak
    bridge = Bridge(span=L, E=E, I=I, mass=m, damping_ratio=zeta)
    r = simulate(MovingForces((0.0,), (P,)), bridge, V,
                 solver=SolverSettings(method=method, dt=1e-4, modes=modes), check_resolution=False)
    zetas = rayleigh_zetas(L, E * I, m, zeta, modes)
    exact = fryba_midspan_deflection(r.t, P, V, L, E * I, m, zetas, modes)
    w = r.t <= L / V
    peak = r.deflection()[w].max()
    assert abs(peak / exact[w].max() - 1) <= 1e-4
    # and the whole history, relative to the peak
    assert np.max(np.abs(r.deflection()[w] - exact[w])) / exact[w].max() < 5e-4


def test_static_limit_of_slow_force():
    # a crawling force gives the static midspan deflection P L^3 / (48 EI) when at midspan
    bridge = Bridge(span=L, E=E, I=I, mass=m, damping_ratio=0.05)
    r = simulate(MovingForces((0.0,), (P,)), bridge, 0.5, solver=SolverSettings(dt=0.01, modes=15),
                 check_resolution=False)
    assert abs(r.deflection().max() / (P * L**3 / (48 * E * I)) - 1) < 2e-3
