"""Kernel of leader following (sim/following.py): the stop line behind each vehicle's leader, over the whole fleet.

Vehicles are binned in a grid of square cells two lane half-widths wide, sorted by cell, so the vehicles near a
route sample are found with three binary searches (one per column of the 3 x 3 cells round it); a coarser grid
of cells wider than the look-ahead lists the few vehicles within reach of a vehicle's samples, which its samples
then test instead of the fine grid's cells, and skips the samples where nobody is (Helsinki-200: about a fifth of
the routed vehicles a cycle; the kernel 1.0 -> 0.6 ms a call, and with the lists 0.53 -> 0.37 ms). Route samples
and their interpolation repeat numpy's arange and interp operation for operation (interp's segment found by
walking on from the last sample's), so the stop lines are those of the reference implementation to the bit
(tests/sim/test_following.py).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from codrive_cli.roads.routing import locate_index
from codrive_cli.sim.route_pack import HEADING, LOCATE_WINDOW_M, S, X, Y


class LeaderParams(NamedTuple):
    """The rule's parameters (sim/following.py)."""

    look_ahead_m: float        # how far along its route a vehicle looks for a leader [m]
    sample_m: float            # route sampling for the search [m]
    lane_half_width_m: float   # a rear axle this close to a route sample is on the route [m]
    same_way_rad: float        # a leader's heading is within this of the route's [rad]
    gap_m: float               # bumper gap behind a standing leader [m]
    headway_s: float           # time gap at the follower's speed [s]
    front_m: float             # rear axle to front bumper [m]
    rear_m: float              # rear axle to rear bumper [m]
    decel: float               # comfortable deceleration [m/s^2]


@njit(cache=True)
def leader_stops(states, active, progress, routes_lo, first, size, points, params):
    """(N,) arc length [m] along each vehicle's route where its rear axle is to stop for its leader (inf: none).

    states: (N, 4) [x m, y m, theta rad, v m/s]; active: (N,) bool, the vehicles that look for a leader (they have
    started); progress: (N,) int64 route index to locate each vehicle from; routes_lo, first, size, points: the
    windows of the routes (route_pack.RoutePack, reaching LOCATE_WINDOW_M + look_ahead_m beyond the progress
    index: vehicle i's rows points[first[i]:first[i] + size[i]], [x, y, s, heading], from route index
    routes_lo[i]); params: LeaderParams."""
    n = states.shape[0]
    stop = np.full(n, np.inf)
    if n == 0:
        return stop
    cell = 2.0 * params.lane_half_width_m
    x0, y0 = states[:, 0].min(), states[:, 1].min()
    sorted_keys, by_cell, ny = _grid(states, x0, y0, cell)
    radius2 = params.lane_half_width_m * params.lane_half_width_m
    # a coarse grid, to skip the search where nobody is within reach of the samples at all
    reach = params.look_ahead_m + params.sample_m + params.lane_half_width_m + 1.0
    coarse = reach + 1.0
    sorted_coarse, by_coarse, coarse_ny = _grid(states, x0, y0, coarse)
    nearby = np.empty(n, np.int64)
    for i in range(n):
        if not active[i] or size[i] < 2:
            continue
        route = points[first[i]:first[i] + size[i]]
        s = route[:, S]
        at = locate_index(route[:, X:Y + 1], s, states[i, 0], states[i, 1], progress[i] - routes_lo[i],
                          LOCATE_WINDOW_M)
        s_now = s[at]
        # every sample lies within the route's arc length of s_now + look_ahead_m, so within off + reach of the
        # vehicle (off: its distance from the route point at s_now) and a leader within lane_half_width_m of one
        off = math.sqrt((route[at, X] - states[i, 0]) ** 2 + (route[at, Y] - states[i, 1]) ** 2)
        near = -1   # how many vehicles are within reach, listed in `nearby` by id; -1: not listed (search the grid)
        if off + reach <= coarse:
            near = _within(states[i, 0], states[i, 1], (off + reach) ** 2, i, states, sorted_coarse, by_coarse, x0,
                           y0, coarse, coarse_ny, nearby)
            if near == 0:
                continue
            nearby[:near].sort()
        start = s_now + 0.5
        count = _arange_length(start, min(s_now + params.look_ahead_m, s[-1]) + 1e-9, params.sample_m)
        delta = (start + params.sample_m) - start
        for k in range(count):
            s_at = start if k == 0 else (start + params.sample_m if k == 1 else start + k * delta)
            while at + 1 < s.shape[0] and s[at + 1] <= s_at:     # s[at] <= s_at < s[at + 1]: samples ascend
                at += 1
            x = _interp(s_at, at, s, route[:, X])
            y = _interp(s_at, at, s, route[:, Y])
            heading = _interp(s_at, at, s, route[:, HEADING])
            if near >= 0:
                j = _first_listed(x, y, heading, nearby, near, states, radius2, params.same_way_rad)
            else:
                j = _first_on_lane(x, y, heading, i, states, sorted_keys, by_cell, x0, y0, cell, ny, radius2,
                                   params.same_way_rad)
            if j < 0:
                continue
            v_lead, v_own = _not_below_zero(states[j, 3]), _not_below_zero(states[i, 3])
            along = (states[j, 0] - x) * math.cos(heading) + (states[j, 1] - y) * math.sin(heading)
            stop[i] = (s_at + along - params.rear_m - params.front_m - params.gap_m
                       + v_lead * v_lead / (2.0 * params.decel) - params.headway_s * v_own)
            if math.isfinite(stop[i]):
                break
    return stop


@njit(cache=True)
def _first_on_lane(x, y, heading, me, states, sorted_keys, by_cell, x0, y0, cell, ny, radius2, same_way_rad):
    """The lowest id of a vehicle other than `me` with its rear axle within sqrt(radius2) [m] of (x, y) [m] and its
    heading within same_way_rad of `heading` [rad]; -1 if none."""
    key = _cell_key(x, y, x0, y0, cell, ny)
    best = -1
    for column in (-1, 0, 1):
        lo = np.searchsorted(sorted_keys, key + column * ny - 1, side="left")
        hi = np.searchsorted(sorted_keys, key + column * ny + 1, side="right")
        for k in range(lo, hi):
            j = by_cell[k]
            if j == me or (best >= 0 and j > best):
                continue
            dx, dy = x - states[j, 0], y - states[j, 1]
            if dx * dx + dy * dy > radius2:
                continue
            if abs((states[j, 2] - heading + np.pi) % (2 * np.pi) - np.pi) > same_way_rad:
                continue
            best = j
    return best


@njit(cache=True)
def _first_listed(x, y, heading, nearby, count, states, radius2, same_way_rad):
    """_first_on_lane among the vehicles nearby[:count] (ascending ids: the first that qualifies is the lowest)."""
    for k in range(count):
        j = nearby[k]
        dx, dy = x - states[j, 0], y - states[j, 1]
        if dx * dx + dy * dy > radius2:
            continue
        if abs((states[j, 2] - heading + np.pi) % (2 * np.pi) - np.pi) > same_way_rad:
            continue
        return j
    return -1


@njit(cache=True)
def _within(x, y, radius2, me, states, sorted_keys, by_cell, x0, y0, cell, ny, out):
    """The vehicles other than `me` with their rear axles within sqrt(radius2) <= cell [m] of (x, y) [m], itself
    inside the grid (the 3 x 3 cells round it hold every such vehicle), into out[:count]; returns count."""
    key = _cell_key(x, y, x0, y0, cell, ny)
    count = 0
    for column in (-1, 0, 1):
        lo = np.searchsorted(sorted_keys, key + column * ny - 1, side="left")
        hi = np.searchsorted(sorted_keys, key + column * ny + 1, side="right")
        for k in range(lo, hi):
            j = by_cell[k]
            dx, dy = x - states[j, 0], y - states[j, 1]
            if j != me and dx * dx + dy * dy <= radius2:
                out[count] = j
                count += 1
    return count


@njit(cache=True)
def _grid(states, x0, y0, cell):
    """The rear axles of states (N, 4) in square cells of `cell` [m] from (x0, y0) [m]: (sorted cell keys (N,), the
    vehicles in that order (N,), cells per column)."""
    ny = int((states[:, 1].max() - y0) / cell) + 3
    keys = np.empty(states.shape[0], np.int64)
    for j in range(states.shape[0]):
        keys[j] = _cell_key(states[j, 0], states[j, 1], x0, y0, cell, ny)
    order = np.argsort(keys, kind="mergesort")
    return keys[order], order, ny


@njit(cache=True)
def _cell_key(x, y, x0, y0, cell, ny):
    return int(math.floor((x - x0) / cell)) * ny + int(math.floor((y - y0) / cell))


@njit(cache=True)
def _not_below_zero(v):
    return 0.0 if 0.0 > v else v      # max(v, 0.0), as Python's max picks


@njit(cache=True)
def _arange_length(start, stop, step):
    """len(np.arange(start, stop, step)) for step > 0."""
    length = math.ceil((stop - start) / step)
    return length if length > 0 else 0


@njit(cache=True)
def _interp(x, j, xp, fp):
    """np.interp(x, xp, fp) as numpy computes it, given j, the last index with xp[j] <= x; xp (M,) ascending,
    M >= 2, x >= xp[0]. (Past xp's end, which only a window cut at its route's end has, interp gives fp[-1].)"""
    m = xp.shape[0]
    if x > xp[m - 1] or j >= m - 1:
        return fp[m - 1]
    if xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    value = slope * (x - xp[j]) + fp[j]
    if math.isnan(value):
        value = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(value) and fp[j] == fp[j + 1]:
            value = fp[j]
    return value
