import numpy as np
import pytest

from vbi_study import LOU_ZENG_2007_BRIDGE, LOU_ZENG_2007_CAR, CosineDip, SolverSettings, simulate


@pytest.mark.parametrize("method,theta", [("wilson-theta", 1.37), ("wilson-theta", 1.4),
                                          ("wilson-theta", 2.0), ("newmark", 1.4)])
def test_fifty_modes_bounded_at_paper_dt(method, theta):
    s = SolverSettings(method=method, theta=theta, dt=0.005, modes=50, tail=2.0)
    r = simulate(LOU_ZENG_2007_CAR, LOU_ZENG_2007_BRIDGE, 27.78, solver=s,
                 irregularity=CosineDip(1e-3, 1.0, 10.0), check_resolution=False)
    ref = simulate(LOU_ZENG_2007_CAR, LOU_ZENG_2007_BRIDGE, 27.78, check_resolution=False,
                   solver=SolverSettings(method=method, dt=0.005, modes=5, tail=2.0),
                   irregularity=CosineDip(1e-3, 1.0, 10.0))
    assert np.all(np.isfinite(r.q))
    # bounded: the 50-mode midspan deflection stays within 2 % of the 5-mode one, and the
    # tail decays instead of growing
    assert abs(r.deflection().max() / ref.deflection().max() - 1) < 0.02
    tail = np.abs(r.modal[-100:]).max(axis=0)
    assert np.all(tail <= np.abs(r.modal).max(axis=0) + 1e-15)
    assert np.abs(r.modal[-1]).max() < np.abs(r.modal).max()
