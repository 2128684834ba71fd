"""The fleet's reference trajectories in one kernel over a window of each vehicle's route (ReferencePack).

Why. The plan stage's references were a Python loop of Route.locate and sample_reference per vehicle per cycle
(Helsinki-200: 35,748 calls in 600 s, about 5 % of the loop). One kernel over the fleet needs the routes in shared
arrays; whole routes there cost city-1000 64 MB of peak RSS (a249b6f took such a kernel back), so, as the stop-line
kernels' RoutePack does, only a window of each route is copied in: from the progress index to beyond all that
locating (LOCATE_WINDOW_M) and the horizon's travel read, with SPARE_M more, copied again once outrun. Where a
window ends short of its route's end, everything the kernel reads lies inside it, and a window starts a point before
the progress point, where sample_reference's search from the route's start would stop: so the references and
progress indices are the per-vehicle loop's, bit for bit.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from codrive_cli.roads.routing import locate_index
from codrive_cli.sim.reference import sample_reference
from codrive_cli.sim.route_pack import LOCATE_WINDOW_M, PerVehicle, outruns

X, Y, HEADING, S, CAP = 0, 1, 2, 3, 4   # columns of a window row
SPARE_M = 300.0     # a new window reaches this much beyond what a cycle reads, so it lasts some 10 cycles [m]
MARGIN_M = 1.0      # and what a cycle reads is bounded with this much to spare (rounding) [m]


class ReferenceParams(NamedTuple):
    """What fleet_references needs besides the arrays."""

    horizon: int        # steps H; a reference has H + 1 states
    dt: float           # [s]
    accel: float        # the reference speed rises at most this fast [m/s^2]
    decel_stop: float   # braking toward a stop line [m/s^2]
    window_m: float     # a vehicle is looked for this far past its progress point (LOCATE_WINDOW_M) [m]


class ReferencePack(PerVehicle):
    """A window of each vehicle's route (routing.Route) and its speed caps as rows [x m, y m, heading rad, s m,
    cap m/s]: vehicle i's rows are its route's points lo[i] to lo[i] + size[i] - 1 (whole[i]: to the route's end);
    cap_max[i]: the largest cap of its whole route [m/s], which bounds how far a reference travels."""

    def __init__(self, n: int, spare_m: float = SPARE_M):
        super().__init__(n, 5)
        self.spare_m = float(spare_m)
        self.lo = np.zeros(n, np.int64)
        self.whole = np.ones(n, bool)
        self.cap_max = np.zeros(n)
        self.routes: list = [None] * n
        self.caps: list = [None] * n

    def grow(self, n: int) -> None:
        """Room for n vehicles (rows appended to the fleet), the new ones without a window."""
        more = n - len(self.first)
        if more > 0:
            self.first, self.size = np.concatenate([self.first, np.zeros(more, np.int64)]), \
                np.concatenate([self.size, np.zeros(more, np.int64)])
            self.lo, self.whole = np.concatenate([self.lo, np.zeros(more, np.int64)]), \
                np.concatenate([self.whole, np.ones(more, bool)])
            self.cap_max = np.concatenate([self.cap_max, np.zeros(more)])
            self.routes += [None] * more
            self.caps += [None] * more

    def update(self, routes: list, caps: list, progress: np.ndarray, speeds: np.ndarray,
               params: ReferenceParams) -> None:
        """Bring the windows up to date with the routes (N,) (None: none), their caps, the progress indices (N,)
        and the speeds (N,) [m/s] the references start from: a new route, or a window that this cycle could read
        beyond (short_windows), is copied in afresh."""
        fresh = [i for i, (new, old, cap, had) in enumerate(zip(routes, self.routes, caps, self.caps))
                 if new is not old or cap is not had]
        for i in fresh:
            self.routes[i], self.caps[i] = routes[i], caps[i]
            self.cap_max[i] = 0.0 if routes[i] is None else float(caps[i].max())
            self.size[i] = 0   # copied in below
        short = np.flatnonzero(short_windows(progress, speeds, self.lo, self.first, self.size, self.whole,
                                             self.rows, self.cap_max, params)).tolist()
        for i in sorted(set(fresh).union(short)) if short else fresh:
            route, cap = self.routes[i], self.caps[i]
            if route is None:
                self.lo[i], self.whole[i] = 0, True
                continue
            m = len(route.s)
            here = min(max(int(progress[i]), 0), m - 1)
            # from the point before: sample_reference's search from the route's start stops there
            lo = max(int(route.s.searchsorted(route.s[here], side="left")) - 1, 0)
            reach = read_ahead_m(float(speeds[i]), float(self.cap_max[i]), params) + self.spare_m
            hi = min(int(route.s.searchsorted(route.s[here] + reach, side="right")) + 1, m)
            self.set_columns(i, route.xy[lo:hi], route.heading[lo:hi], route.s[lo:hi], cap[lo:hi])
            self.lo[i], self.whole[i] = lo, hi == m

    def references(self, following: np.ndarray, progress: np.ndarray, states: np.ndarray, stop_s: np.ndarray,
                   params: ReferenceParams) -> np.ndarray:
        """fleet_references over these windows (after `update`)."""
        return fleet_references(self.rows, self.first, self.size, self.lo, following, progress, states, stop_s,
                                params)


@njit(cache=True)
def read_ahead_m(v0, cap_max, params):
    """How far past a vehicle's progress point one cycle's locating and reference read at most [m]: the locate
    window, then the reference's travel, max(v0, 0) dt at its first step and at most cap_max [m/s] dt at each
    later one (sample_reference), with MARGIN_M to spare."""
    return params.window_m + params.dt * (max(v0, 0.0) + params.horizon * cap_max) + MARGIN_M


@njit(cache=True)
def short_windows(progress, speeds, lo, first, size, whole, rows, cap_max, params):
    """(N,) bool: vehicles with a window (size > 0) whose progress index (N,) lies outside it or on its first point
    (unless it starts the route), or whose window ends, short of its route's end, within read_ahead_m of the
    progress point. speeds: (N,) [m/s]; lo, first, size,
    whole, cap_max: (N,) ReferencePack fields; rows: (M, 5) its rows."""
    n = progress.shape[0]
    out = np.zeros(n, np.bool_)
    for i in range(n):
        if size[i] == 0:
            continue
        if outruns(i, progress, lo, first, size, whole, rows, S, read_ahead_m(speeds[i], cap_max[i], params)):
            out[i] = True
        elif lo[i] > 0 and not (rows[first[i], S] < rows[first[i] + progress[i] - lo[i], S]):
            out[i] = True   # the search from the route's start would stop before the window
    return out


@njit(cache=True)
def fleet_references(rows, first, size, lo, following, progress, states, stop_s, params):
    """(N, H+1, 4) reference states [x m, y m, theta rad, v m/s] of the fleet: a vehicle `following` (N,) bool its
    route (its window: rows first[i] : first[i] + size[i] of rows (M, 5), route points from lo[i] on) gets
    sample_reference from its route point nearest to it at most params.window_m past progress[i] (N,), which is
    updated, toward its stop line stop_s[i] [m] (inf: none); any other stays at rest where it is.
    states: (N, 4) [x m, y m, theta rad, v m/s]."""
    n, horizon = states.shape[0], params.horizon
    refs = np.empty((n, horizon + 1, 4))
    for i in range(n):
        if not following[i]:
            for k in range(horizon + 1):
                refs[i, k, 0], refs[i, k, 1], refs[i, k, 2], refs[i, k, 3] = states[i, 0], states[i, 1], \
                    states[i, 2], 0.0
            continue
        w = rows[first[i]:first[i] + size[i]]
        local = locate_index(w[:, X:Y + 1], w[:, S], states[i, 0], states[i, 1], progress[i] - lo[i],
                             params.window_m)
        progress[i] = lo[i] + local
        refs[i] = sample_reference(w[:, X:Y + 1], w[:, HEADING], w[:, S], w[:, CAP], w[local, S], states[i, 3],
                                   horizon, params.dt, params.accel, states[i, 2], stop_s[i], params.decel_stop)
    return refs
