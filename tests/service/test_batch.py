"""The sparse batch matrix holds every leg the pooled kernels read: same answers as the complete matrix."""

import numpy as np
import pytest

from codrive_cli.pooling.insertion import insert_riders
from codrive_cli.pooling.rtv import assign_rtv
from codrive_cli.roads.loader import load_network
from codrive_cli.service.batch import batch_time_matrix, remember_legs, schedule_legs
from codrive_cli.service.model import FleetSchedules, Riders, ServiceConstraints, VehicleState
from codrive_cli.service.travel import RoadTravel


@pytest.mark.parametrize("seed", [0, 1])
def test_sparse_matrix_gives_the_same_assignments_as_the_full_one(seed):
    net = load_network("builtin:default")
    travel = RoadTravel(net, 10.0)
    rng = np.random.default_rng(seed)
    nodes = net.spawn_nodes()
    V, old, M = 12, 14, 10
    c = ServiceConstraints(capacity=3, max_wait_s=90, max_detour_ratio=1.8, max_delay_s=120)
    veh = rng.choice(nodes, V, replace=False)
    o = np.r_[rng.choice(veh, old), rng.choice(nodes, M)]       # earlier riders start where vehicles are
    d = rng.choice(nodes, old + M)
    R = old + M
    all_nodes = np.r_[veh, o, d]
    full = travel.node_distances(all_nodes, all_nodes) / 10.0
    origin, dest = V + np.arange(R), V + R + np.arange(R)
    t_req = np.r_[np.zeros(old), rng.uniform(0, 20, M)]
    riders_full = Riders.build(origin, dest, t_req, full, c)
    empty = FleetSchedules.build([VehicleState(v, 20.0, 0) for v in range(V)], [[] for _ in range(V)], 4)
    placed = insert_riders(empty, riders_full, np.arange(old), full, c).schedules
    assert placed.length.sum() > 0
    new = old + np.arange(M)
    sparse = batch_time_matrix(travel, all_nodes, np.r_[origin[new], dest[new]],
                               schedule_legs(placed.stops, placed.length, placed.location, origin, dest), n_starts=V)
    assert np.isinf(sparse).any()   # it is sparse
    riders_sparse = Riders.build(origin, dest, t_req, sparse, c)
    scheduled = np.unique(placed.stops[placed.stops >= 0] // 2)
    np.testing.assert_allclose(riders_sparse.direct_s[scheduled], riders_full.direct_s[scheduled])
    a = insert_riders(placed, riders_full, new, full, c)
    b = insert_riders(placed, riders_sparse, new, sparse, c)
    assert a.vehicle.tolist() == b.vehicle.tolist() and (a.vehicle >= 0).any()
    np.testing.assert_array_equal(a.schedules.stops, b.schedules.stops)
    ra = assign_rtv(placed, riders_full, new, full, c, now=20.0)
    rb = assign_rtv(placed, riders_sparse, new, sparse, c, now=20.0)
    assert ra.vehicle.tolist() == rb.vehicle.tolist()
    assert ra.stats["objective"] == pytest.approx(rb.stats["objective"])
    # legs remembered from the full matrix fill the same entries, without searching them again
    cache = remember_legs(all_nodes, full, 10.0, placed, origin, dest)
    assert cache and all(k[0] != k[1] or v == 0 for k, v in cache.items())
    cached = batch_time_matrix(travel, all_nodes, np.r_[origin[new], dest[new]],
                               schedule_legs(placed.stops, placed.length, placed.location, origin, dest), cache,
                               n_starts=V)
    np.testing.assert_allclose(cached, sparse)
