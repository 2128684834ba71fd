"""Fleet state: vehicle arrays, spawning, and the route each vehicle follows."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from codrive_cli.core.states import BACKGROUND, FREE, OFF_MAP, SCRIPTED, STRANDED, TO_DROPOFF, TO_PICKUP
from codrive_cli.roads.routing import Route, make_route
from codrive_cli.sim.reference import speed_caps
from codrive_cli.sim.reference_pack import ReferencePack, ReferenceParams
from codrive_cli.sim.route_pack import LOCATE_WINDOW_M


PICKUP, DROPOFF = 0, 1   # kinds of schedule stop
OFF_MAP_XY = (-1.0e6, -1.0e6)   # where a background row waits while it is not on the map [m] ...
OFF_MAP_SPACING_M = 200.0       # ... such rows this far apart: no pair of them is ever near
THROUGH_M = 60.0                # a route driven through (not ending at rest) gets its speed caps as if it went on


class Fleet:
    """Columnar state of N vehicles; vehicle ids are 0..N-1.

    states: (N, 4) [x m, y m, theta rad, v m/s]; status: (N,) int (FREE / TO_PICKUP / TO_DROPOFF / SCRIPTED);
    request: (N,) id of the request of the next stop, -1 if none; idle_since: (N,) [s];
    odometer / empty_odometer: (N,) distance driven, in total and without a passenger [m].
    stops: per vehicle, its schedule: (request id, PICKUP | DROPOFF) in visiting order; onboard: per vehicle,
    the request ids riding (changed through board / alight, which keep n_onboard (N,) int, their counts).
    A vehicle's route always leads to its first stop.
    With `traffic`, rows taxis..N-1 are background vehicles' (sim/background.py): status HUMAN or CAV on a trip,
    OFF_MAP between trips; `taxis` counts the taxi rows.
    """

    def __init__(self, states: np.ndarray, status: np.ndarray, vehicle, speeds: np.ndarray | None = None,
                 start_at: np.ndarray | None = None):
        n = states.shape[0]
        self.ids = np.arange(n)
        self.states = np.ascontiguousarray(states, dtype=np.float64)
        self.status = np.asarray(status, dtype=np.int64)
        self.request = np.full(n, -1, np.int64)
        self.idle_since = np.zeros(n)
        self.odometer = np.zeros(n)
        self.empty_odometer = np.zeros(n)
        self.stops: list[list[tuple[int, int]]] = [[] for _ in range(n)]
        self.onboard: list[list[int]] = [[] for _ in range(n)]
        self.n_onboard = np.zeros(n, np.int64)
        self.target_xy = np.full((n, 2), np.nan)   # the first stop's point [m], NaN without one
        self.routes: list[Route | None] = [None] * n
        self.progress = np.zeros(n, np.int64)
        self.caps: list[np.ndarray | None] = [None] * n
        self.windows = ReferencePack(n)   # a window of each route and its caps, for the references kernel
        self.vehicle = vehicle
        self.speeds = np.full(n, vehicle.v_ref) if speeds is None else np.asarray(speeds, float)
        self.start_at = np.zeros(n) if start_at is None else np.asarray(start_at, float)
        self.box_limit = None   # (k-d tree of junction nodes, reach m, speed m/s): a cap on routes through boxes
        self.soc: np.ndarray | None = None   # (N,) battery state of charge [-] with fleet.energy (sim/electric.py)
        self.taxis = n

    def add_rows(self, n: int) -> np.ndarray:
        """Append n background rows, off the map (status OFF_MAP); returns their ids."""
        first = len(self)
        rows = np.arange(first, first + n)
        parked = np.column_stack([OFF_MAP_XY[0] - OFF_MAP_SPACING_M * rows, np.full(n, OFF_MAP_XY[1]),
                                  np.zeros(n), np.zeros(n)])
        self.states = np.ascontiguousarray(np.vstack([self.states, parked]))
        self.ids = np.arange(first + n)
        grow = {"status": OFF_MAP, "request": -1, "idle_since": 0.0, "odometer": 0.0, "empty_odometer": 0.0,
                "n_onboard": 0, "progress": 0, "speeds": self.vehicle.v_ref, "start_at": np.inf}
        for name, value in grow.items():
            old = getattr(self, name)
            setattr(self, name, np.concatenate([old, np.full(n, value, old.dtype)]))
        self.target_xy = np.vstack([self.target_xy, np.full((n, 2), np.nan)])
        self.stops += [[] for _ in range(n)]
        self.onboard += [[] for _ in range(n)]
        self.routes += [None] * n
        self.caps += [None] * n
        self.windows.grow(len(self))
        return rows

    def on_map(self) -> np.ndarray:
        """(N,) bool: rows on the map (all but background rows between trips)."""
        return self.status != OFF_MAP

    def background(self) -> np.ndarray:
        """(N,) bool: background rows driving a trip."""
        return np.isin(self.status, BACKGROUND)

    def limit_box_speed(self, box_xy: np.ndarray, reach_m: float, speed: float) -> None:
        """Cap the reference speed at route points within reach_m of any of box_xy (K, 2) [m] (junction nodes)."""
        self.box_limit = (cKDTree(box_xy), float(reach_m), float(speed)) if len(box_xy) else None

    def _limits(self, route: Route) -> np.ndarray:
        limit = np.full(len(route.s), np.inf)
        if self.box_limit is not None:
            tree, reach, speed = self.box_limit
            limit[np.isfinite(tree.query(route.xy, distance_upper_bound=reach)[0])] = speed
        return limit

    def __len__(self) -> int:
        return len(self.ids)

    def occupied(self) -> np.ndarray:
        """(N,) bool: a passenger is on board."""
        return self.n_onboard > 0

    def board(self, vid: int, rid: int) -> None:
        """Request rid gets on vehicle vid."""
        self.onboard[vid].append(rid)
        self.n_onboard[vid] += 1

    def alight(self, vid: int, rid: int) -> None:
        """Request rid gets off vehicle vid."""
        self.onboard[vid].remove(rid)
        self.n_onboard[vid] -= 1

    def refresh_status(self, vid: int) -> None:
        """Status and `request` from the schedule: free, or heading to the first stop's pickup / drop-off."""
        if self.status[vid] in (SCRIPTED, STRANDED):   # neither ever serves again
            return
        stops = self.stops[vid]
        if not stops:
            self.status[vid], self.request[vid] = FREE, -1
        else:
            rid, kind = stops[0]
            self.status[vid], self.request[vid] = (TO_PICKUP if kind == PICKUP else TO_DROPOFF), rid

    def set_route(self, vid: int, route: Route | None, through: bool = False) -> None:
        """Route vehicle vid; through: it drives on past the route's end (a background vehicle leaving the map),
        so its speed caps do not brake it to rest there."""
        self.routes[vid] = route
        self.progress[vid] = 0
        v = self.vehicle
        if route is None:
            self.caps[vid] = None
            return
        s, heading, limit = route.s, route.heading, self._limits(route)
        if through and len(s) > 1:   # caps over the route driven on straight for THROUGH_M, cut back to it
            extra = np.arange(1.0, THROUGH_M + 1.0)
            s = np.concatenate([s, s[-1] + extra])
            heading = np.concatenate([heading, np.full(len(extra), heading[-1])])
            limit = np.concatenate([limit, np.full(len(extra), limit[-1])])
        self.caps[vid] = speed_caps(s, heading, float(self.speeds[vid]), v.lateral_accel_max, v.decel_comfort,
                                    limit)[:len(route.s)]

    def references(self, t: float, horizon: int, dt: float, stop_s: np.ndarray | None = None) -> np.ndarray:
        """(N, horizon+1, 4) reference states: along each route, or holding position; stop_s: (N,) stop lines
        along the routes [m] (inf: none), met at the comfortable deceleration."""
        following = np.fromiter(map(_has_route, self.routes), bool, len(self)) & ~(t < self.start_at - 1e-9)
        stop_s = np.full(len(self), np.inf) if stop_s is None else np.ascontiguousarray(stop_s, dtype=np.float64)
        v = self.vehicle
        params = ReferenceParams(int(horizon), float(dt), 0.7 * v.accel_max, float(v.decel_comfort), LOCATE_WINDOW_M)
        self.windows.update(self.routes, self.caps, self.progress, self.states[:, 3], params)
        return self.windows.references(following, self.progress, self.states, stop_s, params)


def _has_route(route: Route | None) -> bool:
    return route is not None


class FleetSizeError(ValueError):
    """The fleet does not fit the map's stopping places (a scenario error: exit 2 before any work)."""


def spawn_fleet(places, size: int, vehicle, rng: np.random.Generator, min_spacing: float) -> Fleet:
    """Free vehicles at rest at distinct stopping places (sim.requests.StoppingPlaces) >= min_spacing [m] apart.

    Places are tried in a seeded random order and kept when no kept place lies within min_spacing (a hash grid of
    min_spacing cells makes this linear). Raises FleetSizeError naming the map's capacity when fewer fit.
    """
    cell = max(float(min_spacing), 1e-6)
    grid: dict[tuple[int, int], list[int]] = {}
    chosen: list[int] = []
    for k in rng.permutation(len(places.nodes)):
        x, y = places.xy[k]
        cx, cy = int(math.floor(x / cell)), int(math.floor(y / cell))
        near = (c for dx in (-1, 0, 1) for dy in (-1, 0, 1) for c in grid.get((cx + dx, cy + dy), ()))
        if all(math.dist(places.xy[k], places.xy[c]) >= min_spacing for c in near):
            chosen.append(int(k))
            grid.setdefault((cx, cy), []).append(int(k))
            if len(chosen) == size:
                break
    if len(chosen) < size:
        raise FleetSizeError(f"fleet.size={size} does not fit map {places.network.name!r}: it has room for "
                             f"{len(chosen)} vehicles {min_spacing:.1f} m apart at its stopping places "
                             f"({len(places.nodes)} candidate places)")
    heading = places.network.node_heading[places.nodes[chosen]]
    states = np.column_stack([places.xy[chosen], heading, np.zeros(size)])
    return Fleet(states, np.full(size, FREE), vehicle)


def scripted_fleet(scripted, vehicle, step_m: float) -> Fleet:
    """Vehicles that drive user-given paths (safety scenarios): start at path[0] heading along the path."""
    routes = [make_route(np.asarray(spec.path, float), step_m=step_m) for spec in scripted]
    states = np.array([[r.xy[0, 0], r.xy[0, 1], r.heading[0], spec.start_speed] for r, spec in zip(routes, scripted)])
    speeds = np.array([spec.speed or vehicle.v_ref for spec in scripted])
    fleet = Fleet(states, np.full(len(routes), SCRIPTED), vehicle, speeds=speeds,
                  start_at=np.array([spec.start_delay_s for spec in scripted]))
    for vid, route in enumerate(routes):
        fleet.set_route(vid, route)
    return fleet
