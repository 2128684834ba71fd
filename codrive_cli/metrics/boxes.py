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
def _grid_pair_geometry(states, length, width, offset, cell):
    """Pairwise geometry from a uniform grid of `cell` [m] over the box centres: every pair whose centres lie
    closer than `cell` is examined (3 x 3 neighbouring cells). Exact whenever the nearest centres are closer than
    cell - reach; returns found=False otherwise (the caller falls back to a k-d tree)."""
    n = states.shape[0]
    corners = _fleet_corners(states, length, width, offset)
    cx, cy = np.empty(n), np.empty(n)
    for i in range(n):
        cx[i] = 0.5 * (corners[i, 0, 0] + corners[i, 2, 0])
        cy[i] = 0.5 * (corners[i, 0, 1] + corners[i, 2, 1])
    x0, y0 = cx.min(), cy.min()
    rows = int((cy.max() - y0) / cell) + 3
    key = np.empty(n, np.int64)
    for i in range(n):
        key[i] = (int((cx[i] - x0) / cell) + 1) * rows + int((cy[i] - y0) / cell) + 1
    order = np.argsort(key)
    sorted_key = key[order]
    reach = math.sqrt(length * length + width * width)
    min_gap, min_center = np.inf, np.inf
    hits = []
    for a in range(n):
        i = order[a]
        for dxc in (-1, 0, 1):
            for dyc in (-1, 0, 1):
                k = key[i] + dxc * rows + dyc
                b = np.searchsorted(sorted_key, k)
                while b < n and sorted_key[b] == k:
                    j = order[b]
                    b += 1
                    if j <= i:
                        continue
                    dc = math.hypot(cx[i] - cx[j], cy[i] - cy[j])
                    if dc >= cell:
                        continue
                    min_center = min(min_center, dc)
                    if dc - reach >= min_gap:
                        continue
                    gap = box_gap(corners[i], corners[j])
                    min_gap = min(min_gap, gap)
                    if gap == 0.0:
                        hits.append((min(i, j), max(i, j)))
    found = min_center + reach < cell
    return found, min_gap, min_center, _pairs_array(hits)


def pair_geometry(states: np.ndarray, length: float, width: float, offset: float) -> PairGeometry:
    """Pairwise geometry of a fleet. states: (N, 4) [x m, y m, theta rad, v m/s].

    Linear in N. Only pairs whose centres lie within (nearest centre distance + box diagonal) can hold the
    smallest gap or an overlap, so only those are tested exactly: from a grid of four box diagonals in the usual,
    dense case, else from a k-d tree.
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
    order = np.lexsort((overlaps[:, 1], overlaps[:, 0])) if len(overlaps) else np.zeros(0, np.int64)
    return PairGeometry(float(min_gap), float(min_center), overlaps[order])
