"""Pruned candidate pairs give the same assignments as the full matrix wherever the radius covers the optimum;
the linear-time pair geometry equals the all-pairs reference."""

from __future__ import annotations

import numpy as np
import pytest

from codrive_cli.dispatch.base import DispatchContext
from codrive_cli.dispatch.rules import POLICIES, _greedy_global
from codrive_cli.metrics.boxes import pair_geometry, pair_geometry_dense
from codrive_cli.roads import load_network
from codrive_cli.sim.dispatching import candidate_mask, distance_matrix


def _context(d: np.ndarray, rng) -> DispatchContext:
    F, U = d.shape
    return DispatchContext(t=0.0, free_ids=np.arange(F), free_xy=np.zeros((F, 2)),
                           free_idle_s=rng.uniform(0, 60, F), request_ids=np.arange(100, 100 + U),
                           request_xy=np.zeros((U, 2)), request_wait_s=rng.uniform(0, 80, U), distance=d,
                           distance_kind="euclidean", max_wait_s=40.0, world=None)


def _argmin_greedy(distance: np.ndarray) -> list[tuple[int, int]]:
    """The textbook Distance First: repeated global argmin (ties by flat index)."""
    d, pairs = distance.copy(), []
    while d.size and np.isfinite(d).any():
        i, j = divmod(int(np.argmin(d)), d.shape[1])
        pairs.append((i, j))
        d[i, :] = d[:, j] = np.inf
    return pairs


@pytest.mark.parametrize("seed", range(20))
def test_sorted_greedy_equals_repeated_argmin(seed):
    rng = np.random.default_rng(seed)
    d = np.round(rng.uniform(0, 50, (rng.integers(1, 9), rng.integers(1, 9))))   # rounding makes ties
    d[rng.random(d.shape) < 0.2] = np.inf
    n, m = d.shape
    assert _greedy_global(d, np.ones(n, bool), np.ones(m, bool)) == _argmin_greedy(d)


@pytest.mark.parametrize("seed", range(12))
def test_pruned_candidates_reproduce_every_policy_when_the_radius_covers_its_answer(seed):
    rng = np.random.default_rng(seed)
    vehicles, requests = rng.uniform(0, 400, (rng.integers(3, 12), 2)), rng.uniform(0, 400, (rng.integers(3, 12), 2))
    full = distance_matrix("euclidean", None, vehicles, np.zeros(len(vehicles)), requests)
    for name, policy in POLICIES.items():
        answer = policy().decide(_context(full, np.random.default_rng(seed))).pairs
        if not answer:
            continue
        used = max(full[v, r - 100] for v, r in answer)
        mask = candidate_mask(vehicles, requests, radius_m=used + 1.0, max_candidates=None)
        assert mask is not None and (mask.sum() < mask.size or used + 1.0 > full.max())
        pruned = distance_matrix("euclidean", None, vehicles, np.zeros(len(vehicles)), requests, mask)
        again = policy().decide(_context(pruned, np.random.default_rng(seed))).pairs
        if name == "optimal":   # the optimum of the full problem is feasible and optimal in the pruned one
            cost = lambda pairs: sum(full[v, r - 100] for v, r in pairs)  # noqa: E731
            assert len(again) == len(answer) and cost(again) == pytest.approx(cost(answer))
        else:   # greedy rules: every pair they take lies within the radius, so each choice is unchanged
            assert again == answer


def test_road_distances_from_bounded_searches_equal_full_dijkstra():
    net = load_network("builtin:default")
    rng = np.random.default_rng(3)
    nodes = net.spawn_nodes()
    src, dst = net.node_xy[rng.choice(nodes, 6)], net.node_xy[rng.choice(nodes, 9)]
    heading = net.node_heading[net.nearest_nodes(src)]
    full = net.road_distance_matrix(src, heading, dst)
    bounded = distance_matrix("road", net, src, heading, dst, limit_m=float(np.nanmax(full[np.isfinite(full)])) + 1)
    np.testing.assert_allclose(bounded, full, rtol=1e-9, atol=1e-6)
    short = distance_matrix("road", net, src, heading, dst, limit_m=300.0)
    assert np.all(np.isinf(short[full > 300.0 + 1e-6]))
    np.testing.assert_allclose(short[full <= 300.0], full[full <= 300.0], atol=1e-6)


@pytest.mark.parametrize("seed, spread_m", [(s, 60.0) for s in range(8)] + [(s, 3000.0) for s in range(4)])
def test_linear_pair_geometry_equals_all_pairs(seed, spread_m):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 60))   # dense: the grid path; spread out: the k-d tree path
    states = np.column_stack([rng.uniform(0, spread_m, (n, 2)), rng.uniform(-np.pi, np.pi, n), np.zeros(n)])
    fast, slow = pair_geometry(states, 4.7, 1.8, 1.4), pair_geometry_dense(states, 4.7, 1.8, 1.4)
    assert fast.min_gap == pytest.approx(slow.min_gap)
    assert fast.min_center_distance == pytest.approx(slow.min_center_distance)
    assert fast.overlaps.tolist() == slow.overlaps.tolist()
