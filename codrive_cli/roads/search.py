"""Shortest-path kernels on the lane graph (CSR arrays), numba-compiled.

Graph in CSR form: indptr (P+1,) int32, indices (E,) int32, weights (E,) float64 [m].
Every edge weight is at least the Euclidean distance between its end nodes, so the Euclidean
heuristic is admissible and consistent and A* returns exact shortest paths.
"""

from __future__ import annotations

import heapq
from typing import NamedTuple

import numpy as np
from numba import njit


class PathResult(NamedTuple):
    """nodes: (L,) int64 node indices from start to goal (empty if unreachable); length_m: [m] (inf if unreachable)."""

    nodes: np.ndarray
    length_m: float


@njit(cache=True)
def _astar(indptr, indices, weights, node_xy, start, goal):
    n = node_xy.shape[0]
    cost = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    gx = node_xy[goal, 0]
    gy = node_xy[goal, 1]
    cost[start] = 0.0
    h0 = np.hypot(node_xy[start, 0] - gx, node_xy[start, 1] - gy)
    heap = [(h0, np.int64(start))]
    while len(heap) > 0:
        _, u = heapq.heappop(heap)
        if closed[u]:
            continue
        if u == goal:
            break
        closed[u] = True
        for e in range(indptr[u], indptr[u + 1]):
            v = np.int64(indices[e])
            if closed[v]:
                continue
            new_cost = cost[u] + weights[e]
            if new_cost < cost[v]:
                cost[v] = new_cost
                parent[v] = u
                h = np.hypot(node_xy[v, 0] - gx, node_xy[v, 1] - gy)
                heapq.heappush(heap, (new_cost + h, v))
    if not np.isfinite(cost[goal]):
        return np.zeros(0, dtype=np.int64), np.inf
    count = 1
    v = goal
    while v != start:
        v = parent[v]
        count += 1
    path = np.empty(count, dtype=np.int64)
    v = goal
    for i in range(count - 1, -1, -1):
        path[i] = v
        v = parent[v]
    return path, cost[goal]


def astar(indptr, indices, weights, node_xy, start: int, goal: int) -> PathResult:
    """A* shortest path from start to goal; node_xy: (P, 2) float64 [m] for the Euclidean heuristic."""
    nodes, length = _astar(indptr, indices, weights, node_xy, np.int64(start), np.int64(goal))
    return PathResult(nodes=nodes, length_m=float(length))

