"""Lou & Zeng (2007) Tables 1 and 2 (the printed values, transcribed in shared/reference/).

The Newton–Euler comparison of the full car lives in ``test_newton_euler.py``.
"""

import pytest

from vbi_study import LOU_ZENG_2007_BRIDGE, LOU_ZENG_2007_CAR, CosineDip, SolverSettings, simulate

V = 27.78
TABLE2_LENGTHS = ("0.5", "1.0", "1.5", "3.0", "7.0", "8.5", "10.0", "12.0")

# Largest |computed / printed - 1| over n = 1, 3, 5, 15 at the paper's settings (Wilson-theta 1.4,
# dt = 0.005 s), observed, and the tolerance (margin about 1.2-1.3x).  The printed values carry 4
# significant digits (rounding alone is up to 2.5e-4); the rest is the time discretisation at
# dt = 0.005 s and the time level at which the loads enter, which the paper does not state.  The
# midspan acceleration is the most sensitive to both (largest at n = 3: -2.59 %).
TABLE1_TOL = {
    "car_disp_max": 8e-4,           # observed 6.2e-4 (n = 3)
    "car_acc_max": 1e-3,            # observed 7.5e-4 (n = 1)
    "contact_force_w1_min": 1.5e-3,  # observed 1.21e-3 (n = 1)
    "contact_force_w1_max": 1.5e-3,  # observed 1.15e-3 (n = 1)
    "bridge_mid_disp_max": 1e-3,    # observed 7.3e-4 (n = 1)
    "bridge_mid_acc_max": 0.032,    # observed 2.59e-2 (n = 3)
    "bridge_mid_moment_max": 8e-4,  # observed 6.5e-4 (n = 15)
}


def peaks(modes, dt=0.005, irregularity=None):
    return simulate(LOU_ZENG_2007_CAR, LOU_ZENG_2007_BRIDGE, V, irregularity=irregularity,
                    solver=SolverSettings(dt=dt, modes=modes), check_resolution=False).peaks()


@pytest.mark.parametrize("modes", [1, 3, 5, 15])
def test_table1_with_paper_settings(modes, table1):
    p = peaks(modes)
    for metric, cols in table1.items():
        assert abs(p[metric] / cols[str(modes)] - 1) <= TABLE1_TOL[metric], (metric, p[metric], cols[str(modes)])


def test_table2_smooth_column_with_paper_settings(table2):
    """The smooth column of Table 2 is the Table 1 case (n = 1): the solver against its printed
    values (observed: 1.4 % on the midspan acceleration, printed 0.108 with 3 digits, otherwise
    as in Table 1)."""
    p = peaks(1)
    for metric, cols in table2.items():
        assert abs(p[metric] / cols["smooth"] - 1) <= TABLE1_TOL[metric], (metric, p[metric], cols["smooth"])


def test_table2_covers_the_eight_printed_dip_lengths(table2):
    for metric, cols in table2.items():
        assert set(cols) == {*TABLE2_LENGTHS, "smooth"}, metric


# dt = 6.25e-5 s against dt = 3.125e-5 s, largest relative change over the seven peaks, observed:
# 1.2e-4 (0.5 m), 2.5e-4 (1.0 m), 1.3e-4 (1.5 m), 4.7e-5 (3 m), 5e-6 (7-12 m).  The dip's r''
# jumps at its ends, so the peak accelerations converge slower than dt^2 for the short dips (at
# dt = 1.25e-4 s the 0.5 m dip still moves 2.8e-3, which this tolerance would fail).
TABLE2_CONVERGED_TOL = 3.5e-4


@pytest.mark.parametrize("la", TABLE2_LENGTHS)
def test_table2_converged_dt_is_converged(la):
    """The converged Table 2 study (studies/paper-table2-converged.yaml) uses dt = 6.25e-5 s:
    halving it changes every peak of every printed dip length by less than the tolerance."""
    dip = CosineDip(depth=1e-3, length=float(la), position=10.0)
    fine, finer = peaks(1, 6.25e-5, dip), peaks(1, 3.125e-5, dip)
    worst = max(abs(fine[k] / finer[k] - 1) for k in fine if k in TABLE1_TOL)
    assert worst <= TABLE2_CONVERGED_TOL, worst
