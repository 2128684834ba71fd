"""Route stage: vehicles follow their schedule stop by stop; each new first stop gets an A* lane route.

A schedule is a list of (request id, PICKUP | DROPOFF) stops. `assign` installs a new schedule (checking that the
first stop is reachable), `next_stop` re-routes after a stop is served. Routes are bent at both ends to start
and end beside the stops (kerb stops).
"""

from __future__ import annotations

import time

import numpy as np

from codrive_cli.recording.base import ASSIGNED, WAITING
from codrive_cli.roads.routing import attach_ends
from codrive_cli.sim.fleet import PICKUP
from codrive_cli.sim.world import World


class Router:
    def __init__(self, world: World, journal, recorder):
        self.world, self.journal, self.recorder = world, journal, recorder
        self.time_s = 0.0          # wall time spent routing [s]
        self.routes = 0

    def stop_xy(self, rid: int, kind: int) -> np.ndarray:
        req = self.world.requests
        return req.origin[rid] if kind == PICKUP else req.destination[rid]

    def route(self, vid: int, to_xy):
        """A lane route from vehicle vid's pose to to_xy, or None when unreachable."""
        start = time.perf_counter()
        fleet, net, step = self.world.fleet, self.world.network, self.world.scenario.route_step_m
        from_xy, heading = fleet.states[vid, :2], float(fleet.states[vid, 2])
        route = net.route(from_xy, to_xy, heading)
        route = None if route is None else attach_ends(route, from_xy, to_xy, step_m=step)
        self.time_s += time.perf_counter() - start
        self.routes += 1
        return route

    def assign(self, t: float, vid: int, stops: list[tuple[int, int]]) -> bool:
        """Give vehicle vid the schedule `stops` (its on-board drop-offs included). Requests it no longer serves
        go back to waiting. False (and nothing changes) when the first stop cannot be reached by road."""
        fleet, req = self.world.fleet, self.world.requests
        route = self.route(vid, self.stop_xy(*stops[0])) if stops else None
        if stops and route is None:
            self.journal.event(t, f"no road route from vehicle {vid} to request {stops[0][0]}: assignment skipped",
                               kind="unroutable")
            return False
        kept = {rid for rid, _ in stops}
        for rid, kind in fleet.stops[vid]:
            if kind == PICKUP and rid not in kept and req.state[rid] == ASSIGNED:
                req.unassign(rid)
        for rid, kind in stops:
            if kind == PICKUP and req.state[rid] == WAITING:
                req.assign(rid, vid, t)
        fleet.stops[vid] = list(stops)
        fleet.refresh_status(vid)
        fleet.target_xy[vid] = self.stop_xy(*stops[0]) if stops else np.nan
        fleet.set_route(vid, route)
        if route is not None:
            self.recorder.log_route(t, vid, route.xy, "pickup" if stops[0][1] == PICKUP else "dropoff")
        return True

    def next_stop(self, t: float, vid: int) -> None:
        """Route vehicle vid to its (new) first stop, or leave it free when the schedule is done."""
        fleet = self.world.fleet
        fleet.refresh_status(vid)
        if not fleet.stops[vid]:
            fleet.target_xy[vid] = np.nan
            fleet.idle_since[vid] = t
            fleet.set_route(vid, None)
            return
        rid, kind = fleet.stops[vid][0]
        fleet.target_xy[vid] = self.stop_xy(rid, kind)
        route = self.route(vid, fleet.target_xy[vid])
        fleet.set_route(vid, route)
        if route is None:
            self.journal.event(t, f"request {rid}: {'origin' if kind == PICKUP else 'destination'} unreachable from "
                                  f"vehicle {vid}; the vehicle holds", kind="unroutable")
        else:
            self.recorder.log_route(t, vid, route.xy, "pickup" if kind == PICKUP else "dropoff")
