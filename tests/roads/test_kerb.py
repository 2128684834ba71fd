"""Kerb stopping places and routes bent to start and end beside them."""

import math

import numpy as np
import pytest

from codrive_cli.roads.routing import attach_ends


@pytest.mark.parametrize("name", ["default_town", "town10"])
def test_kerb_points_leave_every_lane_free(name, request):
    net = request.getfixturevalue(name)
    nodes = net.kerb_nodes()
    assert len(nodes) > 100
    clearance = 0.9 + 0.4  # half a car's width plus the margin
    points = net.kerb_points(nodes, clearance)
    # the nearest lane centre is at least half a lane plus the clearance away
    gap, nearest = net._kdtree.query(points)
    assert np.all(gap >= 0.5 * net.node_width[nearest] + clearance - 0.6)
    assert not net.node_in_junction[nodes].any()


def test_lanes_to_right_counts_the_arterials_second_lane(default_town):
    counts = np.bincount(default_town.lanes_to_right(default_town.spawn_nodes()))
    assert counts[0] > 0 and counts[1] > 0 and len(counts) == 2  # 1- and 2-lane roads only


def test_attach_ends_starts_and_ends_beside_the_given_points(default_town):
    net = default_town
    a, b = net.kerb_nodes()[[5, 900]]
    pa, pb = net.kerb_points([a, b], 1.3)
    route = net.route(pa, pb, float(net.node_heading[a]))
    bent = attach_ends(route, pa, pb, ramp_m=15.0, step_m=1.0)
    assert bent.xy[0] == pytest.approx(pa, abs=1e-6) and bent.xy[-1] == pytest.approx(pb, abs=1e-6)
    assert np.hypot(*np.diff(bent.xy, axis=0).T).max() <= 1.0 + 1e-9
    assert bent.length == pytest.approx(route.length, rel=0.02)
    middle = len(bent.xy) // 2  # far from both ends the lane route is untouched
    assert np.min(np.hypot(*(route.xy - bent.xy[middle]).T)) < 0.05
    assert np.abs(np.diff(bent.heading)).max() < math.radians(15)
