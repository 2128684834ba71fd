"""Lane graphs of real CARLA towns (Town10HD, the paper's map, and Town01)."""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from codrive_cli.roads import MapError, load_network


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


@pytest.fixture(params=["town10", "town01"])
def town(request):
    return request.getfixturevalue(request.param)


def test_routes_between_random_spawn_nodes_are_connected_lane_sequences(town):
    rng = np.random.default_rng(7)
    spawn = town.spawn_nodes()
    step = town.interp_step_m
    for start, goal in rng.choice(spawn, size=(25, 2)):
        route = town.route(town.node_xy[start], town.node_xy[goal], start_heading=town.node_heading[start])
        assert route is not None  # spawn nodes are mutually reachable
        assert route.nodes[0] == start and route.nodes[-1] == goal
        edges = np.asarray(town.graph[route.nodes[:-1], route.nodes[1:]]).ravel()
        assert np.all(edges > 0), "every consecutive node pair must be a graph edge"
        assert np.hypot(*np.diff(route.xy, axis=0).T).max() <= 1.2 * step
        assert np.allclose(route.xy[[0, -1]], town.node_xy[[start, goal]])


def test_astar_matches_dijkstra(town):
    rng = np.random.default_rng(3)
    starts = rng.choice(len(town.node_xy), 10)
    reference = dijkstra(town.graph, indices=starts)
    for row, start in enumerate(starts):
        for goal in rng.choice(len(town.node_xy), 5):
            path = town.shortest_path(start, goal)
            if np.isinf(reference[row, goal]):
                assert path is None
            else:
                assert town.path_length(path) == pytest.approx(reference[row, goal], rel=1e-9)


def test_road_distance_matrix_matches_single_routes(town10):
    rng = np.random.default_rng(5)
    spawn = town10.spawn_nodes()
    src, dst = rng.choice(spawn, 6), rng.choice(spawn, 4)
    matrix = town10.road_distance_matrix(town10.node_xy[src], town10.node_heading[src], town10.node_xy[dst])
    assert matrix.shape == (6, 4)
    for i, a in enumerate(src):
        for j, b in enumerate(dst):
            assert matrix[i, j] == pytest.approx(town10.path_length(town10.shortest_path(a, b)))


def test_node_headings_follow_the_lane_direction(town):
    same_lane = town.node_lane[:-1] == town.node_lane[1:]
    delta = np.diff(town.node_xy, axis=0)[same_lane]
    travel = np.arctan2(delta[:, 1], delta[:, 0])
    err = np.abs(_wrap(travel - town.node_heading[:-1][same_lane]))
    assert np.percentile(err, 99) < math.radians(5)


def test_positions_are_in_the_files_right_handed_frame(town10, shared_maps):
    # Each road's reference line starts at (x, y) in the file: a lane centre lies a lane width or so
    # away from it (carla's own frame would put it near (x, -y)).
    root = ET.parse(shared_maps / "Town10HD.xodr").getroot()
    starts = np.array([[float(g.get("x")), float(g.get("y"))] for g in root.iter("geometry")])
    flipped = np.hypot(*(town10.node_xy[cKDTree(town10.node_xy).query(starts * [1, -1])[1]] - starts * [1, -1]).T)
    unflipped = np.hypot(*(town10.node_xy[cKDTree(town10.node_xy).query(starts)[1]] - starts).T)
    assert np.median(unflipped) < 3.0 < np.median(flipped)


def test_edges_never_join_opposite_directions(town):
    coo = town.graph.tocoo()
    turn = np.abs(_wrap(town.node_heading[coo.col] - town.node_heading[coo.row]))
    assert turn.max() < math.radians(60)


def test_lane_change_edges_join_same_direction_neighbours_outside_junctions(town10, town01):
    coo = town10.graph.tocoo()
    lane_change = (town10.node_lane[coo.row] != town10.node_lane[coo.col]) & (coo.data > 2.0)
    assert lane_change.sum() > 500
    rows, cols = coo.row[lane_change], coo.col[lane_change]
    assert not town10.node_in_junction[rows].any() and not town10.node_in_junction[cols].any()
    assert np.abs(_wrap(town10.node_heading[rows] - town10.node_heading[cols])).max() < math.radians(30)
    # Lateral offset about one lane width, about 10 m ahead.
    h = town10.node_heading[rows]
    d = town10.node_xy[cols] - town10.node_xy[rows]
    along = d[:, 0] * np.cos(h) + d[:, 1] * np.sin(h)
    lateral = -d[:, 0] * np.sin(h) + d[:, 1] * np.cos(h)
    assert np.median(along) == pytest.approx(10.0, abs=0.5)
    assert np.median(np.abs(lateral)) == pytest.approx(3.5, abs=0.7)
    # Town01 has one lane per direction: no lane changes at all.
    coo1 = town01.graph.tocoo()
    assert np.all(coo1.data <= 1.2 * town01.interp_step_m)


def test_carla_towns_are_strongly_connected_and_spawn_outside_junctions(town):
    count, _ = connected_components(town.graph, directed=True, connection="strong")
    assert count == 1
    spawn = town.spawn_nodes()
    assert 0 < len(spawn) < len(town.node_xy)
    assert not town.node_in_junction[spawn].any()
    assert town.total_lane_length_m > 4000


def test_coarser_interpolation_step(town10, shared_maps):
    coarse = load_network(str(shared_maps / "Town10HD.xodr"), interp_step_m=2.0)
    assert len(coarse.node_xy) < 0.6 * len(town10.node_xy)
    spawn = coarse.spawn_nodes()
    route = coarse.route(coarse.node_xy[spawn[0]], coarse.node_xy[spawn[-1]], coarse.node_heading[spawn[0]])
    assert np.hypot(*np.diff(route.xy, axis=0).T).max() <= 2.4


def test_missing_map_file_raises_map_error(tmp_path):
    with pytest.raises(MapError, match="not found.*nowhere.xodr"):
        load_network(str(tmp_path / "nowhere.xodr"))


@pytest.mark.parametrize(
    "content, reason",
    [("just some text", "not valid XML"), ("<osm version='0.6'></osm>", "root element is <osm>"), ("", "not valid XML")],
)
def test_non_opendrive_file_raises_map_error(tmp_path, content, reason):
    path = tmp_path / "bad.xodr"
    path.write_text(content)
    with pytest.raises(MapError, match=reason) as info:
        load_network(str(path))
    assert str(path) in str(info.value)


def test_unknown_builtin_raises_map_error():
    with pytest.raises(MapError, match="unknown builtin map 'nope'"):
        load_network("builtin:nope")
    with pytest.raises(MapError, match="grid-1x5"):
        load_network("builtin:grid-1x5")


@pytest.mark.parametrize("name", ["town10", "town01", "default_town"])
def test_traffic_keeps_right_in_a_right_handed_frame(name, request):
    # Oncoming traffic passes on the driver's left: the nearest opposite-direction node lies to the left.
    net = request.getfixturevalue(name)
    tree = cKDTree(net.node_xy)
    sides = []
    for i in range(0, len(net.node_xy), 7):
        for j in tree.query_ball_point(net.node_xy[i], 6.0):
            if abs(_wrap(net.node_heading[j] - net.node_heading[i])) > math.radians(170):
                d = net.node_xy[j] - net.node_xy[i]
                sides.append(math.cos(net.node_heading[i]) * d[1] - math.sin(net.node_heading[i]) * d[0])
                break
    sides = np.array(sides)
    assert len(sides) > 100
    assert (sides > 0).mean() > 0.95
