"""The compiled kernel against the full-assembly reference implementation: 1e-9 relative."""

import numpy as np
import pytest

from vbi_study import (LOU_ZENG_2007_BRIDGE, LOU_ZENG_2007_CAR, LOU_ZENG_2007_SECTION4_BRIDGE,
                       LOU_ZENG_2007_SECTION4_CAR, CosineDip, MovingForces, SampledProfile,
                       SolverSettings, Train, simulate)
from vbi_study.reference import simulate_reference

PROFILE = SampledProfile(np.linspace(-15, 25, 401), 5e-4 * np.sin(np.linspace(-15, 25, 401) * 1.3))
CASES = {
    "paper-n1": (LOU_ZENG_2007_CAR, LOU_ZENG_2007_BRIDGE, 27.78, 0.0, None, 1),
    "paper-n5-dip": (LOU_ZENG_2007_CAR, LOU_ZENG_2007_BRIDGE, 27.78, 0.0, CosineDip(1e-3, 3.0, 10.0), 5),
    "paper-n15-accel": (LOU_ZENG_2007_CAR, LOU_ZENG_2007_BRIDGE, 20.0, 1.5, PROFILE, 15),
    "section4": (LOU_ZENG_2007_SECTION4_CAR, LOU_ZENG_2007_SECTION4_BRIDGE, 27.78, 0.0, None, 2),
    "train": (Train((LOU_ZENG_2007_CAR, MovingForces((0.0, 2.5), (1e5, 1.2e5)), LOU_ZENG_2007_CAR),
                    gaps=(2.0, 3.0)), LOU_ZENG_2007_BRIDGE, 25.0, -0.5, CosineDip(2e-3, 1.0, 7.0), 4),
}


def rel(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


@pytest.mark.parametrize("method", ["wilson-theta", "newmark"])
@pytest.mark.parametrize("case", CASES)
def test_fast_path_equals_reference(case, method):
    veh, br, v, a, irr, n = CASES[case]
    s = SolverSettings(method=method, modes=n, dt=0.004, tail=0.2)
    fast = simulate(veh, br, v, acceleration=a, irregularity=irr, solver=s, check_resolution=False)
    ref = simulate_reference(veh, br, v, acceleration=a, irregularity=irr, solver=s)
    for i in range(ref.q.shape[1]):
        for x, y in ((fast.q, ref.q), (fast.qd, ref.qd), (fast.qdd, ref.qdd)):
            assert rel(x[:, i], y[:, i]) < 1e-9
    assert rel(fast.contact, ref.contact) < 1e-9
    pf, pr = fast.peaks(), ref.peaks()
    for k in pf:
        if np.isfinite(pr[k]):
            assert abs(pf[k] - pr[k]) <= 1e-9 * abs(pr[k])
    for k, h in fast.histories().items():
        g = ref.histories()[k]
        ok = np.isfinite(g)
        assert rel(h[ok], g[ok]) < 1e-9


@pytest.mark.parametrize("method", ["wilson-theta", "newmark"])
def test_batch_peaks_equal_single_runs(method):
    """The batch path (runs grouped by shared matrices) gives simulate(...).peaks() per run."""
    from vbi_study import Bridge
    from vbi_study.batch import crossing_peaks
    from vbi_study.response import ALL_METRICS, METRICS

    soft = Bridge(span=24.0, E=2.943e10, I=3.0, mass=3.0e4, damping_ratio=0.01)
    runs = []
    for br in (LOU_ZENG_2007_BRIDGE, soft):
        for v in (18.0, 27.78):
            for irr in (None, CosineDip(1e-3, 0.8, 10.0), CosineDip(2e-3, 6.0, 9.0)):
                runs.append((br, v, 0.0, irr, None))
    runs.append((LOU_ZENG_2007_BRIDGE, 30.0, -0.8, CosineDip(1e-3, 2.0, 5.0), 0.002))
    s = SolverSettings(method=method, modes=4, dt=0.004)
    got = crossing_peaks(LOU_ZENG_2007_CAR, runs, s)
    assert got.shape == (len(runs), len(METRICS))
    train = Train((LOU_ZENG_2007_CAR, MovingForces((0.0, 3.0), (1e5, 1e5)), LOU_ZENG_2007_CAR), gaps=3.0)
    for veh in (LOU_ZENG_2007_CAR, train):
        ext = crossing_peaks(veh, runs, s, extended=True)
        for i, (row, (br, v, a, irr, dt)) in enumerate(zip(ext, runs)):
            sd = SolverSettings(method=method, modes=4, dt=dt or 0.004)
            ref = simulate(veh, br, v, acceleration=a, irregularity=irr, solver=sd,
                           check_resolution=False).peaks()
            for m, x in zip(ALL_METRICS, row):
                assert x == pytest.approx(ref[m], rel=1e-10, abs=0), m
            if veh is LOU_ZENG_2007_CAR:
                assert np.array_equal(got[i], row[:len(METRICS)])
    # moving forces: car metrics are NaN, the bridge metrics those of single runs
    forces = MovingForces((0.0, 3.0), (1e5, 1e5))
    f = crossing_peaks(forces, runs[:2], s)
    assert np.all(np.isnan(f[:, :4]))
    for row, (br, v, a, irr, _) in zip(f, runs[:2]):
        ref = simulate(forces, br, v, acceleration=a, irregularity=irr, solver=s, check_resolution=False).peaks()
        for m, x in zip(METRICS[4:], row[4:]):
            assert x == pytest.approx(ref[m], rel=1e-10, abs=0), m
