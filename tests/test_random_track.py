"""Random track (issue 8): start in equilibrium on an approach, one profile along the whole path,
lift-off flagged, the batch path equal to simulate, cost-free approach steps."""

import math

import numpy as np
import pytest

from vbi_study import (LOU_ZENG_2007_BRIDGE, LOU_ZENG_2007_CAR, CosineDip, ModelValidityWarning,
                       ResolutionWarning, SolverSettings, Train, simulate)
from vbi_study.batch import crossing_peaks
from vbi_study.response import ALL_METRICS
from vbi_study.simulation import default_approach, path_extent, plan_run
from vbi_study.track import RandomProfile, TrackSpectrum

CAR = LOU_ZENG_2007_CAR
BRIDGE = LOU_ZENG_2007_BRIDGE
FRA4 = TrackSpectrum("fra", 4)
BAND = (1.524, 100.0)
S = SolverSettings(dt=0.002, modes=5, tail="auto")


def profile(seed, components=500):
    return RandomProfile(FRA4, BAND, components, seed)


def test_default_approach_is_the_closed_form_decay_length():
    # With L1 = L2 the paper car's bounce and pitch decouple (wheelsets held): bounce mass mc on
    # 2 kv, 2 cv decays at zeta w = 2 cv / (2 mc); pitch (Jc on 2 kv L^2, 2 cv L^2) at cv L^2 / Jc.
    bounce = CAR.cv / CAR.mc
    pitch = CAR.cv * CAR.L1**2 / CAR.Jc
    rate = min(bounce, pitch)  # 1.818 1/s (bounce)
    for v in (10.0, 40.0):
        assert default_approach(CAR, v) == pytest.approx(v * math.log(100.0) / rate, rel=1e-12)
    assert default_approach(Train((CAR,) * 3, 3.0), 25.0) == pytest.approx(default_approach(CAR, 25.0), rel=1e-12)


def test_start_is_static_equilibrium_on_the_profile():
    """At the first step the suspension is undeflected: the car body sits on the bogie centres
    yt = (r_front_wheel + r_rear_wheel) / 2 (yc = (L2 yt_rear + L1 yt_front) / (L1 + L2),
    pitch = (yt_front - yt_rear) / (L1 + L2), clockwise positive) and is not accelerated."""
    prof = profile(3)
    r = simulate(CAR, BRIDGE, 30.0, irregularity=prof, solver=S, check_resolution=False)
    assert r.t[0] < 0 and r.t[0] == pytest.approx(-default_approach(CAR, 30.0) / 30.0, abs=S.dt)
    x = r.axle_positions()[0]
    w = np.asarray(prof.evaluate(x)[0])  # the exact sum, not the table
    yt_rear, yt_front = (w[0] + w[1]) / 2, (w[2] + w[3]) / 2
    L1, L2 = CAR.L1, CAR.L2
    scale = np.abs(w).max()
    assert abs(r.q[0, 0] - (L2 * yt_rear + L1 * yt_front) / (L1 + L2)) < 1e-6 * scale
    assert abs(r.q[0, 1] - (yt_front - yt_rear) / (L1 + L2)) < 1e-6 * scale / (L1 + L2)
    assert np.abs(r.qdd[0, :2]).max() < 1e-6 * np.abs(r.qdd[:, 0]).max()
    assert np.all(r.q[0, 2:] == 0.0)  # the bridge at rest


def test_sampled_path_equals_the_exact_sum_along_the_whole_path():
    """The kernel's table of the profile holds the exact spectral sum within 1e-6 of the
    profile's standard deviation from the start of the approach to where the last axle leaves
    (observed 1.4e-7 for r; r' and r'' within 2e-6 and 5e-6 of theirs)."""
    train = Train((CAR,) * 20, 3.0)
    prof = RandomProfile(FRA4, BAND, 2000, 8)
    plan = plan_run(train, BRIDGE, 40.0, 0.0, prof, S, 9.81)
    from vbi_study.simulation import prepared_vehicle

    x0, x1 = path_extent(prepared_vehicle(train, 9.81)[1]["offs"], 40.0, 0.0, plan.timing, S)
    assert x0 < -default_approach(train, 40.0) - 250.0 and x1 > BRIDGE.span + 250.0
    x = np.linspace(x0, x1, 20001)
    exact, table = prof.evaluate(x), plan.irregularity.evaluate(x)
    sig = [prof.std, *(math.sqrt(np.sum((prof.amplitude * prof.omega**d) ** 2) / 2) for d in (1, 2))]
    err = [float(np.abs(e - t).max()) / s for e, t, s in zip(exact, table, sig)]
    assert err[0] < 1e-6 and err[1] < 1e-5 and err[2] < 2e-5, err
    assert plan.irregularity.error_bound < 1e-5 * prof.std  # the a-priori bound h^4/384 sum a W^4


def test_resolution_warning_uses_the_bands_shortest_wavelength():
    # 1.524 m at 40 m/s and dt = 0.002 s: 19 steps per wavelength, no warning (the old sampled
    # path claimed 0.0762 m and 0.952 steps); at dt = 0.005 s: 7.62 steps, warned
    import warnings

    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        simulate(CAR, BRIDGE, 40.0, irregularity=profile(1), solver=SolverSettings(dt=0.002, modes=1))
    assert not [w for w in rec if "wavelength" in str(w.message)]
    with pytest.warns(ResolutionWarning, match=r"wavelength \(1\.524 m at 40 m/s\) in 7\.62 steps"):
        simulate(CAR, BRIDGE, 40.0, irregularity=profile(1), solver=SolverSettings(dt=0.005, modes=1))


def test_lift_off_is_flagged_and_unloading_ratio_is_the_contact_minimum():
    deep = CosineDip(depth=0.02, length=1.0, position=10.0)
    with pytest.warns(ModelValidityWarning, match="lift off"):
        r = simulate(CAR, BRIDGE, 30.0, irregularity=deep, solver=SolverSettings(dt=2e-4, modes=3),
                     check_resolution=False)
    p = r.peaks()
    assert p["contact_force_min"] < 0
    from vbi_study.response import run_flags

    assert run_flags(p) == {"contact_loss": True}
    # the paper car's four static wheel loads are equal (L1 = L2), so max (Q0 - Q)/Q0 is
    # (Q0 - min Q)/Q0 with Q0 = mw g + mt g/2 + mc g/4
    q0 = (CAR.mw + CAR.mt / 2 + CAR.mc / 4) * 9.81
    assert p["unloading_ratio_max"] == pytest.approx((q0 - p["contact_force_min"]) / q0, rel=1e-12)
    smooth = simulate(CAR, BRIDGE, 30.0, solver=SolverSettings(dt=2e-3, modes=3), check_resolution=False).peaks()
    assert run_flags(smooth) == {"contact_loss": False} and 0 < smooth["unloading_ratio_max"] < 0.02


def test_batch_path_equals_simulate_on_random_track():
    """Seeds at one speed share a factorisation and tables are reused across speeds; every run
    still equals simulate(...).peaks() (1e-10), approach and light approach steps included."""
    runs = [(BRIDGE, v, 0.0, profile(seed), None) for v in (22.0, 31.0) for seed in (1, 2)]
    runs.append((BRIDGE, 27.0, 0.3, profile(1), 0.0025, 12.0))  # accelerating, explicit approach
    for method in ("wilson-theta", "newmark"):
        s = SolverSettings(method=method, dt=0.002, modes=3, tail=0.3)
        got = crossing_peaks(CAR, runs, s, extended=True)
        for row, run in zip(got, runs):
            sd = SolverSettings(method=method, dt=run[4] or 0.002, modes=3, tail=0.3)
            ref = simulate(CAR, run[0], run[1], acceleration=run[2], irregularity=run[3], solver=sd,
                           approach=run[5] if len(run) > 5 else None, check_resolution=False).peaks()
            for m, x in zip(ALL_METRICS, row):
                assert x == pytest.approx(ref[m], rel=1e-10, abs=1e-300), (method, m)


@pytest.fixture(scope="module")
def monte_carlo():
    """10 profiles at 10 and 40 m/s with the default approach and with twice it."""
    out = {}
    for v in (10.0, 40.0):
        for mult in (1.0, 2.0):
            runs = [(BRIDGE, v, 0.0, profile(seed), None, mult * default_approach(CAR, v)) for seed in range(10)]
            out[v, mult] = crossing_peaks(CAR, runs, S, extended=True)[:, ALL_METRICS.index("car_acc_max_all")]
    return out


def test_doubling_the_default_approach_changes_monte_carlo_means_below_2_percent(monte_carlo):
    # observed: -0.07 % at 10 m/s and +0.10 % at 40 m/s (margin 20x)
    for v in (10.0, 40.0):
        a, b = monte_carlo[v, 1.0].mean(), monte_carlo[v, 2.0].mean()
        assert abs(b / a - 1) < 0.02, (v, a, b)


def test_no_car_body_peak_is_the_start_up_transient(monte_carlo):
    """Every car-body peak lies in the time the car is on the span (t >= 0, after the first axle
    reaches the bridge), is reached smoothly (no jump when the car meets the bridge) and is the
    same, run by run, with twice the approach (a start-up transient would change it)."""
    for seed in range(4):
        r = simulate(CAR, BRIDGE, 40.0, irregularity=profile(seed), solver=S, check_resolution=False)
        on = (r.t >= r.car_windows[0, 0]) & (r.t <= r.car_windows[0, 1])
        acc = np.abs(r.car_acceleration())
        i = np.flatnonzero(on)[np.argmax(acc[on])]
        assert r.t[i] >= 0.0 and acc[i] == pytest.approx(r.peaks()["car_acc_max"], rel=1e-12)
        a = r.car_acceleration()
        k0 = np.flatnonzero(r.t >= 0)[0]
        jumps = np.abs(np.diff(a))
        assert jumps[k0 - 1] < 3.0 * np.median(jumps[k0 - 50:k0 + 50])  # observed <= 1.3x
    for v in (10.0, 40.0):  # observed: at most 0.9 % per run
        change = np.abs(monte_carlo[v, 2.0] / monte_carlo[v, 1.0] - 1)
        assert change.max() < 0.02, (v, change)


def test_car_body_metric_is_never_the_approach_value():
    """The reported car-body peak is found in the history at a time on the span (t >= 0).  On
    these seeds the approach carries larger car-body accelerations than the span does (random
    track excites the car everywhere), so a window that let the approach in would report a value
    found at t < 0 and fail here."""
    seen_larger_before = 0
    for seed in range(4):
        r = simulate(CAR, BRIDGE, 40.0, irregularity=profile(seed), solver=S, check_resolution=False)
        acc = np.abs(r.car_acceleration())
        p = r.peaks()["car_acc_max"]
        k = np.flatnonzero(acc == p)
        assert k.size and r.t[k[0]] >= 0.0, (seed, r.t[k])
        seen_larger_before += acc[r.t < 0].max() > p
    assert seen_larger_before >= 2  # observed 4 of 4


def test_reference_assembly_equals_kernel_on_random_track():
    """The dense assembly of the same matrices (an algebra check) reads the same profile table,
    approach and start state: 1e-9 on every state history (observed 4e-13)."""
    from vbi_study.reference import simulate_reference

    for method, a in (("wilson-theta", 0.0), ("newmark", 0.8)):
        s = SolverSettings(method=method, dt=0.004, modes=3, tail=0.2)
        fast = simulate(CAR, BRIDGE, 25.0, acceleration=a, irregularity=profile(5), solver=s, check_resolution=False)
        ref = simulate_reference(CAR, BRIDGE, 25.0, acceleration=a, irregularity=profile(5), solver=s)
        assert fast.t[0] < 0 and np.array_equal(fast.t, ref.t)
        for x, y in ((fast.q, ref.q), (fast.qdd, ref.qdd), (fast.contact, ref.contact)):
            assert np.abs(x - y).max() <= 1e-9 * np.abs(y).max()


def test_start_in_equilibrium_without_an_approach_and_from_where_a_profile_starts():
    # approach 0: the car starts at t = 0 in equilibrium on the profile under its wheels
    r = simulate(CAR, BRIDGE, 30.0, irregularity=profile(2), solver=S, approach=0.0, check_resolution=False)
    assert r.t[0] == 0.0 and np.abs(r.qdd[0, :2]).max() < 1e-9 and np.abs(r.q[0, :2]).max() > 1e-4
    # a sampled profile that starts 5 m before the bridge: the default approach starts the leading
    # axle there, not on the zero track before it (no step in r under the leading wheel)
    from vbi_study import SampledProfile

    x = np.linspace(-5.0, 40.0, 451)
    prof = SampledProfile(x, 5e-3 + 1e-3 * np.sin(x))
    r = simulate(CAR, BRIDGE, 30.0, irregularity=prof, solver=S, check_resolution=False)
    assert r.axle_positions()[0, -1] == pytest.approx(-5.0, abs=30.0 * S.dt)
    # an accelerating run's default approach starts at no less than half the speed
    r = simulate(CAR, BRIDGE, 5.0, acceleration=1.0, irregularity=profile(2), solver=S, check_resolution=False)
    assert 2.5 - 1e-9 <= 5.0 + 1.0 * r.t[0] < 5.0


def test_a_table_shorter_than_the_path_is_refused():
    from vbi_study import TabulatedProfile

    xs = np.linspace(0.0, 10.0, 101)
    table = np.stack([1e-3 * np.sin(xs), 1e-3 * np.cos(xs), -1e-3 * np.sin(xs), -1e-3 * np.cos(xs)], axis=1)
    with pytest.raises(ValueError, match="table covers"):
        simulate(CAR, BRIDGE, 30.0, irregularity=TabulatedProfile(0.0, 0.1, table), solver=S)
