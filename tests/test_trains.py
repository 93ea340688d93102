import numpy as np
import pytest

from vbi_study import (LOU_ZENG_2007_BRIDGE, LOU_ZENG_2007_CAR, MovingForces, SolverSettings, Train,
                       simulate)

S = SolverSettings(modes=5, dt=0.002)


def test_one_car_train_equals_single_car():
    a = simulate(LOU_ZENG_2007_CAR, LOU_ZENG_2007_BRIDGE, 27.78, solver=S, check_resolution=False)
    b = simulate(Train((LOU_ZENG_2007_CAR,)), LOU_ZENG_2007_BRIDGE, 27.78, solver=S, check_resolution=False)
    np.testing.assert_allclose(b.q, a.q, rtol=0, atol=1e-15 * np.abs(a.q).max())
    np.testing.assert_allclose(b.contact, a.contact, rtol=1e-14)


@pytest.mark.parametrize("method", ["wilson-theta", "newmark"])
def test_train_of_forces_is_sum_of_single_forces(method):
    loads = (1.7e5, 1.7e5, 1.5e5, 1.2e5)
    gap = 5.0
    train = Train((MovingForces((0.0, 3.0), loads[:2]), MovingForces((0.0, 3.0), loads[2:])), gaps=gap)
    s = SolverSettings(method=method, modes=5, dt=0.002, tail=0.5)
    total = simulate(train, LOU_ZENG_2007_BRIDGE, 40.0, solver=s, check_resolution=False)
    pos = (0.0, 3.0, 3.0 + gap, 6.0 + gap)
    summed = np.zeros_like(total.q)
    for x0, p in zip(pos, loads):
        # each force alone at its place in the train (weightless markers keep the time window)
        single = MovingForces((0.0, x0, pos[-1]), (0.0, p, 0.0))
        summed += simulate(single, LOU_ZENG_2007_BRIDGE, 40.0, solver=s, check_resolution=False).q
    np.testing.assert_allclose(total.q, summed, rtol=0, atol=1e-13 * np.abs(summed).max())


def test_single_force_entering_later_is_a_time_shift_newmark():
    # Newmark evaluates loads at t + dt, so an axle entering on a step is an exact time shift
    dt = 0.0025  # v dt = 0.1 m
    s = SolverSettings(method="newmark", modes=5, dt=dt, tail=1.0)
    late = simulate(MovingForces((0.0, 3.0), (0.0, 1e5)), LOU_ZENG_2007_BRIDGE, 40.0, solver=s,
                    check_resolution=False)
    first = simulate(MovingForces((0.0,), (1e5,)), LOU_ZENG_2007_BRIDGE, 40.0, solver=s,
                     check_resolution=False)
    k = 30
    n = len(late.t) - k
    np.testing.assert_allclose(late.q[k:], first.q[:n], rtol=0, atol=1e-13 * np.abs(first.q).max())
    assert np.all(late.q[:k] == 0.0)


def test_twenty_car_train_first_car_matches_single_car_until_second_enters():
    gap = 3.0
    train = Train((LOU_ZENG_2007_CAR,) * 20, gaps=gap)
    s = SolverSettings(modes=5, dt=0.005)
    r = simulate(train, LOU_ZENG_2007_BRIDGE, 27.78, solver=s, check_resolution=False)
    single = simulate(LOU_ZENG_2007_CAR, LOU_ZENG_2007_BRIDGE, 27.78, solver=SolverSettings(modes=5, dt=0.005, tail=5),
                      check_resolution=False)
    assert r.n_cars == 20 and r.contact.shape[1] == 80
    length = LOU_ZENG_2007_CAR.axle_offsets.max()
    t_second = (length + gap) / 27.78  # second car's leading axle reaches the span
    k = np.searchsorted(r.t, t_second) - 1
    np.testing.assert_allclose(r.car_displacement(0)[:k], single.car_displacement()[:k], rtol=0, atol=1e-15)
    np.testing.assert_allclose(r.deflection()[:k], single.deflection()[:k], rtol=0, atol=1e-15)
    assert np.abs(r.deflection()[k + 20] - single.deflection()[k + 20]) > 1e-6
    # crossing window covers the whole train
    assert r.crossing_time == pytest.approx((20.0 + 20 * length + 19 * gap) / 27.78)
