"""RoadNetwork queries on tiny hand-made lane graphs whose answers are known."""

import math

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from codrive_cli.roads.builder import LANE_CHANGE_PENALTY_M, LaneChangeRequests, LaneDraft, assemble, resample_polyline


def _lane(p0, p1, successors=(), key=(0, 0, -1), in_junction=False):
    xy, heading, end = resample_polyline(np.array([p0, p1], dtype=float), 1.0)
    return LaneDraft(xy, heading, end, 3.5, in_junction, key, list(successors))


@pytest.fixture(scope="module")
def dead_end():
    """Lane 0 (x 0 -> 20, y 0) flows into lane 1 (x 20 -> 40), which ends: a one-way dead end."""
    drafts = [_lane((0, 0), (20, 0), [1], key=(1, 0, -1)), _lane((20, 0), (40, 0), key=(2, 0, -1))]
    return assemble("dead-end", drafts, LaneChangeRequests(), 1.0, prune=False)


@pytest.fixture(scope="module")
def two_lanes():
    """Two parallel eastbound lanes 3.5 m apart, 40 m long, lane changes both ways 10 m ahead."""
    drafts = [_lane((0, 0), (40, 0), key=(1, 0, -1)), _lane((0, -3.5), (40, -3.5), key=(1, 0, -2))]
    changes = LaneChangeRequests()
    for n, xy in enumerate(drafts[0].node_xy[:30]):
        changes.add(0, n, 1, xy + [10.0, -3.5])
        changes.add(1, n, 0, xy + [10.0, 0.0])
    return assemble("two-lanes", drafts, changes, 1.0, prune=False)


def test_nodes_are_equidistant_and_lanes_end_where_successors_start(dead_end):
    assert len(dead_end.node_xy) == 40
    assert np.allclose(dead_end.node_xy[:, 0], np.arange(40.0))
    assert np.allclose(dead_end.node_heading, 0.0)
    assert dead_end.graph.nnz == 39  # a chain: node i -> i + 1
    assert dead_end.graph[19, 20] == pytest.approx(1.0)  # lane 0's last node -> lane 1's first
    assert dead_end.total_lane_length_m == pytest.approx(40.0)
    assert dead_end.bounds == (0.0, 0.0, 40.0, 0.0)


def test_unreachable_goal_returns_none(dead_end):
    assert dead_end.shortest_path(30, 5) is None
    assert dead_end.route((30.0, 0.0), (5.0, 0.0)) is None
    assert np.isinf(dead_end.road_distance_matrix([[30.0, 0.0]], None, [[5.0, 0.0]])).all()
    forward = dead_end.route((5.0, 0.0), (30.0, 0.0), start_heading=0.0)
    assert forward.length == pytest.approx(25.0)
    assert list(forward.nodes) == list(range(5, 31))


def test_spawn_nodes_exclude_the_dead_end_and_junctions(dead_end, two_lanes):
    # A one-way chain has no strongly connected component larger than one node.
    assert len(dead_end.spawn_nodes()) == 1
    drafts = [
        _lane((0, 0), (20, 0), [1]),
        _lane((20, 0), (20, 20), [2], in_junction=True),
        _lane((20, 20), (0, 20), [3]),
        _lane((0, 20), (0, 0), [0], in_junction=True),
    ]
    ring = assemble("ring", drafts, LaneChangeRequests(), 1.0, prune=False)
    spawn = ring.spawn_nodes()
    assert len(spawn) == 40 and not ring.node_in_junction[spawn].any()


def test_lane_change_edges_are_snapped_ten_metres_ahead(two_lanes):
    g = two_lanes.graph
    change = math.hypot(10.0, 3.5) + LANE_CHANGE_PENALTY_M
    assert g[0, 40 + 10] == pytest.approx(change)
    assert g[40 + 3, 13] == pytest.approx(change)
    # Going from the left lane's start to the right lane's end uses exactly one lane change.
    path = two_lanes.shortest_path(0, 79)
    lanes = two_lanes.node_lane[path]
    assert np.count_nonzero(np.diff(lanes)) == 1
    length = dijkstra(g, indices=0)[79]
    assert two_lanes.path_length(path) == pytest.approx(length)
    assert length == pytest.approx(39.0 - 10.0 + change)


def test_nearest_node_respects_heading():
    # Eastbound lane at y = 0, westbound lane at y = 3.5.
    drafts = [_lane((0, 0), (40, 0)), _lane((40, 3.5), (0, 3.5), key=(0, 0, 1))]
    net = assemble("two-way", drafts, LaneChangeRequests(), 1.0, prune=False)
    west = net.nearest_node((10.2, 0.5), heading=math.pi)
    east = net.nearest_node((10.2, 3.0), heading=0.1)
    assert net.node_lane[west] == 1 and net.node_xy[west] == pytest.approx([10.0, 3.5])
    assert net.node_lane[east] == 0 and net.node_xy[east] == pytest.approx([10.0, 0.0])
    assert net.node_lane[net.nearest_node((10.2, 0.5))] == 0
    # 50 deg off the eastbound lane is compatible; 130 deg off it is not (but 50 deg off the westbound).
    assert net.node_lane[net.nearest_node((10.0, 0.0), heading=math.radians(50))] == 0
    assert net.node_lane[net.nearest_node((10.0, 0.0), heading=math.radians(130))] == 1


def test_route_from_a_single_node_keeps_the_lane_heading():
    net = assemble("one", [_lane((0, 0), (0, 10))], LaneChangeRequests(), 1.0, prune=False)
    route = net.route((0.0, 3.1), (0.1, 2.9))
    assert route.xy.shape == (1, 2) and route.heading == pytest.approx([math.pi / 2])
    assert route.nodes.tolist() == [3]


def test_network_arrays_are_read_only(dead_end):
    with pytest.raises(ValueError):
        dead_end.node_xy[0, 0] = 1.0
    with pytest.raises(ValueError):
        dead_end.lanes[0].centerline[0, 0] = 1.0


def test_vectorised_nearest_nodes_match_single_queries():
    from codrive_cli.roads import load_network

    town = load_network("builtin:default")
    rng = np.random.default_rng(2)
    nodes = rng.choice(town.spawn_nodes(), 200)
    xy = town.node_xy[nodes] + rng.normal(0, 2.0, (200, 2))
    heading = rng.uniform(-math.pi, math.pi, 200)
    heading[::5] = np.nan
    single = [town.nearest_node(p, float(h)) for p, h in zip(xy, heading)]
    assert np.array_equal(town.nearest_nodes(xy, heading), single)


def test_road_distance_limit_cuts_off_far_destinations():
    from codrive_cli.roads import load_network

    town = load_network("builtin:default")
    src, dst = town.spawn_nodes()[:5], town.spawn_nodes()[::50]
    full = town.road_distance_matrix(town.node_xy[src], town.node_heading[src], town.node_xy[dst])
    bounded = town.road_distance_matrix(town.node_xy[src], town.node_heading[src], town.node_xy[dst], limit_m=250.0)
    assert np.array_equal(bounded, np.where(full <= 250.0, full, np.inf))
    assert np.isfinite(bounded).any() and np.isinf(bounded).any()
