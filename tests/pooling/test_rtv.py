"""RTV + ILP against brute force on small cases, the optimal matching at capacity 1, and rejected violations."""

import itertools

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from codrive_cli.dispatch.base import DispatchContext
from codrive_cli.dispatch.rules import OptimalAssignment
from codrive_cli.pooling.insertion import insert_riders
from codrive_cli.pooling.rtv import RtvParams, assign_rtv
from codrive_cli.service.feasibility import evaluate_schedule
from codrive_cli.service.model import FleetSchedules, Riders, ServiceConstraints, VehicleState, encode
from codrive_cli.service.travel import euclidean_times


def world(vehicle_xy, origin_xy, dest_xy, constraints, t_request=None, speed=1.0):
    """Locations: vehicles, then origins, then destinations; Euclidean times at `speed`."""
    xy = np.vstack([vehicle_xy, origin_xy, dest_xy]).astype(float)
    T = euclidean_times(xy, xy, speed)
    V, R = len(vehicle_xy), len(origin_xy)
    riders = Riders.build(V + np.arange(R), V + R + np.arange(R), np.zeros(R) if t_request is None else t_request,
                          T, constraints)
    vehicles = [VehicleState(v, 0.0, 0) for v in range(V)]
    return T, riders, vehicles


def orderings(rs):
    """Every stop order of riders rs with each pickup before its drop-off."""
    stops = [(r, k) for r in rs for k in (0, 1)]
    for perm in itertools.permutations(stops):
        if all(perm.index((r, 0)) < perm.index((r, 1)) for r in rs):
            yield list(perm)


def brute_force(T, riders, vehicles, c, penalty, max_per_vehicle):
    """Minimum total delay + penalty over every assignment of riders to vehicles (or none) and every order."""
    R, V = len(riders), len(vehicles)
    best = np.inf
    for owner in itertools.product(range(-1, V), repeat=R):
        total = penalty * owner.count(-1)
        for v in range(V):
            rs = [r for r in range(R) if owner[r] == v]
            if len(rs) > max_per_vehicle:
                total = np.inf
                break
            if rs:
                total += min((evaluate_schedule(o, vehicles[v], riders, T, c).delay_s for o in orderings(rs)),
                             default=np.inf)
        best = min(best, total)
    return best


def solve(T, riders, vehicles, c, params=RtvParams()):
    fleet = FleetSchedules.build(vehicles, [[] for _ in vehicles], 0)
    return assign_rtv(fleet, riders, np.arange(len(riders)), T, c, now=0.0, params=params)


def test_hand_made_pooled_case_matches_brute_force():
    # two riders leave together near vehicle 0 for the same place; the third is next to vehicle 1
    c = ServiceConstraints(capacity=2, max_wait_s=60, max_detour_ratio=1.5, max_delay_s=60)
    T, riders, vehicles = world([[0, 0], [100, 0]], [[2, 0], [4, 0], [98, 0]], [[50, 0], [52, 0], [60, 0]], c)
    result = solve(T, riders, vehicles, c)
    assert result.vehicle.tolist() == [0, 0, 1]  # riders 0 and 1 share vehicle 0
    expected = brute_force(T, riders, vehicles, c, RtvParams().unassigned_penalty_s, 2)
    assert result.stats["objective"] == pytest.approx(expected)
    achieved = sum(evaluate_schedule(result.schedules.stops[v, :result.schedules.length[v]], vehicles[v], riders,
                                     T, c).delay_s for v in range(2))
    assert achieved == pytest.approx(expected)


@pytest.mark.parametrize("seed", range(12))
def test_random_three_riders_two_vehicles_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    c = ServiceConstraints(capacity=2, max_wait_s=80, max_detour_ratio=1.6, max_delay_s=50)
    T, riders, vehicles = world(rng.uniform(0, 100, (2, 2)), rng.uniform(0, 100, (3, 2)),
                                rng.uniform(0, 100, (3, 2)), c)
    params = RtvParams(unassigned_penalty_s=1000.0)
    result = solve(T, riders, vehicles, c, params)
    assert result.stats["objective"] == pytest.approx(brute_force(T, riders, vehicles, c, 1000.0, 2))


@pytest.mark.parametrize("shape", [(5, 5), (4, 7), (7, 4)])
def test_capacity_one_is_the_optimal_matching(shape):
    rng = np.random.default_rng(sum(shape))
    F, U = shape
    c = ServiceConstraints(capacity=1, max_wait_s=1e6, max_detour_ratio=1.0, max_delay_s=0.0)
    T, riders, vehicles = world(rng.uniform(0, 500, (F, 2)), rng.uniform(0, 500, (U, 2)),
                                rng.uniform(0, 500, (U, 2)), c)
    result = solve(T, riders, vehicles, c, RtvParams(max_candidates=U, max_vehicles_per_rider=F))
    pickup = T[:F, F:F + U]
    rows, cols = linear_sum_assignment(pickup)
    chosen = [(v, r) for r, v in enumerate(result.vehicle) if v >= 0]
    assert len(chosen) == min(F, U)
    assert sum(pickup[v, r] for v, r in chosen) == pytest.approx(pickup[rows, cols].sum())
    # and the episode's `optimal` policy on the same distances (1 m/s: metres = seconds) picks the same total
    ctx = DispatchContext(t=0.0, free_ids=np.arange(F), free_xy=np.zeros((F, 2)), free_idle_s=np.zeros(F),
                          request_ids=np.arange(U), request_xy=np.zeros((U, 2)), request_wait_s=np.zeros(U),
                          distance=pickup, distance_kind="road", max_wait_s=1e6, world=None)
    optimal = OptimalAssignment().decide(ctx).pairs
    assert sum(pickup[v, r] for v, r in chosen) == pytest.approx(sum(pickup[v, r] for v, r in optimal))


def violation_cases():
    """(name, T, riders, fleet, constraints): one new rider (the last) that no vehicle may legally take."""
    cases = []
    # full: capacity 2, two riders on board heading to x=100; the new rider at x=10 must be picked by t=20
    c = ServiceConstraints(capacity=2, max_wait_s=20, max_detour_ratio=3, max_delay_s=500)
    xy = np.array([[0, 0], [100, 0], [10, 0], [30, 0]], float)
    T = euclidean_times(xy, xy, 1.0)
    riders = Riders.build([0, 0, 2], [1, 1, 3], [0, 0, 0], T, c, picked_at=[0, 0, np.nan])
    fleet = FleetSchedules.build([VehicleState(0, 0.0, 2)], [encode([(0, 1), (1, 1)])], 0)
    cases.append(("capacity", T, riders, fleet, c))
    # detour: one on board 0 -> 100 (direct 100, at most 110); the new rider at (0, 30) would cost 60 m more
    c = ServiceConstraints(capacity=4, max_wait_s=100, max_detour_ratio=1.1, max_delay_s=500)
    xy = np.array([[0, 0], [100, 0], [0, 30], [100, 30]], float)
    T = euclidean_times(xy, xy, 1.0)
    riders = Riders.build([0, 2], [1, 3], [0, 0], T, c, picked_at=[0, np.nan])
    fleet = FleetSchedules.build([VehicleState(0, 0.0, 1)], [encode([(0, 1)])], 0)
    cases.append(("detour", T, riders, fleet, c))
    # max wait: an idle vehicle 200 m away, max_wait_s 100 at 1 m/s
    c = ServiceConstraints(capacity=4, max_wait_s=100, max_detour_ratio=2, max_delay_s=500)
    xy = np.array([[0, 0], [200, 0], [250, 0]], float)
    T = euclidean_times(xy, xy, 1.0)
    riders = Riders.build([1], [2], [0], T, c)
    fleet = FleetSchedules.build([VehicleState(0, 0.0, 0)], [[]], 0)
    cases.append(("max_wait", T, riders, fleet, c))
    return cases


@pytest.mark.parametrize("case", violation_cases(), ids=lambda case: case[0])
@pytest.mark.parametrize("method", ["insertion", "rtv"])
def test_every_dispatcher_rejects_violations(case, method):
    name, T, riders, fleet, c = case
    new = np.array([len(riders) - 1])
    if method == "rtv":
        result = assign_rtv(fleet, riders, new, T, c, now=0.0)
    else:
        result = insert_riders(fleet, riders, new, T, c)
    assert result.vehicle.tolist() == [-1]
    np.testing.assert_array_equal(result.schedules.stops[:, :fleet.stops.shape[1]], fleet.stops)
    # and the relaxed constraint lets it through, so the case tests that one constraint
    relaxed = {"capacity": dict(capacity=3), "detour": dict(max_detour_ratio=3.0),
               "max_wait": dict(max_wait_s=300.0)}[name]
    c2 = ServiceConstraints(**{**c.__dict__, **relaxed})
    r2 = Riders.build(riders.origin, riders.destination, riders.t_request, T, c2, picked_at=riders.picked_at)
    result = assign_rtv(fleet, r2, new, T, c2, now=0.0) if method == "rtv" else insert_riders(fleet, r2, new, T, c2)
    assert result.vehicle.tolist() == [0]
