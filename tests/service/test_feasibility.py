"""Schedule checks on a line world (1 m/s, so travel times equal distances) with known answers."""

import numpy as np
import pytest

from codrive_cli.service.feasibility import best_insertion, evaluate_schedule
from codrive_cli.service.model import DROPOFF, PICKUP, Riders, ServiceConstraints, Stop, VehicleState, decode
from codrive_cli.service.travel import euclidean_times

XS = np.array([0.0, 10.0, 20.0, 12.0, 18.0, 5.0, 30.0])  # location index -> x [m]
T = euclidean_times(np.column_stack([XS, 0 * XS]), np.column_stack([XS, 0 * XS]), 1.0)


def riders(constraints, origin, destination, t_request=None, party=None, picked_at=None):
    n = len(origin)
    return Riders.build(origin, destination, np.zeros(n) if t_request is None else t_request, T, constraints,
                        party=party, picked_at=picked_at)


def test_times_load_and_delay_of_a_pooled_schedule():
    c = ServiceConstraints(capacity=2, max_wait_s=100, max_detour_ratio=3, max_delay_s=100)
    rs = riders(c, origin=[1, 3], destination=[2, 4])
    ev = evaluate_schedule([(0, PICKUP), (1, PICKUP), (1, DROPOFF), (0, DROPOFF)], VehicleState(0, 0.0, 0), rs, T, c)
    assert ev.feasible
    np.testing.assert_allclose(ev.stop_times, [10, 12, 18, 20])
    # rider 0: drop-off 20, direct 10 -> 10 s; rider 1: drop-off 18, direct 6 -> 12 s
    assert ev.delay_s == pytest.approx(22.0) and ev.duration_s == pytest.approx(20.0)


def test_cheapest_insertion_is_the_brute_force_minimum():
    c = ServiceConstraints(capacity=2, max_wait_s=100, max_detour_ratio=3, max_delay_s=100)
    rs = riders(c, origin=[1, 3], destination=[2, 4])
    vehicle = VehicleState(0, 0.0, 0)
    base = [Stop(0, PICKUP), Stop(0, DROPOFF)]
    codes, delay = best_insertion(base, 1, vehicle, rs, T, c)
    assert decode(codes) == (Stop(0, PICKUP), Stop(1, PICKUP), Stop(1, DROPOFF), Stop(0, DROPOFF))
    brute = min(evaluate_schedule(base[:i] + [Stop(1, PICKUP)] + base[i:j] + [Stop(1, DROPOFF)] + base[j:],
                                  vehicle, rs, T, c).delay_s for i in range(3) for j in range(i, 3))
    assert delay == pytest.approx(brute) == pytest.approx(22.0)


def test_full_vehicle_is_rejected():
    c = ServiceConstraints(capacity=1, max_wait_s=100, max_detour_ratio=3, max_delay_s=100)
    # rider 0 on board since t=0 heading to x=20; rider 1 waits at x=12 on the way
    rs = riders(c, origin=[0, 3], destination=[2, 4], picked_at=[0.0, np.nan])
    vehicle = VehicleState(0, 0.0, 1)
    ev = evaluate_schedule([(1, PICKUP), (1, DROPOFF), (0, DROPOFF)], vehicle, rs, T, c)
    assert ev.violation == "capacity"
    codes, _ = best_insertion([(0, DROPOFF)], 1, vehicle, rs, T, c)
    assert decode(codes) == (Stop(0, DROPOFF), Stop(1, PICKUP), Stop(1, DROPOFF))  # only after the drop-off
    big_party = riders(c, origin=[1], destination=[2], party=[2])
    assert evaluate_schedule([(0, PICKUP), (0, DROPOFF)], VehicleState(0, 0.0, 0), big_party, T, c).violation == "capacity"


def test_detour_beyond_the_ratio_or_the_delay_is_rejected():
    for c in (ServiceConstraints(capacity=2, max_wait_s=100, max_detour_ratio=1.2, max_delay_s=100),
              ServiceConstraints(capacity=2, max_wait_s=100, max_detour_ratio=3.0, max_delay_s=2.0)):
        # rider 0 on board at x=10 going to x=20 (direct 10); picking rider 1 at x=5 first costs a 10 m detour
        rs = riders(c, origin=[1, 5], destination=[2, 2], picked_at=[0.0, np.nan])
        vehicle = VehicleState(1, 0.0, 1)
        assert evaluate_schedule([(1, PICKUP), (0, DROPOFF), (1, DROPOFF)], vehicle, rs, T, c).violation == "detour"
        assert evaluate_schedule([(0, DROPOFF)], vehicle, rs, T, c).feasible
        codes, _ = best_insertion([(0, DROPOFF)], 1, vehicle, rs, T, c)
        assert decode(codes)[0] == Stop(0, DROPOFF)


def test_pickup_past_max_wait_is_rejected():
    c = ServiceConstraints(capacity=4, max_wait_s=25, max_detour_ratio=3, max_delay_s=100)
    rs = riders(c, origin=[6, 1], destination=[2, 2], t_request=[0.0, 0.0])
    vehicle = VehicleState(0, 0.0, 0)
    assert evaluate_schedule([(0, PICKUP), (0, DROPOFF)], vehicle, rs, T, c).violation == "max_wait"  # x=30 at t=30
    assert evaluate_schedule([(1, PICKUP), (1, DROPOFF)], vehicle, rs, T, c).feasible
    assert best_insertion([], 0, vehicle, rs, T, c) == (None, np.inf)


def test_dropoff_before_pickup_and_unreachable_legs():
    c = ServiceConstraints(capacity=2)
    rs = riders(c, origin=[1], destination=[2])
    assert evaluate_schedule([(0, DROPOFF), (0, PICKUP)], VehicleState(0, 0.0, 0), rs, T, c).violation == "order"
    blocked = T.copy()
    blocked[0, 1] = np.inf
    assert evaluate_schedule([(0, PICKUP), (0, DROPOFF)], VehicleState(0, 0.0, 0), rs, blocked, c).violation == "unreachable"
