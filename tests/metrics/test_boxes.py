"""The linear collision check (metrics.boxes.pair_geometry) against all pairs, exactly, on small random fleets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from codrive_cli.metrics.boxes import _cell_order, pair_geometry, pair_geometry_dense

L, W, OFFSET = 4.7, 1.8, 1.4


def _fleet(rng, n, spread_m, clusters=0):
    """n poses over a square of spread_m [m]; with clusters, half of them packed round a few points (queues, side
    by side, the odd crash)."""
    xy = rng.uniform(0, spread_m, (n, 2))
    if clusters:
        centre = rng.uniform(0, spread_m, (clusters, 2))
        packed = rng.random(n) < 0.5
        xy[packed] = centre[rng.integers(0, clusters, packed.sum())] + rng.normal(0, 12.0, (packed.sum(), 2))
    return np.column_stack([xy, rng.uniform(-np.pi, np.pi, n), rng.uniform(0, 10, n)])


def _same(fast, slow):
    assert fast.min_gap == slow.min_gap
    assert fast.min_center_distance == slow.min_center_distance
    assert fast.overlaps.tolist() == slow.overlaps.tolist()


@pytest.mark.parametrize("seed", range(12))
def test_grid_geometry_is_exactly_that_of_all_pairs(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 300))
    states = _fleet(rng, n, float(rng.choice([100.0, 1000.0, 5000.0, 50_000.0])), clusters=int(rng.integers(0, 4)))
    fast, slow = pair_geometry(states, L, W, OFFSET), pair_geometry_dense(states, L, W, OFFSET)
    if fast.min_center_distance + math.hypot(L, W) < 4 * math.hypot(L, W):   # the grid's answer: bit for bit
        _same(fast, slow)
    else:   # the k-d tree's: its centres are computed another way, to the last bit
        assert fast.min_gap == pytest.approx(slow.min_gap) and fast.overlaps.tolist() == slow.overlaps.tolist()
        assert fast.min_center_distance == pytest.approx(slow.min_center_distance)


def test_every_overlap_of_a_pile_up_is_found():
    rng = np.random.default_rng(7)
    states = _fleet(rng, 120, 30.0)   # far more boxes than fit: most of them overlap several others
    fast = pair_geometry(states, L, W, OFFSET)
    assert len(fast.overlaps) > 120
    _same(fast, pair_geometry_dense(states, L, W, OFFSET))


def test_a_fleet_spread_thinner_than_its_grid_still_pairs_its_close_vehicles():
    # two cars side by side and one 50 km away: more grid columns than 4 N, so the cells are sorted by argsort
    states = np.array([[0.0, 0.0, 0.0, 0.0], [0.5, 3.0, 0.0, 0.0], [50_000.0, 0.0, 0.0, 0.0]])
    _same(pair_geometry(states, L, W, OFFSET), pair_geometry_dense(states, L, W, OFFSET))


def test_cell_order_sorts_by_column_then_row():
    rng = np.random.default_rng(0)
    col, row = rng.integers(0, 7, 200), rng.integers(0, 5, 200)
    order = _cell_order(col, row, 7, 5)
    key = col * 5 + row
    assert sorted(order.tolist()) == list(range(200))
    assert np.all(np.diff(key[order]) >= 0)
