import numpy as np
import pytest

from vbi_study import LOU_ZENG_2007_BRIDGE, LOU_ZENG_2007_CAR, CosineDip, SolverSettings, simulate

# closed form for the paper's beam: omega_1 = (pi / L)^2 sqrt(EI / m), damping 2.5 % on modes 1-2;
# under Rayleigh damping every higher mode decays faster than mode 1 (zeta_j omega_j grows with j)
OMEGA1 = (np.pi / 20.0) ** 2 * np.sqrt(2.943e10 * 3.81 / 3.4088e4)  # 44.7 rad/s
SIGMA1 = 0.025 * OMEGA1  # decay rate of mode 1 [1/s]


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
    # bounded: the 50-mode midspan deflection stays within 2 % of the 5-mode one
    assert abs(r.deflection().max() / ref.deflection().max() - 1) < 0.02
    # and the free vibration decays at least as fast as the physical damping of mode 1 says: the
    # largest |A_j| in the last 0.5 s of the 2 s tail is below exp(-sigma_1 * 1 s) = 0.327 times the
    # largest in the first 0.5 s after the crossing (windows 1 s apart, each longer than a period of
    # mode 1).  Observed: at most 0.18 (mode 1).  An unstable integrator (Wilson theta = 1, tried
    # once) fails this.
    tc = r.crossing_time
    early = np.abs(r.modal[(r.t > tc) & (r.t <= tc + 0.5)]).max(axis=0)
    late = np.abs(r.modal[r.t > r.t[-1] - 0.5]).max(axis=0)
    excited = early > 1e-9 * early.max()
    assert excited.sum() >= 10
    assert np.all(late[excited] <= np.exp(-SIGMA1 * 1.0) * early[excited]), (late / early).max()
