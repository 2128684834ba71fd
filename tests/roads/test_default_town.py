"""The generated grid town: size, arterial, connectivity, lane changes and drivable connectors."""

import math
from collections import defaultdict

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components

from codrive_cli.roads import load_network
from codrive_cli.roads.builder import LANE_CHANGE_PENALTY_M
from codrive_cli.roads.default_town import LANE_WIDTH_M


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def test_default_town_size_and_extent(default_town):
    assert default_town.total_lane_length_m >= 2000
    xmin, ymin, xmax, ymax = default_town.bounds
    assert 400 < xmax - xmin < 500 and 400 < ymax - ymin < 500


def test_default_town_has_a_two_lane_per_direction_arterial(default_town):
    lanes_by_road = defaultdict(set)
    for lane in default_town.lanes:
        if not lane.in_junction:
            lanes_by_road[lane.key[0]].add(lane.key[2])
    arterial = [road for road, ids in lanes_by_road.items() if ids == {-2, -1, 1, 2}]
    assert len(arterial) >= 3  # at least one full crossing of the 4 x 4 grid (3 road segments)
    # Same-direction lanes are parallel and one lane width apart.
    by_key = {lane.key: lane for lane in default_town.lanes}
    inner, outer = by_key[(arterial[0], 0, -1)], by_key[(arterial[0], 0, -2)]
    gap = np.hypot(*(outer.centerline - inner.centerline).T)
    assert gap == pytest.approx(np.full(len(gap), LANE_WIDTH_M))
    assert all(lane.width == LANE_WIDTH_M for lane in default_town.lanes)


def test_default_town_is_strongly_connected(default_town):
    count, _ = connected_components(default_town.graph, directed=True, connection="strong")
    assert count == 1
    assert len(default_town.spawn_nodes()) == np.count_nonzero(~default_town.node_in_junction)


def test_default_town_has_lane_change_edges_outside_junctions_only(default_town):
    coo = default_town.graph.tocoo()
    lane_of = default_town.node_lane
    changes = (lane_of[coo.row] != lane_of[coo.col]) & (coo.data > 2.0)
    assert changes.sum() > 500
    assert not default_town.node_in_junction[coo.row[changes]].any()
    assert not default_town.node_in_junction[coo.col[changes]].any()
    assert coo.data[changes] == pytest.approx(math.hypot(10.0, LANE_WIDTH_M) + LANE_CHANGE_PENALTY_M, abs=0.01)
    # All other edges join waypoints at most one step apart.
    assert coo.data[~changes].max() <= default_town.interp_step_m + 1e-9


def test_connectors_are_smooth_and_drivable(default_town):
    """Heading changes smoothly along every edge; the tightest curve is wider than a car's turning circle."""
    coo = default_town.graph.tocoo()
    along = coo.data < 2.0
    turn = np.abs(_wrap(default_town.node_heading[coo.col] - default_town.node_heading[coo.row]))[along]
    curvature = turn / coo.data[along]
    assert 1.0 / curvature.max() > 2.8 / math.tan(0.6)  # wheelbase / tan(max steer) = 4.1 m
    # Straight, left and right movements exist but no U-turns (total heading change of a connector <= 90 deg).
    sweep = [
        abs(_wrap(math.atan2(*np.diff(lane.centerline[-2:], axis=0)[0][::-1]) - math.atan2(*np.diff(lane.centerline[:2], axis=0)[0][::-1])))
        for lane in default_town.lanes
        if lane.in_junction
    ]
    assert np.max(sweep) < math.radians(91)
    assert np.isclose(sweep, 0, atol=1e-6).any() and np.isclose(sweep, math.pi / 2, atol=0.1).sum() > 20


def test_right_hand_traffic(default_town):
    # On an east-west road, eastbound lanes lie south of the road centre line (y = row * 150).
    for lane in default_town.lanes:
        if lane.in_junction:
            continue
        d = lane.centerline[-1] - lane.centerline[0]
        if abs(d[1]) < 1e-9:
            centre_y = round(lane.centerline[0, 1] / 150.0) * 150.0
            assert np.sign(lane.centerline[0, 1] - centre_y) == -np.sign(d[0])


def test_build_is_deterministic(default_town):
    from codrive_cli.roads.default_town import build_grid_town

    again = build_grid_town(4, 4)
    assert np.array_equal(again.node_xy, default_town.node_xy)
    assert (again.graph != default_town.graph).nnz == 0


def test_grid_2x2_keeps_one_of_its_two_loops_and_reports_the_other_as_pruned():
    # Without U-turns the clockwise and anticlockwise loops of a 2 x 2 grid cannot reach each other.
    net = load_network("builtin:grid-2x2")
    assert connected_components(net.graph, directed=True, connection="strong")[0] == 1
    assert net.pruned.lanes == len(net.lanes)  # the loops differ only in their turns (right vs left)
    assert 0.8 < net.pruned.lane_m / net.total_lane_length_m < 1.25
    assert 0.8 < net.pruned.nodes / len(net.node_xy) < 1.25
    # Every kept node reaches the node just behind it only once round the block.
    start = int(net.spawn_nodes()[5])
    assert net.node_lane[start - 1] == net.node_lane[start]
    assert net.path_length(net.shortest_path(start, start - 1)) > 4 * (150 - 24)


def test_grid_family_scales():
    small, large = load_network("builtin:grid-3x3"), load_network("builtin:grid-5x6")
    assert connected_components(small.graph, directed=True, connection="strong")[0] == 1
    assert large.total_lane_length_m > 3 * small.total_lane_length_m
