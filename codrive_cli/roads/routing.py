"""Smoothed reference paths that vehicles track.

A `Route` is a dense polyline (consecutive points at most `step_m` apart) smoothed with a
Savitzky-Golay filter, with headings taken from the smoothed geometry. It serves both A* routes on
the road graph (`RoadNetwork.route`) and scripted user paths (`make_route` on any polyline).

Headings are *unwrapped* (continuous along the route, the first one in (-pi, pi]); compare them with
vehicle headings through an angle wrap, e.g. `(a - b + pi) % (2 pi) - pi`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from codrive_cli.roads.smoothing import (arc_length, densify, drop_duplicates, gradient, savgol_design, savgol_interp,
                                        unwrap)

_EMPTY_NODES = np.zeros(0, dtype=np.int64)


@njit(cache=True)
def locate_index(route_xy, route_s, x, y, hint, window_m):
    """Index of the route point nearest to (x, y) among those in [hint, hint + window_m].

    route_xy: (M, 2) float64 [m]; route_s: (M,) float64 cumulative arc length [m];
    hint: index to search forward from (clipped to [0, M-1]); window_m: search window [m].
    Searching only forward from the last known index keeps progress monotone even where the route
    passes next to itself (e.g. the opposite lane 3.5 m away).
    """
    m = route_xy.shape[0]
    start = min(max(hint, 0), m - 1)
    s_end = route_s[start] + window_m + 1e-9  # smoothing leaves rounding noise in s
    best = start
    best_d2 = np.inf
    i = start
    while i < m and route_s[i] <= s_end:
        dx = route_xy[i, 0] - x
        dy = route_xy[i, 1] - y
        d2 = dx * dx + dy * dy
        if d2 < best_d2:
            best_d2 = d2
            best = i
        i += 1
    return best


@dataclass(frozen=True, eq=False)
class Route:
    """A smoothed path.

    xy: (M, 2) float64 [m]; consecutive points at most step_m apart.
    heading: (M,) float64 [rad], unwrapped (continuous), heading[0] in (-pi, pi].
    s: (M,) float64 cumulative arc length [m], s[0] = 0.
    nodes: graph node indices the route follows (empty for scripted paths).
    """

    xy: np.ndarray
    heading: np.ndarray
    s: np.ndarray
    nodes: np.ndarray = field(default_factory=lambda: _EMPTY_NODES)

    @property
    def length(self) -> float:
        """Total arc length [m]."""
        return float(self.s[-1])

    def locate(self, xy, hint: int, window_m: float = 30.0) -> int:
        """Index of the nearest route point to xy (2,) [m] within [hint, hint + window_m] (monotone progress)."""
        return int(locate_index(self.xy, self.s, float(xy[0]), float(xy[1]), int(hint), float(window_m)))

    @cached_property
    def kdtree(self) -> cKDTree:
        """KD-tree over all route points, built on first use (global re-localisation)."""
        return cKDTree(self.xy)

    def nearest_index(self, xy) -> int:
        """Index of the nearest route point to xy (2,) [m] over the whole route (no monotonicity)."""
        return int(self.kdtree.query(np.asarray(xy, dtype=np.float64))[1])


def make_route(
    points: np.ndarray, step_m: float = 1.0, window: int = 15, order: int = 3, nodes=None
) -> Route:
    """Densify, smooth and annotate a polyline.

    points: (M, 2) [m]. Consecutive duplicates are dropped; the polyline is densified to <= step_m,
    x and y are Savitzky-Golay filtered with window min(window, M-1) made odd and order
    min(order, window-1); the first and last points stay exact (the vehicle must reach the goal),
    and the smoothed curve is densified again so the <= step_m bound holds on the result.
    Headings come from the smoothed path (unwrapped). Handles M = 1 and 2.
    Compiled kernels (roads/smoothing.py) that compute what scipy.signal.savgol_filter(mode='interp') would.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] == 0:
        raise ValueError("make_route needs at least one point")
    pts = densify(drop_duplicates(np.require(pts, requirements="CW")), float(step_m))   # the kernels' one layout

    m = pts.shape[0]
    win = min(window, m - 1)
    if win % 2 == 0:
        win -= 1
    poly = min(order, win - 1)
    if win >= 3 and poly >= 1:
        smooth = savgol_interp(pts, *savgol_design(win, poly))
        smooth[0], smooth[-1] = pts[0], pts[-1]
        pts = densify(smooth, float(step_m))

    s = arc_length(pts)
    if pts.shape[0] == 1:
        heading = np.zeros(1)
    else:
        heading = unwrap(np.arctan2(gradient(pts[:, 1]), gradient(pts[:, 0])))
        heading -= 2 * math.pi * round(heading[0] / (2 * math.pi))  # first heading in (-pi, pi]
    node_idx = _EMPTY_NODES if nodes is None else np.asarray(nodes, dtype=np.int64)
    return Route(xy=pts, heading=heading, s=s, nodes=node_idx)


def _smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def attach_ends(route: Route, start_xy, goal_xy, ramp_m: float = 15.0, step_m: float = 1.0) -> Route:
    """Bend a lane route so it starts beside start_xy and ends beside goal_xy (e.g. at the kerb).

    The lateral offsets of start_xy and goal_xy from the route's first and last points [m, left positive] are
    blended in and out with a smoothstep over ramp_m [m] (shorter on short routes), along each point's normal.
    Longitudinal offsets are ignored: the route still begins and ends level with its first and last nodes.
    """
    if len(route.xy) < 2:
        return route
    normal = np.column_stack((-np.sin(route.heading), np.cos(route.heading)))  # left of travel
    start_off = float(np.dot(np.asarray(start_xy, float) - route.xy[0], normal[0]))
    goal_off = float(np.dot(np.asarray(goal_xy, float) - route.xy[-1], normal[-1]))
    ramp = max(min(ramp_m, 0.5 * route.length), 1e-6)
    offset = start_off * (1.0 - _smoothstep(route.s / ramp)) + goal_off * _smoothstep((route.s - route.length + ramp) / ramp)
    points = route.xy + normal * offset[:, None]
    return make_route(points, step_m=step_m, window=5, order=2, nodes=route.nodes)


def lead_in(route: Route, pose, start_index: int, ahead_m: float, max_curvature: float,
            step_m: float = 1.0) -> Route | None:
    """The rest of `route` reached from a pose beside it: a cubic Bezier from pose (3,) [x m, y m, theta rad]
    leaving along theta and joining the route ahead_m [m] past start_index along its tangent, then the route on.

    For a vehicle pushed off its route (an evasive plan, a knot in a junction): it drives on from where it stands
    instead of being sent back to a lane node beside or behind it. None where the joint lies behind the pose, past
    the route's end, or the curve bends tighter than max_curvature [1/m] (the bicycle's tan(steer_max) / b).
    """
    s_join = route.s[start_index] + ahead_m
    j = int(np.searchsorted(route.s, s_join))
    if j >= len(route.s) - 1:
        return None
    p0, p3 = np.asarray(pose[:2], float), route.xy[j]
    d0 = np.array([math.cos(pose[2]), math.sin(pose[2])])
    d3 = np.array([math.cos(route.heading[j]), math.sin(route.heading[j])])
    chord = float(np.hypot(*(p3 - p0)))
    if chord < 1e-6 or float(np.dot(p3 - p0, d0)) <= 0.0:
        return None
    arm = chord / 3.0
    p1, p2 = p0 + arm * d0, p3 - arm * d3
    u = np.linspace(0.0, 1.0, max(8, int(math.ceil(3.0 * chord / step_m))))[:, None]
    curve = (1 - u) ** 3 * p0 + 3 * (1 - u) ** 2 * u * p1 + 3 * (1 - u) * u ** 2 * p2 + u ** 3 * p3
    d1 = 3 * ((1 - u) ** 2 * (p1 - p0) + 2 * (1 - u) * u * (p2 - p1) + u ** 2 * (p3 - p2))
    d2 = 6 * ((1 - u) * (p2 - 2 * p1 + p0) + u * (p3 - 2 * p2 + p1))
    speed = np.hypot(d1[:, 0], d1[:, 1])
    curvature = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.maximum(speed, 1e-9) ** 3
    if curvature.max() > max_curvature:
        return None
    points = np.vstack((curve[:-1], route.xy[j:]))
    return make_route(points, step_m=step_m, window=5, order=2, nodes=route.nodes)
