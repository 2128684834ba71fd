"""Node-placement invariants (roads/checks.py) on every map the tests have."""

import numpy as np
import pytest

from codrive_cli.roads import load_network
from codrive_cli.roads.checks import COINCIDENT_M, check_nodes


@pytest.fixture(params=["town10", "town01", "default_town", "grid", "city", "helsinki"])
def net(request):
    if request.param in ("grid", "city"):
        return load_network("builtin:grid-3x5" if request.param == "grid" else "builtin:city")
    return request.getfixturevalue(request.param)


def test_no_two_nodes_of_one_lane_are_closer_than_half_the_step(net):
    checks = check_nodes(net)
    assert checks.close_same_lane.size == 0, checks.close_same_lane[:5]


def test_nodes_coincide_only_where_lanes_split_or_overlap(net):
    checks = check_nodes(net)
    assert checks.duplicates.size == 0, net.node_xy[checks.duplicates[:5, 0]]
    assert checks.splits > 0  # every map has lanes that fan out at junctions
    # Nearly every node has a position of its own.
    distinct = len(np.unique(np.round(net.node_xy / COINCIDENT_M), axis=0))
    assert len(net.node_xy) <= 1.05 * distinct


def test_routable_everywhere_after_pruning(net):
    from scipy.sparse.csgraph import connected_components

    assert connected_components(net.graph, directed=True, connection="strong")[0] == 1
    assert len(net.spawn_nodes()) == (~net.node_in_junction).sum()


def test_node_counts_match_lane_length(net):
    # One node per step of lane (each lane's end is its successors' first node), plus at most one per lane.
    lanes_m = net.total_lane_length_m
    assert lanes_m / net.interp_step_m <= len(net.node_xy) <= lanes_m / net.interp_step_m + len(net.lanes)
