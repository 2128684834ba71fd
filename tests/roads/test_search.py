import numpy as np
import pytest
import scipy.sparse as sp

from codrive_cli.roads.search import astar


def _csr(edges, count):
    src, dst, w = np.array(edges, dtype=float).T
    g = sp.csr_matrix((w, (src.astype(int), dst.astype(int))), shape=(count, count))
    return g.indptr.astype(np.int32), g.indices.astype(np.int32), g.data


def test_astar_prefers_the_shorter_detour():
    # 0 (0,0) -> 1 (1,0) -> 3 (2,0) costs 10 + 10 (slow edges); 0 -> 2 (1,1) -> 3 costs 1.5 + 1.5.
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [2.0, 0.0]])
    graph = _csr([(0, 1, 10.0), (1, 3, 10.0), (0, 2, 1.5), (2, 3, 1.5)], 4)
    result = astar(*graph, xy, 0, 3)
    assert result.nodes.tolist() == [0, 2, 3] and result.length_m == pytest.approx(3.0)


def test_astar_unreachable_and_trivial():
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    graph = _csr([(0, 1, 1.0), (1, 0, 1.0)], 3)
    missing = astar(*graph, xy, 0, 2)
    assert missing.nodes.size == 0 and missing.length_m == np.inf
    same = astar(*graph, xy, 1, 1)
    assert same.nodes.tolist() == [1] and same.length_m == 0.0


def test_bounded_distances_match_scipy_dijkstra_within_the_limit(default_town):
    from scipy.sparse.csgraph import dijkstra

    from codrive_cli.roads.search import bounded_distances

    net = default_town
    rng = np.random.default_rng(11)
    sources, targets = rng.choice(len(net.node_xy), 12), rng.choice(len(net.node_xy), 30, replace=False)
    reference = dijkstra(net.graph, indices=sources)[:, targets]
    indptr, indices, weights = net.graph.indptr, net.graph.indices, net.graph.data
    full = bounded_distances(indptr, indices, weights, sources, targets)
    assert np.allclose(full, reference)
    bounded = bounded_distances(indptr, indices, weights, sources, targets, limit_m=300.0)
    assert np.array_equal(np.isinf(bounded), reference > 300.0)
    assert np.allclose(bounded[reference <= 300.0], reference[reference <= 300.0])
