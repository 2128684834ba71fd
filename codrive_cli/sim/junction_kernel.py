"""Kernel of junction admission (sim/junctions.py): each vehicle's next passage and how near it is, over the fleet.

At every re-plan only the vehicles at a junction, or near enough to ask for it, take part in admission; this finds
them without a Python loop over the fleet. The arithmetic is that of the per-vehicle walk it replaces, operation
for operation (tests/sim/test_junctions.py).
"""

from __future__ import annotations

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
