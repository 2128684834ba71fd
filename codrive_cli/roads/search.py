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
    """from_l: (P, L) float64 road distance [m] from each landmark to every node; to_l: (P, L) from every node to
    it. Node-major: the bounds of one node, read on every relaxation, share a cache line."""

    nodes: np.ndarray
    from_l: np.ndarray
    to_l: np.ndarray


NO_LANDMARKS = Landmarks(np.zeros(0, np.int64), np.zeros((0, 0)), np.zeros((0, 0)))


class SearchWorkspace(NamedTuple):
    """Scratch arrays of `astar` on a graph of P nodes and E edges, reused from one search to the next.

    cost (P,) [m] inf, parent (P,) -1 and closed (P,) False between searches: a search resets only the nodes it
    labelled, listed in touched (P,). heap_key (E + 1,) [m] and heap_node (E + 1,): the open list's heap (an edge
    is relaxed at most once, from its closed tail, so it never holds more). Not for concurrent searches (the
    kernel holds the GIL).
    """

    cost: np.ndarray
    parent: np.ndarray
    closed: np.ndarray
    touched: np.ndarray
    heap_key: np.ndarray
    heap_node: np.ndarray


def search_workspace(nodes: int, edges: int) -> SearchWorkspace:
    """A fresh SearchWorkspace for a graph of `nodes` nodes and `edges` edges."""
    return SearchWorkspace(np.full(nodes, np.inf), np.full(nodes, -1, np.int64), np.zeros(nodes, np.bool_),
                           np.empty(nodes, np.int64), np.empty(edges + 1), np.empty(edges + 1, np.int64))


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
    return Landmarks(nodes, np.ascontiguousarray(from_l.T), np.ascontiguousarray(to_l.T))


@njit(cache=True, inline="always")
def _before(key_a, node_a, key_b, node_b):
    """(key_a, node_a) < (key_b, node_b) as Python orders tuples: by key, ties by node."""
    return key_a < key_b or (key_a == key_b and node_a < node_b)


@njit(cache=True, inline="always")
def _heap_push(key, node, size, k, v):
    """Add (k, v) to the binary min-heap key / node of `size` entries; returns the new size."""
    i = size
    while i > 0:
        up = (i - 1) // 2
        if not _before(k, v, key[up], node[up]):
            break
        key[i], node[i] = key[up], node[up]
        i = up
    key[i], node[i] = k, v
    return size + 1


@njit(cache=True, inline="always")
def _heap_pop(key, node, size):
    """Remove the least (key, node) entry of the heap: returns (its node, the new size)."""
    top = node[0]
    size -= 1
    if size > 0:
        k, v = key[size], node[size]
        i = 0
        while True:
            c = 2 * i + 1
            if c >= size:
                break
            if c + 1 < size and _before(key[c + 1], node[c + 1], key[c], node[c]):
                c += 1
            if not _before(key[c], node[c], k, v):
                break
            key[i], node[i] = key[c], node[c]
            i = c
        key[i], node[i] = k, v
    return top, size


@njit(cache=True)
def _astar(indptr, indices, weights, node_xy, from_l, to_l, start, goal, cost, parent, closed, touched, heap_key,
           heap_node):
    """A* from start to goal with the Euclidean and landmark bounds: (path (L,) int64, cost [m]).

    The open list pops the least (f, node) pair as a heap of Python tuples would, so the search expands the same
    nodes in the same order whatever the heap's layout. Its least new entry waits outside the heap (held): along a
    lane it is usually the next one expanded, which then costs no heap push and pop. The workspace arrays are
    reset on return (SearchWorkspace).
    """
    gx = node_xy[goal, 0]
    gy = node_xy[goal, 1]
    n_landmarks = from_l.shape[1]
    from_goal = np.empty(n_landmarks)
    to_goal = np.empty(n_landmarks)
    for k in range(n_landmarks):
        from_goal[k] = from_l[goal, k]
        to_goal[k] = to_l[goal, k]
    cost[start] = 0.0
    touched[0] = start
    labelled = 1
    size = 0   # the open list: the heap and the held entry, if any
    held, held_key, held_node = True, np.hypot(node_xy[start, 0] - gx, node_xy[start, 1] - gy), np.int64(start)
    while held or size > 0:
        if held and (size == 0 or _before(held_key, held_node, heap_key[0], heap_node[0])):
            u, held = held_node, False
        else:
            u, size = _heap_pop(heap_key, heap_node, size)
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
                if cost[v] == np.inf:
                    touched[labelled] = v
                    labelled += 1
                cost[v] = new_cost
                parent[v] = u
                h = np.hypot(node_xy[v, 0] - gx, node_xy[v, 1] - gy)
                for k in range(n_landmarks):  # nan (inf - inf: no information) never wins a comparison
                    ahead = from_goal[k] - from_l[v, k]
                    back = to_l[v, k] - to_goal[k]
                    if ahead > h:
                        h = ahead
                    if back > h:
                        h = back
                f = new_cost + h
                if not held:
                    held, held_key, held_node = True, f, v
                elif _before(f, v, held_key, held_node):
                    size = _heap_push(heap_key, heap_node, size, held_key, held_node)
                    held_key, held_node = f, v
                else:
                    size = _heap_push(heap_key, heap_node, size, f, v)
    total = cost[goal]
    if np.isfinite(total):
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
    else:
        path = np.zeros(0, dtype=np.int64)
    for i in range(labelled):
        v = touched[i]
        cost[v], parent[v], closed[v] = np.inf, -1, False
    return path, total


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


def astar(indptr, indices, weights, node_xy, start: int, goal: int, landmarks: Landmarks = NO_LANDMARKS,
          workspace: SearchWorkspace | None = None) -> PathResult:
    """A* shortest path from start to goal; node_xy: (P, 2) float64 [m] for the Euclidean heuristic, landmarks
    (build_landmarks) for the tighter ALT bound, workspace (search_workspace) to reuse between searches (a fresh
    one otherwise)."""
    if workspace is None:
        workspace = search_workspace(len(node_xy), len(indices))
    nodes, length = _astar(indptr, indices, weights, node_xy, landmarks.from_l, landmarks.to_l,
                           np.int64(start), np.int64(goal), *workspace)
    return PathResult(nodes=nodes, length_m=float(length))
