"""Searches bounded per query node give node_distances' values within each bound and np.inf past it; a bounded
batch matrix gives the pooled dispatchers the same assignments as the complete one."""

import numpy as np
import pytest

from codrive_cli.pooling.insertion import insert_riders
from codrive_cli.pooling.rtv import assign_rtv
from codrive_cli.roads.loader import load_network
from codrive_cli.service.batch import batch_time_matrix, new_stop_reach, schedule_legs
from codrive_cli.service.model import FleetSchedules, Riders, ServiceConstraints, VehicleState
from codrive_cli.service.travel import RoadTravel


@pytest.fixture(scope="module")
def town():
    return load_network("builtin:default")


@pytest.mark.parametrize("every", [None, 10])   # exact searches, and thinned ones with the local correction
def test_bounds_per_source_and_per_destination(town, every):
    rng = np.random.default_rng(5)
    nodes = town.spawn_nodes()
    src, dst = rng.choice(nodes, 70), rng.choice(nodes, 90)
    travel = RoadTravel(town, 10.0, lane_change_every=every)
    full, full_bwd = travel.node_distances(src, dst), travel.node_distances(src, dst, backward=True)
    np.testing.assert_array_equal(travel.bounded_distances(src, dst, np.full(len(src), np.inf)), full)
    np.testing.assert_array_equal(travel.bounded_distances(src, dst, np.inf, backward=True), full_bwd)
    lim_s, lim_d = rng.uniform(50, 400, len(src)), rng.uniform(50, 400, len(dst))
    fwd = travel.bounded_distances(src, dst, lim_s)
    bwd = travel.bounded_distances(src, dst, lim_d, backward=True)
    # within the bound: exact; past it: np.inf, except pairs so close that the local correction finds them
    near = full <= travel.local_radius_m
    np.testing.assert_array_equal(fwd[~near], np.where(full <= lim_s[:, None], full, np.inf)[~near])
    np.testing.assert_array_equal(bwd[~near], np.where(full_bwd <= lim_d[None, :], full_bwd, np.inf)[~near])
    np.testing.assert_array_equal(fwd[near], full[near])
    assert np.isinf(fwd).any() and np.isfinite(fwd).any()
    # the bucket-queue searches and the heap fallback (graphs with very short edges) agree exactly
    assert travel._buckets()[0] > 0
    travel._bucket_spec = (0.0, 1)
    np.testing.assert_array_equal(travel.bounded_distances(src, dst, lim_s), fwd)
    np.testing.assert_array_equal(travel.bounded_distances(src, dst, lim_d, backward=True), bwd)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bounded_batch_matrix_gives_the_same_assignments(town, seed):
    travel = RoadTravel(town, 10.0, lane_change_every=10)
    rng = np.random.default_rng(seed)
    nodes = town.spawn_nodes()
    V, old, M = 12, 14, 12
    c = ServiceConstraints(capacity=3, max_wait_s=40, max_detour_ratio=1.3, max_delay_s=60)
    veh = rng.choice(nodes, V, replace=False)
    o = np.r_[rng.choice(veh, old), rng.choice(nodes, M)]
    d = rng.choice(nodes, old + M)
    R = old + M
    all_nodes = np.r_[veh, o, d]
    origin, dest = V + np.arange(R), V + R + np.arange(R)
    t_req = np.r_[np.zeros(old), rng.uniform(0, 20, M)]
    complete = travel.node_distances(all_nodes, all_nodes) / 10.0
    riders = Riders.build(origin, dest, t_req, complete, c)
    empty = FleetSchedules.build([VehicleState(v, 20.0, 0) for v in range(V)], [[] for _ in range(V)], 4)
    placed = insert_riders(empty, riders, np.arange(old), complete, c).schedules
    new = old + np.arange(M)
    legs = schedule_legs(placed.stops, placed.length, placed.location, origin, dest)
    reach_in, reach_out = new_stop_reach(20.0, t_req[new], riders.direct_s[new], c)
    bounded = batch_time_matrix(travel, all_nodes, np.r_[origin[new], dest[new]], legs, n_starts=V,
                                reach_in_s=reach_in, reach_out_s=reach_out)
    unbounded = batch_time_matrix(travel, all_nodes, np.r_[origin[new], dest[new]], legs, n_starts=V)
    assert np.isfinite(unbounded).sum() > np.isfinite(bounded).sum()   # the bounds cut searched entries
    ru, rb = Riders.build(origin, dest, t_req, unbounded, c), Riders.build(origin, dest, t_req, bounded, c)
    np.testing.assert_array_equal(rb.direct_s, ru.direct_s)
    a, b = insert_riders(placed, ru, new, unbounded, c), insert_riders(placed, rb, new, bounded, c)
    assert a.vehicle.tolist() == b.vehicle.tolist() and (a.vehicle >= 0).any()
    np.testing.assert_array_equal(a.schedules.stops, b.schedules.stops)
    ra, rbb = assign_rtv(placed, ru, new, unbounded, c, now=20.0), assign_rtv(placed, rb, new, bounded, c, now=20.0)
    assert ra.vehicle.tolist() == rbb.vehicle.tolist()
    assert ra.stats["objective"] == pytest.approx(rbb.stats["objective"])


def test_pair_searches_by_buckets_match_the_heap(town):
    # the pair searches' bucket queue stops at its targets with the heap's distances, bit for bit, bounded or not
    rng = np.random.default_rng(11)
    nodes = town.spawn_nodes()
    src, dst = rng.choice(nodes, 300), rng.choice(nodes, 300)
    dst[:40] = src[:40]                               # shared origins and destinations, and sources sharing hubs
    src[40:80] = src[80:120]
    travel = RoadTravel(town, 10.0)
    assert travel._buckets()[0] > 0
    buckets = [travel.pair_distances(src, dst), travel.pair_distances(src, dst, limit_m=300.0)]
    travel._bucket_spec = (0.0, 1)
    heap = [travel.pair_distances(src, dst), travel.pair_distances(src, dst, limit_m=300.0)]
    for a, b in zip(buckets, heap):
        np.testing.assert_array_equal(a, b)
    assert np.isinf(buckets[1]).any() and np.isfinite(buckets[1]).any()
    np.testing.assert_array_equal(buckets[0], np.diagonal(travel.node_distances(src, dst)))
