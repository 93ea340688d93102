"""Beyond the paper: HSLM trains, dynamic amplification, cancellation, resonance, random track."""

import csv

import numpy as np
import pytest

from conftest import SHARED, PACKAGE_DATA
from vbi_study import Bridge, MovingForces, SolverSettings, simulate
from vbi_study.batch import crossing_peaks
from vbi_study.design import additional_damping, damping_ratio_table_6_6, resonance_speeds
from vbi_study.track import RandomProfile, TrackSpectrum
from vbi_study.trains import hslm_a, hslm_a_axles

L, E, I, m = 20.0, 2.943e10, 3.81, 3.4088e4


def hslm_rows():
    path = SHARED / "hslm-a.csv" if (SHARED / "hslm-a.csv").exists() else PACKAGE_DATA / "hslm-a.csv"
    return list(csv.DictReader(line for line in path.open() if not line.startswith("#")))


@pytest.mark.parametrize("row", hslm_rows(), ids=lambda r: r["train"])
def test_hslm_axles_reproduce_the_check_columns(row):
    x, P = hslm_a_axles(row["train"])
    assert len(x) == int(row["axles"]) == 14 + 2 * int(row["N"])
    assert list(x[:4]) == [0.0, 3.0, 14.0, 17.0]
    assert x[-1] == float(row["last_axle_m"])
    assert [x[4], x[5], x[6], x[7]] == [float(row[f"axle{k}_m"]) for k in (5, 6, 7, 8)]
    assert P == float(row["P_kN"]) * 1e3
    assert np.all(np.diff(x) > 0)


def test_unknown_hslm_train():
    with pytest.raises(ValueError, match="unknown HSLM-A train 'A11'"):
        hslm_a("A11")


def one_mode_daf(alpha, P=1e5):
    """Frýba's one-mode closed form, undamped: DAF = max y(t) / (P L^3 / 48 EI)."""
    w1 = (np.pi / L) ** 2 * np.sqrt(E * I / m)
    v = 2 * (w1 / 2 / np.pi) * L * alpha
    Om = np.pi * v / L
    t = np.linspace(0, L / v, 400001)
    y = 2 * P / (m * L) / (w1**2 - Om**2) * (np.sin(Om * t) - Om / w1 * np.sin(w1 * t))
    return v, y.max() / (P * L**3 / (48 * E * I))


@pytest.mark.parametrize("alpha", [0.1, 0.3, 0.5])
def test_dynamic_amplification_of_a_single_force_matches_one_mode_closed_form(alpha):
    v, daf = one_mode_daf(alpha)
    bridge = Bridge(span=L, E=E, I=I, mass=m)
    p = simulate(MovingForces((0.0,), (1e5,)), bridge, v, solver=SolverSettings(dt=2e-5, modes=1),
                 check_resolution=False).peaks()
    assert p["bridge_mid_disp_static"] == pytest.approx(1e5 * L**3 / (48 * E * I), rel=1e-9)
    assert abs(p["daf_disp"] / daf - 1) < 1e-4


@pytest.mark.parametrize("i", [2, 3, 4])
def test_no_free_vibration_after_crossing_at_cancellation_speed(i):
    bridge = Bridge(span=L, E=E, I=I, mass=m)
    n0 = bridge.natural_frequencies(1)[0]
    w1 = 2 * np.pi * n0

    def residual(v):
        r = simulate(MovingForces((0.0,), (1e5,)), bridge, v,
                     solver=SolverSettings(dt=2e-5, modes=1, tail=0.5), check_resolution=False)
        tail = r.t > L / v + 1e-9
        amp = np.hypot(r.modal[tail, 0], r.qd[tail, 0] / w1).max()
        return amp / np.abs(r.modal[~tail, 0]).max()

    v_c = 2 * n0 * L / (2 * i - 1)
    assert residual(v_c) < 2e-3
    assert residual(0.8 * v_c) > 0.05  # away from it the beam keeps vibrating


def test_hslm_train_peaks_within_one_step_of_predicted_resonance():
    # 15 m span, first frequency 6 Hz, one mode, 1 % damping: A1 (D = 18 m) resonates at
    # v = n0 D / i; i = 2 gives 54 m/s
    span, mass = 15.0, 15000.0
    EI = mass * (2 * 6.0 * span**2 / np.pi) ** 2
    bridge = Bridge(span=span, E=EI, I=1.0, mass=mass, damping_ratio=0.01)
    n0 = bridge.natural_frequencies(1)[0]
    assert n0 == pytest.approx(6.0)
    (_, v1), (_, v2) = resonance_speeds(n0, 18.0, 120.0, orders=(1, 2))
    assert v2 == pytest.approx(54.0)
    step = 0.5
    speeds = np.arange(46.0, 62.0 + 1e-9, step)
    runs = [(bridge, float(v), 0.0, None, None) for v in speeds]
    peaks = crossing_peaks(hslm_a("A1"), runs, SolverSettings(dt=0.002, modes=1))
    acc = peaks[:, 5]
    v_peak = speeds[np.argmax(acc)]
    assert abs(v_peak - v2) <= step
    assert acc.max() > 2 * acc[0]  # a real resonance, not a drift


def test_table_6_6_and_additional_damping():
    assert damping_ratio_table_6_6(15.0, "prestressed") == pytest.approx(0.0135)
    assert damping_ratio_table_6_6(40.0, "steel") == pytest.approx(0.005)  # held at the 20 m value
    assert damping_ratio_table_6_6(10.0, "reinforced") == pytest.approx(0.022)
    # EN 1991-2 6.4.6.3.1 as quoted in shared/reference/eurocode-dynamics.md:
    # d_zeta = (0.0187 L - 0.00064 L^2) / (1 - 0.0441 L - 0.0044 L^2 + 0.000255 L^3) [%], by hand:
    #   L = 5:  (0.0935 - 0.016) / (1 - 0.2205 - 0.11 + 0.031875)  = 0.0775 / 0.701375 = 0.110497 %
    #   L = 10: (0.187 - 0.064) / (1 - 0.441 - 0.44 + 0.255)       = 0.123 / 0.374     = 0.328877 %
    #   L = 20: (0.374 - 0.256) / (1 - 0.882 - 1.76 + 2.04)         = 0.118 / 0.398     = 0.296482 %
    assert additional_damping(5.0) == pytest.approx(0.110497e-2, rel=1e-5)
    assert additional_damping(10.0) == pytest.approx(0.328877e-2, rel=1e-5)
    assert additional_damping(20.0) == pytest.approx(0.296482e-2, rel=1e-5)
    assert additional_damping(30.0) == 0.0
    with pytest.raises(ValueError, match="bridge.type"):
        damping_ratio_table_6_6(10.0, "timber")


FRA4 = TrackSpectrum("fra", 4)


def test_spectrum_constants_against_hand_computed_values():
    """Values of the PSDs computed by hand from the formulas and constants quoted in
    shared/reference/eurocode-dynamics.md (FRA: S = k A_v Oc^2 / (O^2 (O^2 + Oc^2)), k = 0.25,
    Oc = 0.8245 rad/m, A_v in cm^2 rad/m; German (ORE B176): S = A_v Oc^2 / ((O^2 + Or^2)(O^2 + Oc^2)),
    Oc = 0.8246, Or = 0.0206 rad/m, A_v in m rad)."""
    # FRA 4, O = 1 rad/m: 0.25 * 0.5376e-4 m^2 = 1.344e-5; Oc^2 = 0.67980025;
    #   1.344e-5 * 0.67980025 / (1 * 1.67980025) = 9.1365154e-6 / 1.67980025 = 5.439049e-6
    assert FRA4(1.0) == pytest.approx(5.439049e-6, rel=1e-6)
    # FRA 6, O = 0.5: 0.25 * 0.0339e-4 * 0.67980025 / (0.25 * 0.92980025) = 2.478514e-6
    assert TrackSpectrum("fra", 6)(0.5) == pytest.approx(2.478514e-6, rel=1e-6)
    # German low, O = 1: 4.032e-7 * 0.67996516 / (1.00042436 * 1.67996516)
    #   = 2.7416195e-7 / 1.6806781 = 1.631258e-7
    assert TrackSpectrum("german-low")(1.0) == pytest.approx(1.631258e-7, rel=1e-6)
    # German high, O = 0.1: 1.080e-6 * 0.67996516 / (0.01042436 * 0.68996516) = 1.021019e-4
    assert TrackSpectrum("german-high")(0.1) == pytest.approx(1.021019e-4, rel=1e-6)


def test_fra_variance_against_closed_form_integral():
    """Oc^2 / (O^2 (O^2 + Oc^2)) = 1/O^2 - 1/(O^2 + Oc^2), so over [O1, O2]
    var = k A_v [(1/O1 - 1/O2) - (atan(O2/Oc) - atan(O1/Oc)) / Oc].  FRA 4, band 1.524-50 m:
    O1 = 2 pi / 50 = 0.1256637, O2 = 2 pi / 1.524 = 4.1228250; 1/O1 - 1/O2 = 7.7151950;
    atan(O2/Oc) - atan(O1/Oc) = 1.3734159 - 0.1512480 = 1.2221679, / 0.8245 = 1.4823140;
    var = 1.344e-5 * (7.7151950 - 1.4823140) = 8.376992e-5 m^2."""
    assert FRA4.variance((1.524, 50.0)) == pytest.approx(8.376992e-5, rel=1e-6)


def test_random_profile_variance_matches_spectrum_integral():
    band = (1.524, 50.0)
    prof = RandomProfile(FRA4, band, components=2000, seed=3)
    assert prof.target_variance == pytest.approx(FRA4.variance(band), rel=2e-3)
    coarse = RandomProfile(FRA4, band, components=400, seed=3)
    period = 2 * np.pi / (coarse.omega[1] - coarse.omega[0])  # the sum repeats after one period
    x = np.arange(0.0, period, 0.1)
    r = coarse.evaluate(x)[0]
    assert r.var() == pytest.approx(coarse.target_variance, rel=5e-3)
    assert coarse.target_variance == pytest.approx(FRA4.variance(band), rel=5e-3)


def test_random_profile_psd_estimate_within_its_scatter():
    from scipy.signal import welch

    band = (2.0, 40.0)
    prof = RandomProfile(TrackSpectrum("german-high"), band, components=1500, seed=11)
    dx = 0.25
    x = np.arange(0.0, 40000.0, dx)
    r = prof.evaluate(x)[0]
    nper = 1024
    f, G = welch(r, fs=1 / dx, nperseg=nper)  # one-sided, per cycle/m
    omega, S_est = 2 * np.pi * f, G / (2 * np.pi)
    segments = 2 * len(x) // nper - 1
    inside = (omega > 2 * np.pi / band[1] * 1.3) & (omega < 2 * np.pi / band[0] / 1.3)
    ratio = S_est[inside] / prof.spectrum(omega[inside])
    sigma = 1 / np.sqrt(segments / 2)  # Welch relative scatter (50 % overlap)
    assert abs(np.mean(ratio) - 1) < 3 * sigma / np.sqrt(inside.sum()) + 0.02
    assert np.mean(np.abs(ratio - 1) < 3 * sigma) > 0.95


def test_random_profile_is_reproducible_and_derivatives_consistent():
    a = RandomProfile(FRA4, (1.524, 100.0), components=300, seed=7)
    b = RandomProfile(FRA4, (1.524, 100.0), components=300, seed=7)
    c = RandomProfile(FRA4, (1.524, 100.0), components=300, seed=8)
    x = np.linspace(0, 50, 2001)
    assert np.array_equal(a.evaluate(x)[0], b.evaluate(x)[0])
    assert not np.allclose(a.evaluate(x)[0], c.evaluate(x)[0])
    r, r1, r2 = a.evaluate(x)
    h = x[1] - x[0]
    np.testing.assert_allclose(np.gradient(r, h)[5:-5], r1[5:-5], atol=2e-3 * np.abs(r1).max())
    np.testing.assert_allclose(np.gradient(r1, h)[5:-5], r2[5:-5], atol=2e-2 * np.abs(r2).max())


def test_band_outside_spectrum_range_is_rejected():
    with pytest.raises(ValueError, match="outside the fra spectrum's range"):
        RandomProfile(FRA4, (0.5, 100.0))
    with pytest.raises(ValueError, match="FRA class"):
        TrackSpectrum("fra", 7)
