"""Every vehicle's route packed into shared arrays (RoutePoints), so that the fleet's reference trajectories are one
kernel call over the fleet (numba) instead of a Python loop over its vehicles.

A route's points (xy, heading, arc length s, speed cap) are appended when the vehicle gets the route; the space of
the routes it replaces is reclaimed by compacting the live ones when the arrays run full.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from codrive_cli.roads.routing import locate_index
from codrive_cli.sim.reference import sample_reference

LOCATE_WINDOW_M = 30.0   # how far ahead of its last point a vehicle is looked for on its route (Route.locate's)


class ReferenceParams(NamedTuple):
    horizon: int        # steps H; references have H + 1 states
    dt: float           # [s]
    accel: float        # [m/s^2] the reference speed rises at most this fast
    decel_stop: float   # [m/s^2] braking toward a stop line
    window_m: float     # [m] LOCATE_WINDOW_M


class RoutePoints:
    """The points of the N vehicles' routes: vehicle i's are rows start[i] : start[i] + count[i] of xy (M, 2) [m],
    heading (M,) [rad], s (M,) [m] and cap (M,) [m/s]; count[i] = 0 without a route."""

    def __init__(self, n: int, room: int = 4096):
        self.start, self.count = np.zeros(n, np.int64), np.zeros(n, np.int64)
        self._allocate(room)
        self.used = 0   # rows filled, live or not

    def _allocate(self, room: int) -> None:
        self.xy, self.heading, self.s, self.cap = np.empty((room, 2)), np.empty(room), np.empty(room), np.empty(room)

    def set(self, vid: int, route, cap: np.ndarray | None) -> None:
        """Vehicle vid's route (roads.routing.Route, or None) with its speed caps (M,) [m/s]."""
        self.count[vid] = 0
        if route is None:
            return
        m = len(route.s)
        if self.used + m > len(self.s):
            self._compact(m)
        rows = slice(self.used, self.used + m)
        self.xy[rows], self.heading[rows], self.s[rows], self.cap[rows] = route.xy, route.heading, route.s, cap
        self.start[vid], self.count[vid] = self.used, m
        self.used += m

    def _compact(self, more: int) -> None:
        """Keep only the live routes, in arrays with room for `more` points and as many again as live ones."""
        old = self.xy, self.heading, self.s, self.cap
        live = int(self.count.sum())
        self._allocate(max(2 * (live + more), len(self.s)))
        at = 0
        for vid in np.flatnonzero(self.count).tolist():
            a, m = int(self.start[vid]), int(self.count[vid])
            for new, was in zip((self.xy, self.heading, self.s, self.cap), old):
                new[at:at + m] = was[a:a + m]
            self.start[vid] = at
            at += m
        self.used = at

    def references(self, following: np.ndarray, progress: np.ndarray, states: np.ndarray, stop_s: np.ndarray,
                   params: ReferenceParams) -> np.ndarray:
        """fleet_references over these routes."""
        return fleet_references(self.xy, self.heading, self.s, self.cap, self.start, self.count, following,
                                progress, states, stop_s, params)


@njit(cache=True)
def fleet_references(xy, heading, s, cap, start, count, following, progress, states, stop_s, params):
    """(N, H+1, 4) reference states of the fleet: a vehicle `following` (N,) bool its route (rows start[i] :
    start[i] + count[i] of the route points xy (M, 2) [m], heading, s, cap (M,)) gets sample_reference from the
    point nearest to it at most params.window_m past progress[i] (updated), toward its stop line stop_s[i] [m]
    (inf: none); any other stays at rest where it is. states: (N, 4) [x m, y m, theta rad, v m/s]."""
    n, horizon = states.shape[0], params.horizon
    refs = np.empty((n, horizon + 1, 4))
    for i in range(n):
        if not following[i]:
            for k in range(horizon + 1):
                refs[i, k, 0], refs[i, k, 1], refs[i, k, 2], refs[i, k, 3] = states[i, 0], states[i, 1], \
                    states[i, 2], 0.0
            continue
        rows = slice(start[i], start[i] + count[i])
        idx = locate_index(xy[rows], s[rows], states[i, 0], states[i, 1], progress[i], params.window_m)
        progress[i] = idx
        refs[i] = sample_reference(xy[rows], heading[rows], s[rows], cap[rows], s[start[i] + idx], states[i, 3],
                                   horizon, params.dt, params.accel, states[i, 2], stop_s[i], params.decel_stop)
    return refs
