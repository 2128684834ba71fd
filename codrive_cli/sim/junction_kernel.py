"""Kernels of junction admission (sim/junctions.py): each vehicle's next passage and how near it is, over the fleet;
a route's passages; where two passage paths meet; whether a lane is occupied.

At every re-plan only the vehicles at a junction, or near enough to ask for it, take part in admission; these find
them without a Python loop over the fleet, and answer admission's geometric questions about them. The arithmetic is
that of the numpy and Python code they replace, operation for operation, so the answers are the same to the bit
(tests/sim/test_junctions.py).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from codrive_cli.roads.routing import locate_index
from codrive_cli.sim.route_pack import LOCATE_WINDOW_M, S, X, Y

S_IN, S_TAIL = 0, 1   # columns of a passage row: arc length [m] of its entry, and of its tail (junctions.Passage)


class ApproachParams(NamedTuple):
    """How near a vehicle asks (sim/junctions.py)."""

    front_m: float             # rear axle to front bumper [m]
    decel: float               # comfortable deceleration [m/s^2]
    replan_s: float            # re-plan period [s]
    approach_margin_m: float   # asks this much before its braking distance plus one re-plan [m]


class NextPassages(NamedTuple):
    """Per vehicle (N,): its next passage, the first whose tail its rear axle has not passed (the index among its
    route's passages; -1: none, or no route), and, where there is one, the rear axle's arc length along the route
    [m], the gap [m] from the front bumper to the passage's entry (<= 0: across it) and the reach [m] within which
    it asks (its braking distance at the comfortable deceleration, one re-plan at its speed, and the margin)."""

    passage: np.ndarray
    s_now: np.ndarray
    gap: np.ndarray
    reach: np.ndarray


@njit(cache=True)
def next_passages(states, progress, routes_lo, route_first, route_size, route_rows, passage_first, passage_size,
                  passage_rows, params):
    """NextPassages of the fleet.

    states: (N, 4) [x m, y m, theta rad, v m/s]; progress: (N,) int64 route index to locate each vehicle from;
    routes_lo, route_first, route_size, route_rows: the windows of the routes (route_pack.RoutePack, rows [x, y, s,
    heading] from route index routes_lo[i]); passage_first, passage_size, passage_rows: each route's passages in
    route order (a route_pack.PerVehicle of rows [s_in, s_tail]); params: ApproachParams."""
    n = states.shape[0]
    passage = np.full(n, -1, np.int64)
    s_now = np.full(n, np.nan)
    gap = np.full(n, np.nan)
    reach = np.full(n, np.nan)
    for i in range(n):
        if passage_size[i] == 0 or route_size[i] == 0:
            continue
        route = route_rows[route_first[i]:route_first[i] + route_size[i]]
        s = route[:, S]
        here = s[locate_index(route[:, X:Y + 1], s, states[i, 0], states[i, 1], progress[i] - routes_lo[i],
                              LOCATE_WINDOW_M)]
        for k in range(passage_size[i]):
            row = passage_rows[passage_first[i] + k]
            if row[S_TAIL] > here:
                v = 0.0 if 0.0 > states[i, 3] else states[i, 3]      # max(v, 0.0), as Python's max picks
                passage[i], s_now[i] = k, here
                gap[i] = row[S_IN] - here - params.front_m
                reach[i] = v * v / (2.0 * params.decel) + v * params.replan_s + params.approach_margin_m
                break
    return NextPassages(passage, s_now, gap, reach)


@njit(cache=True)
def passage_indices(route_xy, route_s, nodes, labels, node_xy, tail_m):
    """(K, 4) int64 rows [junction, i_in, i_out, i_tail] of a route's passages, in route order: one per run of its
    nodes in one junction, entered at the route point nearest the run's first node and left at the one nearest its
    last, its tail tail_m [m] on (clipped to the route's end).

    route_xy: (M, 2) [m], route_s: (M,) [m], M >= 2; nodes: (P,) int64 graph nodes the route follows; labels: (Q,)
    int64 junction per graph node (-1: none); node_xy: (Q, 2) [m]."""
    p = nodes.shape[0]
    out = np.empty((p, 4), np.int64)
    s_node = np.empty(p)             # arc length along the nodes: a search window for locating them on the route
    if p:
        s_node[0] = 0.0
    for k in range(1, p):
        s_node[k] = s_node[k - 1] + math.hypot(node_xy[nodes[k], 0] - node_xy[nodes[k - 1], 0],
                                               node_xy[nodes[k], 1] - node_xy[nodes[k - 1], 1])
    count, hint, s_hint, a = 0, 0, 0.0, 0
    while a < p:
        junction = labels[nodes[a]]
        if junction < 0:
            a += 1
            continue
        b = a
        while b + 1 < p and labels[nodes[b + 1]] == junction:
            b += 1
        i_in = locate_index(route_xy, route_s, node_xy[nodes[a], 0], node_xy[nodes[a], 1], hint,
                            s_node[a] - s_hint + 10.0)
        i_out = locate_index(route_xy, route_s, node_xy[nodes[b], 0], node_xy[nodes[b], 1], i_in,
                             s_node[b] - s_node[a] + 10.0)
        i_tail = np.searchsorted(route_s, route_s[i_out] + tail_m)
        out[count] = (junction, i_in, i_out, min(i_tail, route_s.shape[0] - 1))
        count += 1
        hint, s_hint, a = i_out, s_node[b], b + 1
    return out[:count]


@njit(cache=True)
def close_span(path_a, path_b, clearance2):
    """Where polylines path_a (K, 2) and path_b (L, 2) [m] come closer than sqrt(clearance2) [m]: (the first such
    index on path_a, the last on path_b), (-1, -1) where they stay apart."""
    first, last = -1, -1
    for i in range(path_a.shape[0]):
        for j in range(path_b.shape[0]):
            dx, dy = path_a[i, 0] - path_b[j, 0], path_a[i, 1] - path_b[j, 1]
            if dx * dx + dy * dy < clearance2:
                if first < 0:
                    first = i
                if j > last:
                    last = j
    return first, last


@njit(cache=True)
def closest_pair(path_a, path_b):
    """(i, j): the points of polylines path_a (K, 2) and path_b (L, 2) [m], K, L >= 1, closest to each other (the
    first such pair in row-major order, as numpy's argmin over their distance matrix)."""
    best, bi, bj = np.inf, 0, 0
    for i in range(path_a.shape[0]):
        for j in range(path_b.shape[0]):
            dx, dy = path_a[i, 0] - path_b[j, 0], path_a[i, 1] - path_b[j, 1]
            d2 = dx * dx + dy * dy
            if d2 < best:
                best, bi, bj = d2, i, j
    return bi, bj


@njit(cache=True)
def occupied_near(points, states, occupied, vid, radius):
    """Whether an occupying vehicle (occupied (N,) bool) other than vid has its rear axle (states (N, 4) [x m, y m,
    ...]) within radius [m] of any of points (K, 2) [m]."""
    radius2 = radius * radius
    for j in range(states.shape[0]):
        if j == vid or not occupied[j]:
            continue
        for k in range(points.shape[0]):
            dx, dy = points[k, 0] - states[j, 0], points[k, 1] - states[j, 1]
            if dx * dx + dy * dy <= radius2:
                return True
    return False
