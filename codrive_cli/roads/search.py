"""Shortest-path kernels on the lane graph (CSR arrays), numba-compiled.

Graph in CSR form: indptr (P+1,) int32, indices (E,) int32, weights (E,) float64 [m].
Every edge weight is at least the Euclidean distance between its end nodes, so the Euclidean
heuristic is admissible and consistent and A* returns exact shortest paths.

ALT (A*, landmarks, triangle inequality; Goldberg & Harrelson 2005): with road distances from and to a few
landmarks L, d(v, t) >= d(L, t) - d(L, v) and d(v, t) >= d(v, L) - d(t, L). The largest of these bounds and the
Euclidean one is still consistent, and on city maps it cuts the nodes A* expands about 3x.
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


class Landmarks(NamedTuple):
    """from_l: (L, P) float64 road distance [m] from each landmark to every node; to_l: (L, P) from every node to it."""

    nodes: np.ndarray
    from_l: np.ndarray
    to_l: np.ndarray


NO_LANDMARKS = Landmarks(np.zeros(0, np.int64), np.zeros((0, 0)), np.zeros((0, 0)))


def build_landmarks(graph, node_xy: np.ndarray, count: int = 8) -> Landmarks:
    """`count` landmarks spread by farthest-point selection over node_xy (P, 2) [m], their distance tables.

    graph: (P, P) scipy sparse, directed. Costs 2 x count single-source Dijkstras (scipy, C).
    """
    from scipy.sparse.csgraph import dijkstra

    count = min(count, len(node_xy))
    if count == 0:
        return NO_LANDMARKS
    chosen = [int(np.argmin(node_xy[:, 0] + node_xy[:, 1]))]
    gap = np.hypot(*(node_xy - node_xy[chosen[0]]).T)
    for _ in range(count - 1):
        chosen.append(int(np.argmax(gap)))
        gap = np.minimum(gap, np.hypot(*(node_xy - node_xy[chosen[-1]]).T))
    nodes = np.array(chosen, dtype=np.int64)
    from_l = dijkstra(graph, directed=True, indices=nodes)
    to_l = dijkstra(graph.T.tocsr(), directed=True, indices=nodes)
    return Landmarks(nodes, np.ascontiguousarray(from_l), np.ascontiguousarray(to_l))


@njit(cache=True)
def _astar(indptr, indices, weights, node_xy, from_l, to_l, start, goal):
    n = node_xy.shape[0]
    cost = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    gx = node_xy[goal, 0]
    gy = node_xy[goal, 1]
    n_landmarks = from_l.shape[0]
    from_goal = np.empty(n_landmarks)
    to_goal = np.empty(n_landmarks)
    for k in range(n_landmarks):
        from_goal[k] = from_l[k, goal]
        to_goal[k] = to_l[k, goal]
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
                for k in range(n_landmarks):  # nan (inf - inf: no information) never wins a comparison
                    ahead = from_goal[k] - from_l[k, v]
                    back = to_l[k, v] - to_goal[k]
                    if ahead > h:
                        h = ahead
                    if back > h:
                        h = back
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


@njit(cache=True)
def _path_cost(indptr, indices, weights, nodes):
    total = 0.0
    for i in range(nodes.shape[0] - 1):
        u, v = nodes[i], nodes[i + 1]
        found = np.inf
        for e in range(indptr[u], indptr[u + 1]):
            if indices[e] == v:
                found = weights[e] if weights[e] < found else found
        total += found
    return total


def path_cost(indptr, indices, weights, nodes: np.ndarray) -> float:
    """Sum of the edge weights along consecutive nodes (K,) of a path; inf where two are not linked."""
    return float(_path_cost(indptr, indices, weights, np.asarray(nodes, dtype=np.int64)))


@njit(cache=True)
def _bounded_distances(indptr, indices, weights, sources, target_of, n_targets, limit):
    n = indptr.shape[0] - 1
    out = np.full((sources.shape[0], n_targets), np.inf)
    cost = np.full(n, np.inf)
    touched = np.empty(n, dtype=np.int64)
    for row in range(sources.shape[0]):
        count = 0
        start = np.int64(sources[row])
        cost[start] = 0.0
        touched[count] = start
        count += 1
        heap = [(0.0, start)]
        remaining = n_targets
        while len(heap) > 0:
            d, u = heapq.heappop(heap)
            if d > cost[u]:
                continue  # stale entry
            col = target_of[u]
            if col >= 0 and out[row, col] == np.inf:
                out[row, col] = d
                remaining -= 1
                if remaining == 0:
                    break  # every target settled: the rest of the graph cannot change the answer
            for e in range(indptr[u], indptr[u + 1]):
                v = np.int64(indices[e])
                nd = d + weights[e]
                if nd < cost[v] and nd <= limit:
                    if cost[v] == np.inf:
                        touched[count] = v
                        count += 1
                    cost[v] = nd
                    heapq.heappush(heap, (nd, v))
        for i in range(count):  # reset only what this search touched: O(visited), not O(P), per source
            cost[touched[i]] = np.inf
    return out


def bounded_distances(indptr, indices, weights, sources, targets, limit_m: float = np.inf) -> np.ndarray:
    """Road distances [m] from each source node to each target node, np.inf beyond limit_m or unreachable.

    sources: (S,) int node indices; targets: (D,) int node indices (distinct). One Dijkstra per source that stops
    at limit_m or once every target is settled, and resets only the nodes it touched, so S searches over a city
    cost S x (nodes within limit_m), not S x P; the result is (S, D) float64, never (S, P).
    """
    n = len(indptr) - 1
    targets = np.asarray(targets, dtype=np.int64)
    target_of = np.full(n, -1, dtype=np.int64)
    target_of[targets] = np.arange(len(targets))
    return _bounded_distances(indptr, indices, weights, np.asarray(sources, dtype=np.int64), target_of,
                              len(targets), float(limit_m))


def astar(indptr, indices, weights, node_xy, start: int, goal: int, landmarks: Landmarks = NO_LANDMARKS) -> PathResult:
    """A* shortest path from start to goal; node_xy: (P, 2) float64 [m] for the Euclidean heuristic, landmarks
    (build_landmarks) for the tighter ALT bound."""
    nodes, length = _astar(indptr, indices, weights, node_xy, landmarks.from_l, landmarks.to_l,
                           np.int64(start), np.int64(goal))
    return PathResult(nodes=nodes, length_m=float(length))

