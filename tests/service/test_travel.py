"""The contracted-graph oracle gives the same road distances as Dijkstra on the full lane graph."""

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from codrive_cli.roads.loader import load_network
from codrive_cli.service.travel import RoadTravel, contract_chains, euclidean_times


@pytest.fixture(scope="module")
def town():
    return load_network("builtin:default")


def test_matches_full_graph_dijkstra(town):
    rng = np.random.default_rng(3)
    n = town.graph.shape[0]
    src, dst = rng.integers(n, size=40), rng.integers(n, size=200)
    reference = dijkstra(town.graph, directed=True, indices=src)[:, dst]
    got = RoadTravel(town, 10.0).node_distances(src, dst)
    assert np.array_equal(np.isfinite(reference), np.isfinite(got))
    finite = np.isfinite(reference)
    np.testing.assert_allclose(got[finite], reference[finite], rtol=1e-12, atol=1e-9)


def test_limit_drops_pairs_beyond_it_and_times_scale(town):
    rng = np.random.default_rng(4)
    nodes = rng.choice(town.spawn_nodes(), 60)
    travel = RoadTravel(town, 8.0)
    full = travel.node_distances(nodes, nodes)
    bounded = travel.node_distances(nodes, nodes, limit_m=250.0)
    np.testing.assert_array_equal(bounded, np.where(full <= 250.0, full, np.inf))
    np.testing.assert_allclose(travel.node_times(nodes, nodes, limit_s=250.0 / 8.0), bounded / 8.0)
    assert np.all(np.diag(full) == 0.0)


def test_chain_shortcut_and_cycle_without_hubs():
    # Two disjoint rings: 0->1->2->3->0 (every node has one in- and one out-edge: no hub at all) and 4->5->6->4.
    edges = [(0, 1, 1.0), (1, 2, 2.0), (2, 3, 3.0), (3, 0, 4.0), (4, 5, 1.0), (5, 6, 1.0), (6, 4, 1.0)]
    r, c, w = zip(*edges)
    graph = sp.csr_matrix((w, (r, c)), shape=(7, 7))
    contraction = contract_chains(graph)
    assert contraction.is_hub[:4].any()

    class Net:
        pass

    net = Net()
    net.graph = graph
    got = RoadTravel(net, 1.0).node_distances(np.arange(7), np.arange(7))
    np.testing.assert_allclose(got, dijkstra(graph, directed=True))


def test_table_indexes_and_euclidean_oracle(town):
    travel = RoadTravel(town, 10.0)
    nodes = np.array([50, 7, 50, 900])
    table = travel.table(nodes)
    assert table.nodes.tolist() == [7, 50, 900]
    assert table.index_of_input.tolist() == [1, 0, 1, 2]
    np.testing.assert_allclose(table.time_s, table.distance_m / 10.0)
    with pytest.raises(KeyError):
        table.index([8])
    np.testing.assert_allclose(euclidean_times([[0, 0]], [[3, 4], [0, 0]], 5.0), [[1.0, 0.0]])


def test_backward_searches_and_pair_queries_match_forward(town):
    rng = np.random.default_rng(5)
    n = town.graph.shape[0]
    src, dst = rng.integers(n, size=70), rng.integers(n, size=9)
    dst[0] = src[3]  # a shared node: distance 0
    travel = RoadTravel(town, 10.0)
    forward = travel.node_distances(src, dst)
    np.testing.assert_allclose(travel.node_distances(src, dst, backward=True), forward)
    np.testing.assert_allclose(travel.node_distances(src, dst, limit_m=200.0, backward=True), np.where(forward <= 200, forward, np.inf))
    a, b = rng.integers(n, size=50), rng.integers(n, size=50)
    reference = dijkstra(town.graph, directed=True, indices=a)[np.arange(50), b]
    np.testing.assert_allclose(travel.pair_distances(a, b), reference)
    # chain nodes: consecutive nodes of one lane, both ways
    lane = np.flatnonzero(town.node_lane == town.node_lane[a[0]])
    np.testing.assert_allclose(travel.pair_distances(lane[:-1], lane[1:]),
                               dijkstra(town.graph, directed=True, indices=lane[:-1])[np.arange(len(lane) - 1), lane[1:]])


@pytest.mark.parametrize("spec", ["builtin:default", "builtin:grid-4x6"])
def test_thinned_lane_changes_keep_distances(spec):
    net = load_network(spec)
    rng = np.random.default_rng(6)
    exact = RoadTravel(net, 10.0)
    thin = RoadTravel(net, 10.0, lane_change_every=10)
    assert thin.contraction.hub_graph.shape[0] < exact.contraction.hub_graph.shape[0]
    src = rng.choice(net.spawn_nodes(), 60)
    near = net.nearest_nodes(net.node_xy[src] + rng.uniform(-15, 15, (60, 2)))  # short legs, lane changes at once
    dst = np.r_[rng.choice(net.spawn_nodes(), 60), near]
    reference = exact.node_distances(src, dst)
    for got in (thin.node_distances(src, dst), thin.node_distances(src, dst, backward=True)):
        finite = np.isfinite(reference)
        assert np.array_equal(finite, np.isfinite(got))
        assert np.all(got[finite] >= reference[finite] - 1e-9)   # only edges removed: never shorter
        np.testing.assert_allclose(got[finite], reference[finite], atol=1e-6)
    np.testing.assert_allclose(thin.pair_distances(src, near), reference[np.arange(60), 60 + np.arange(60)])
