"""Every dispatch policy on small hand-made cases whose right answer is known."""

import numpy as np
import pytest

from codrive_cli.dispatch import DispatchContext, invalid_pairs_reason, make_dispatcher
from codrive_cli.dispatch.rules import POLICIES

INF = np.inf


def context(distance, idle=None, wait=None, free_ids=None, request_ids=None, max_wait=40.0):
    d = np.asarray(distance, float)
    F, U = d.shape
    return DispatchContext(
        t=100.0, free_ids=np.asarray(free_ids if free_ids is not None else np.arange(F)),
        free_xy=np.zeros((F, 2)), free_idle_s=np.asarray(idle if idle is not None else np.zeros(F), float),
        request_ids=np.asarray(request_ids if request_ids is not None else np.arange(U)),
        request_xy=np.zeros((U, 2)), request_wait_s=np.asarray(wait if wait is not None else np.zeros(U), float),
        distance=d, distance_kind="euclidean", max_wait_s=max_wait, world=None)


def decide(name, ctx):
    decision = make_dispatcher(name, None, None).decide(ctx)
    assert invalid_pairs_reason(ctx, decision.pairs) is None
    return sorted(decision.pairs)


# Vehicles 10, 11; requests 20, 21. Greedy-closest takes (10, 20) = 1 first, leaving (11, 21) = 9: total 10.
# The optimum is (10, 21) + (11, 20) = 2 + 3 = 5.
GREEDY_TRAP = [[1.0, 2.0], [3.0, 9.0]]


def test_distance_first_takes_closest_pairs_in_ascending_order():
    ctx = context(GREEDY_TRAP, free_ids=[10, 11], request_ids=[20, 21])
    assert decide("distance_first", ctx) == [(10, 20), (11, 21)]


def test_optimal_minimises_total_distance():
    ctx = context(GREEDY_TRAP, free_ids=[10, 11], request_ids=[20, 21])
    assert decide("optimal", ctx) == [(10, 21), (11, 20)]


def test_optimal_matches_brute_force_on_random_rectangular_cases():
    import itertools

    rng = np.random.default_rng(0)
    for _ in range(20):
        F, U = (int(n) for n in rng.integers(1, 5, size=2))
        d = rng.uniform(1, 100, size=(F, U))
        pairs = decide("optimal", context(d))
        k = min(F, U)
        best = min(sum(d[i, j] for i, j in zip(rows, cols))
                   for rows in itertools.permutations(range(F), k) for cols in itertools.combinations(range(U), k))
        assert len(pairs) == k
        assert sum(d[i, j] for i, j in pairs) == pytest.approx(best)


def test_idle_first_serves_longest_idle_vehicle_first():
    # Vehicle 1 has been idle longest: it takes request 0 (its nearest) although vehicle 0 is closer to it.
    ctx = context([[1.0, 5.0], [2.0, 8.0]], idle=[10.0, 50.0])
    assert decide("idle_first", ctx) == [(0, 1), (1, 0)]


def test_fcfs_serves_longest_waiting_request_first():
    # Request 1 waited longest: it takes vehicle 0 (its nearest), so request 0 gets vehicle 1.
    ctx = context([[1.0, 2.0], [5.0, 9.0]], wait=[5.0, 30.0])
    assert decide("fcfs", ctx) == [(0, 1), (1, 0)]


def test_mixed_first_equals_distance_first_without_overdue_requests():
    ctx = context(GREEDY_TRAP, wait=[10.0, 39.0])
    assert decide("mixed_first", ctx) == decide("distance_first", ctx)


def test_mixed_first_gives_overdue_requests_priority():
    # Request 1 waited beyond T_max: it takes its closest vehicle 0 before Distance First runs on the rest.
    ctx = context(GREEDY_TRAP, wait=[10.0, 41.0])
    assert decide("mixed_first", ctx) == [(0, 1), (1, 0)]


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_unreachable_pairs_are_never_assigned(name):
    ctx = context([[INF, 3.0], [INF, 1.0]], idle=[5.0, 1.0], wait=[50.0, 1.0])
    pairs = decide(name, ctx)
    assert all(r != 0 for _, r in pairs)
    assert len(pairs) == 1


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_more_vehicles_than_requests_assigns_each_request_once(name):
    rng = np.random.default_rng(3)
    ctx = context(rng.uniform(1, 50, size=(6, 2)), idle=rng.uniform(0, 9, 6), wait=rng.uniform(0, 60, 2))
    pairs = decide(name, ctx)
    assert sorted(r for _, r in pairs) == [0, 1]


def test_invalid_pairs_reason_names_the_problem():
    ctx = context(GREEDY_TRAP, free_ids=[10, 11], request_ids=[20, 21])
    assert "vehicle 12" in invalid_pairs_reason(ctx, [(12, 20)])
    assert "request 22" in invalid_pairs_reason(ctx, [(10, 22)])
    assert "duplicate" in invalid_pairs_reason(ctx, [(10, 20), (10, 21)])
    assert invalid_pairs_reason(ctx, [(11, 21)]) is None
