"""Idle vehicles make way: a free vehicle standing in the path of a blocked busy one drives on to a kerb place
with room (`fleet.make_way_after_s`, with `fleet.wait_at: kerb`).

Why. Vehicles drive forward only, and the planner keeps the authors' collision ellipse (about 10 x 5.7 m with its
margin) around every other vehicle. A taxi stopped at the kerb less than about 10 m behind another cannot pull out
past it without reversing; a free taxi that ended its trip angled into the lane narrows it below what the ellipse
lets a follower pass. Free taxis wait where they last stopped for as long as nobody dispatches them, so each such
spot traps its neighbour for good: on city-1000 after 15 minutes, 40 busy vehicles had not moved for 5 minutes,
21 of them at the kerb, most behind a free taxi parked 8-10 m ahead. Real taxis move up; so do ours.

A busy vehicle (heading to a pickup or a drop-off) that has stood for `make_way_after_s` away from its stop looks
along its route ahead: every free, standing vehicle whose collision ellipse (the planner's, margin included) holds
one of its circles at some point of the next `LOOK_AHEAD_M` is sent on to the kerb place nearest a point
`MOVE_ON_M` ahead of it that has no standing vehicle within `ROOM_M` (the first of several distances that offers
one, among the places within `PLACE_SEARCH_M` of each point, nearest first), and which it can reach by road.
Where idle taxis fill every such place (city-1000: about 750 of them wait at the kerb, and the places 40-160 m
ahead of a blocking taxi all had a neighbour within 12 m, so it stayed and a queue of 25 grew behind it), it takes
the first place whose own spot is free (nobody standing within `SPOT_M`). It stays free (any dispatch takes it
over); each vehicle moves at most once per `REPEAT_S`.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from codrive_cli.core.states import FREE, ON_A_ERRAND, STANDING_SPEED
from codrive_cli.planning.admm.collision import geometry_for
from codrive_cli.planning.options import PLANNER_OPTIONS, Collision

LOOK_AHEAD_M = 14.0    # a blocked vehicle's route looked along, from its rear axle [m]
MOVE_ON_M = (40.0, 60.0, 80.0, 100.0, 130.0, 160.0)   # a vehicle making way heads for the kerb this far ahead [m]
ROOM_M = 12.0          # a kerb place with no standing vehicle this close leaves room to pull out [m]
SPOT_M = 6.0           # ... and one with none this close is free to stop at (the fallback) [m]
PLACE_SEARCH_M = 10.0  # kerb places this close to each point ahead are tried, nearest first [m]
REPEAT_S = 20.0        # a vehicle makes way at most once per this long [s]


class MakeWay:
    """Stage, every re-plan: the rule of the module docstring (nothing unless fleet.make_way_after_s is set and
    vehicles wait at the kerb)."""

    name, clock, after_step = "make_way", "planning", False

    def __init__(self, world, router, journal, recorder):
        self.world, self.router, self.journal, self.recorder = world, router, journal, recorder
        sc = world.scenario
        self.every = sc.timing.replan_steps
        self.after_s = sc.fleet.make_way_after_s
        o = PLANNER_OPTIONS[sc.planner.name].model_validate(dict(sc.planner.options or {}))
        collision = getattr(o, "collision", Collision())   # `independent` has none: the authors'
        geom = geometry_for(collision, sc.vehicle.wheelbase)   # the planner's
        self.offsets = np.array([geom.front_offset, geom.rear_offset])   # ego circles along the heading [m]
        # the other's ellipse, margin included [m], and its centre ahead of its rear axle [m]
        self.semi_axes = (1.0 + geom.margin) * np.array([geom.semi_major, geom.semi_minor])
        self.centre_m = geom.ellipse_offset
        self.reach_m = LOOK_AHEAD_M + self.offsets.max() + self.semi_axes[0] + self.centre_m
        n = len(world.fleet)
        self.standing_since = np.zeros(n)
        self.moved_at = np.full(n, -np.inf)
        self.places_tree = cKDTree(world.places.xy) if len(world.places.xy) else None
        self.moves = 0

    @property
    def active(self) -> bool:
        return self.after_s is not None and self.world.scenario.fleet.wait_at == "kerb" and self.places_tree is not None

    def __call__(self, t: float) -> int:
        """Send free vehicles out of blocked vehicles' way; returns how many were sent."""
        if not self.active:
            return 0
        fleet = self.world.fleet
        states = fleet.states
        standing = np.abs(states[:, 3]) < STANDING_SPEED
        self.standing_since[~standing] = t
        busy = np.isin(fleet.status, ON_A_ERRAND)
        radius = self.world.scenario.requests.pickup_radius
        away = ~(np.hypot(*(states[:, :2] - fleet.target_xy).T) <= radius)
        blocked = np.flatnonzero(busy & standing & away & (t - self.standing_since >= self.after_s))
        idle = np.flatnonzero((fleet.status == FREE) & standing & (t - self.moved_at >= REPEAT_S))
        if not blocked.size or not idle.size:
            return 0
        idle_tree = cKDTree(states[idle, :2])
        in_way: set[int] = set()
        for vid in map(int, blocked):
            route = fleet.routes[vid]
            if route is None or len(route.xy) < 2:
                continue
            lo = int(fleet.progress[vid])
            hi = int(route.s.searchsorted(route.s[lo] + LOOK_AHEAD_M))
            path = np.column_stack((route.xy[lo:hi + 1], route.heading[lo:hi + 1]))
            for j in idle_tree.query_ball_point(states[vid, :2], self.reach_m):
                if self._in_way(path, states[idle[j]]):
                    in_way.add(int(idle[j]))
        if not in_way:
            return 0
        standing_tree = cKDTree(states[standing, :2])
        sent = 0
        for vid in sorted(in_way):
            self.moved_at[vid] = t
            target = room_ahead(self.world.places.xy, self.places_tree, states[vid], standing_tree)
            route = None if target is None else self.router.route(vid, target)
            if route is None:
                continue
            fleet.set_route(vid, route)
            self.recorder.log_route(t, vid, route.xy, "make_way")
            sent += 1
        if sent:
            self.moves += sent
            self.journal.event(t, f"{sent} idle vehicles moved on out of blocked vehicles' way", kind="make_way")
        return sent

    def metrics(self) -> dict:
        return {"make_way_moves": self.moves}

    def _in_way(self, path: np.ndarray, other: np.ndarray) -> bool:
        """Whether an ego circle at some pose of path (M, 3) [x m, y m, theta rad] lies inside the collision
        ellipse of a vehicle standing at `other` (>= 3,) [x, y, theta, ...] (rear-axle poses)."""
        c, s = np.cos(path[:, 2]), np.sin(path[:, 2])
        circles = path[:, None, :2] + self.offsets[None, :, None] * np.stack((c, s), axis=1)[:, None, :]
        co, so = np.cos(other[2]), np.sin(other[2])
        d = circles.reshape(-1, 2) - (other[:2] + self.centre_m * np.array([co, so]))
        lon, lat = d @ np.array([co, so]), d @ np.array([-so, co])
        return bool(((lon / self.semi_axes[0]) ** 2 + (lat / self.semi_axes[1]) ** 2 < 1.0).any())


def room_ahead(places: np.ndarray, places_tree: cKDTree, state: np.ndarray, standing_tree: cKDTree) -> np.ndarray | None:
    """The kerb place (of places (P, 2) [m], in places_tree) nearest a point MOVE_ON_M ahead of `state` (the first
    distance that works, places within PLACE_SEARCH_M of it) with no standing vehicle (standing_tree) within
    ROOM_M, else the first with none within SPOT_M, or None."""
    heading = np.array([np.cos(state[2]), np.sin(state[2])])
    points = state[:2] + np.multiply.outer(MOVE_ON_M, heading)
    candidates = []
    for point, near in zip(points, places_tree.query_ball_point(points, PLACE_SEARCH_M)):
        near = np.asarray(near, dtype=np.int64)
        candidates.append(near[np.argsort(np.hypot(*(places[near] - point).T), kind="stable")])
    candidates = np.concatenate(candidates)
    for room in (ROOM_M, SPOT_M):
        free = np.flatnonzero(standing_tree.query_ball_point(places[candidates], room, return_length=True) == 0)
        if len(free):
            return places[candidates[free[0]]]
    return None
