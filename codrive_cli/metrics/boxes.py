"""Oriented-box geometry between vehicles: gaps, overlaps (collisions) and centre distances.

A vehicle's box (codrive_cli.core.boxes) has length L and width W [m] and is centred `offset` [m] ahead of the
state point (the rear axle of the bicycle model) along the heading theta.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from codrive_cli.core.boxes import box_corners, box_gap


class PairGeometry(NamedTuple):
    min_gap: float             # smallest box-to-box distance over all pairs [m] (0 when any overlap; inf if N < 2)
    min_center_distance: float # smallest centre-to-centre distance [m] (inf if N < 2)
    overlaps: np.ndarray       # (K, 2) int64 pairs (i < j) whose boxes overlap


@njit(cache=True)
def _pair_geometry(states, length, width, offset):
    n = states.shape[0]
    corners = np.empty((n, 4, 2))
    for i in range(n):
        box_corners(states[i, 0], states[i, 1], states[i, 2], length, width, offset, corners[i])
    reach = math.hypot(length, width)  # centres further apart than this cannot touch
    min_gap, min_center = np.inf, np.inf
    overlaps = np.empty((0, 2), np.int64)
    hits = []
    for i in range(n):
        ci = (corners[i, 0, 0] + corners[i, 2, 0]) * 0.5, (corners[i, 0, 1] + corners[i, 2, 1]) * 0.5
        for j in range(i + 1, n):
            cj = (corners[j, 0, 0] + corners[j, 2, 0]) * 0.5, (corners[j, 0, 1] + corners[j, 2, 1]) * 0.5
            dc = math.hypot(ci[0] - cj[0], ci[1] - cj[1])
            min_center = min(min_center, dc)
            if dc - reach >= min_gap:
                continue  # the gap is at least dc - reach: cannot beat the current minimum
            gap = box_gap(corners[i], corners[j])
            min_gap = min(min_gap, gap)
            if gap == 0.0:
                hits.append((i, j))
    if len(hits):
        overlaps = np.empty((len(hits), 2), np.int64)
        for k in range(len(hits)):
            overlaps[k, 0], overlaps[k, 1] = hits[k]
    return min_gap, min_center, overlaps


@njit(cache=True)
def _fleet_corners(states, length, width, offset):
    """(N, 4, 2) box corners of every vehicle [m]."""
    corners = np.empty((states.shape[0], 4, 2))
    for i in range(states.shape[0]):
        box_corners(states[i, 0], states[i, 1], states[i, 2], length, width, offset, corners[i])
    return corners


@njit(cache=True)
def _pairs_array(hits):
    """A list of (i, j) tuples as a (K, 2) int64 array."""
    overlaps = np.empty((len(hits), 2), np.int64)
    for k in range(len(hits)):
        overlaps[k, 0], overlaps[k, 1] = hits[k]
    return overlaps


@njit(cache=True)
def _listed_pair_geometry(states, pairs, length, width, offset):
    """Gap and overlap of the listed (i, j) pairs only. pairs: (K, 2) int64."""
    corners = _fleet_corners(states, length, width, offset)
    min_gap = np.inf
    hits = []
    for k in range(pairs.shape[0]):
        i, j = pairs[k, 0], pairs[k, 1]
        gap = box_gap(corners[i], corners[j])
        min_gap = min(min_gap, gap)
        if gap == 0.0:
            hits.append((min(i, j), max(i, j)))
    return min_gap, _pairs_array(hits)


def pair_geometry_dense(states: np.ndarray, length: float, width: float, offset: float) -> PairGeometry:
    """Pairwise geometry by checking all N (N - 1) / 2 pairs (the reference for `pair_geometry`)."""
    return PairGeometry(*_pair_geometry(np.ascontiguousarray(states, dtype=np.float64), length, width, offset))


@njit(cache=True)
def _cell_order(col, row, n_cols, n_rows):
    """Indices (N,) sorting the vehicles by grid cell (col, row): two stable counting passes, rows then columns,
    linear in N + n_cols + n_rows. col, row: (N,) int64 in [0, n_cols) and [0, n_rows)."""
    order = np.arange(col.shape[0])
    for key, size in ((row, n_rows), (col, n_cols)):
        start = np.zeros(size + 1, np.int64)
        for i in range(key.shape[0]):
            start[key[i] + 1] += 1
        for c in range(size):
            start[c + 1] += start[c]
        placed = np.empty_like(order)
        for i in order:
            placed[start[key[i]]] = i
            start[key[i]] += 1
        order = placed
    return order


@njit(cache=True)
def _close_pairs(order, sorted_key, rows, cx, cy, cell, first, second, centre):
    """The pairs (first < second) of centres (cx, cy) [m] closer than `cell` [m] and their distances `centre`,
    from the vehicles `order`ed by grid key (col * rows + row): each pair once, from its own cell and the one
    above, then the three of the next column. Writes up to len(first) pairs; returns how many there are."""
    n = order.shape[0]
    m = 0
    next_column = 0   # first position at or past the cell below-right of vehicle a's (keys only grow with a)
    for a in range(n):
        i, k = order[a], sorted_key[a]
        while next_column < n and sorted_key[next_column] < k + rows - 1:
            next_column += 1
        for b0, last in ((a + 1, k + 1), (next_column, k + rows + 1)):
            b = b0
            while b < n and sorted_key[b] <= last:
                j = order[b]
                b += 1
                dc = math.hypot(cx[i] - cx[j], cy[i] - cy[j])
                if dc < cell:
                    if m < first.shape[0]:
                        first[m], second[m], centre[m] = min(i, j), max(i, j), dc
                    m += 1
    return m


@njit(cache=True)
def _grid_pair_geometry(states, length, width, offset, cell):
    """Pairwise geometry from a uniform grid of `cell` [m] over the box centres: every pair whose centres lie
    closer than `cell` is examined. Exact whenever the nearest centres are closer than cell - reach; returns
    found=False otherwise (the caller falls back to a k-d tree).

    The close pairs and their centre distances come first; then the box gap of the nearest centres, which bounds
    the smallest gap, so that only the pairs whose bounding circles come closer than it are tested exactly.
    """
    n = states.shape[0]
    corners = _fleet_corners(states, length, width, offset)
    cx, cy = np.empty(n), np.empty(n)
    for i in range(n):
        cx[i] = 0.5 * (corners[i, 0, 0] + corners[i, 2, 0])
        cy[i] = 0.5 * (corners[i, 0, 1] + corners[i, 2, 1])
    x0, y0 = cx.min(), cy.min()
    rows, cols = int((cy.max() - y0) / cell) + 3, int((cx.max() - x0) / cell) + 3
    col, row, key = np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int64)
    for i in range(n):
        col[i], row[i] = int((cx[i] - x0) / cell) + 1, int((cy[i] - y0) / cell) + 1
        key[i] = col[i] * rows + row[i]
    # counting sort unless the fleet is spread so thin that the grid outgrows it
    order = _cell_order(col, row, cols, rows) if max(rows, cols) <= 4 * n + 64 else np.argsort(key)
    sorted_key = key[order]
    room = 4 * n
    while True:
        first, second, centre = np.empty(room, np.int64), np.empty(room, np.int64), np.empty(room)
        m = _close_pairs(order, sorted_key, rows, cx, cy, cell, first, second, centre)
        if m <= room:
            break
        room = m
    min_center, nearest = np.inf, -1
    for q in range(m):
        if centre[q] < min_center:
            min_center, nearest = centre[q], q
    reach = math.sqrt(length * length + width * width)
    min_gap = np.inf
    hits = []
    if nearest >= 0:   # the nearest centres' gap first: it bounds the smallest gap, which prunes the rest
        min_gap = box_gap(corners[first[nearest]], corners[second[nearest]])
        if min_gap == 0.0:
            hits.append((first[nearest], second[nearest]))
    for q in range(m):
        if q == nearest or centre[q] - reach >= min_gap:
            continue   # the gap is at least centre - reach: cannot beat the current minimum
        gap = box_gap(corners[first[q]], corners[second[q]])
        min_gap = min(min_gap, gap)
        if gap == 0.0:
            hits.append((first[q], second[q]))
    found = min_center + reach < cell
    return found, min_gap, min_center, _pairs_array(hits)


def pair_geometry(states: np.ndarray, length: float, width: float, offset: float) -> PairGeometry:
    """Pairwise geometry of a fleet. states: (N, 4) [x m, y m, theta rad, v m/s].

    Linear in N. Only pairs whose centres lie within (nearest centre distance + box diagonal) can hold the
    smallest gap or an overlap, so only those are tested exactly: from a grid of four box diagonals in the usual,
    dense case (counting-sorted by cell), else from a k-d tree.
    """
    states = np.ascontiguousarray(states, dtype=np.float64)
    n = states.shape[0]
    if n < 2:
        return PairGeometry(np.inf, np.inf, np.empty((0, 2), np.int64))
    reach = math.hypot(length, width)
    found, min_gap, min_center, overlaps = _grid_pair_geometry(states, length, width, offset, 4.0 * reach)
    if not found:
        centres = states[:, :2] + offset * np.column_stack((np.cos(states[:, 2]), np.sin(states[:, 2])))
        tree = cKDTree(centres)
        nearest, _ = tree.query(centres, k=2)
        min_center = float(nearest[:, 1].min())
        pairs = tree.query_pairs(min_center + reach + 1e-9, output_type="ndarray").astype(np.int64)
        min_gap, overlaps = _listed_pair_geometry(states, pairs.reshape(-1, 2), length, width, offset)
    if len(overlaps):
        overlaps = overlaps[np.lexsort((overlaps[:, 1], overlaps[:, 0]))]
    return PairGeometry(float(min_gap), float(min_center), overlaps)
