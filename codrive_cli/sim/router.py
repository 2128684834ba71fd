"""Route stage: vehicles follow their schedule stop by stop; each new first stop gets an A* lane route.

A schedule is a list of (request id, PICKUP | DROPOFF) stops. `assign` installs a new schedule (checking that the
first stop is reachable), `next_stop` re-routes after a stop is served. Routes are bent at both ends to start
and end beside the stops (kerb stops).
"""

from __future__ import annotations

import math
import time

import numpy as np

from codrive_cli.core.states import ASSIGNED, SCRIPTED, WAITING
from codrive_cli.roads.routing import attach_ends, lead_in, make_route
from codrive_cli.sim.fleet import PICKUP
from codrive_cli.sim.world import World

REJOIN_AHEAD_M = (6.0, 10.0, 15.0, 22.0)   # where an off-route vehicle may rejoin its route ahead [m]
PULL_OVER_M = 20.0   # a free vehicle this close to its route's (kerb) end finishes pulling over [m]


class Router:
    """Installs schedules and routes for the stages that need them; counts its wall time, which the episode books
    under wall_routing_s whichever stage asked."""

    def __init__(self, world: World, journal, recorder):
        self.world, self.journal, self.recorder = world, journal, recorder
        self.time_s = 0.0          # wall time spent routing [s]
        self.routes = 0
        self._recovered: dict[int, float] = {}   # vehicle -> last re-route from where it stood [s]
        self.recoveries = 0        # standing vehicles put back on a route from off it (recover)
        self.weights = None        # (E,) jam-aware edge costs for new routes (sim/jams.py); None: lengths

    def stop_xy(self, rid: int, kind: int) -> np.ndarray:
        req = self.world.requests
        return req.origin[rid] if kind == PICKUP else req.destination[rid]

    def route(self, vid: int, to_xy):
        """A lane route from vehicle vid's pose to to_xy, or None when unreachable."""
        start = time.perf_counter()
        fleet, net, step = self.world.fleet, self.world.network, self.world.scenario.route_step_m
        from_xy, heading = fleet.states[vid, :2], float(fleet.states[vid, 2])
        route = net.route(from_xy, to_xy, heading, self.weights)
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
            if not self._pulling_over(vid):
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

    def detour(self, t: float, vid: int, behind: np.ndarray, through: np.ndarray) -> bool:
        """Re-route vehicle vid along its route's nodes `behind` (up to a junction), then the lane-graph nodes
        `through` (another way through that junction), then the shortest path on to the end of its route.
        False (nothing changes) when that end cannot be reached from there."""
        start = time.perf_counter()
        fleet, net = self.world.fleet, self.world.network
        route = fleet.routes[vid]
        rest = net.shortest_path(int(through[-1]), int(route.nodes[-1]))
        if rest is not None:
            here = int(np.argmin(np.hypot(*(net.node_xy[behind] - fleet.states[vid, :2]).T)))
            nodes = np.concatenate((behind[here:], through, rest[1:]))
            new = make_route(net.node_xy[nodes], step_m=net.interp_step_m, nodes=nodes)
            new = attach_ends(new, fleet.states[vid, :2], route.xy[-1], step_m=self.world.scenario.route_step_m)
            fleet.set_route(vid, new)
            self.recorder.log_route(t, vid, new.xy, "detour")
            self.journal.event(t, f"vehicle {vid} takes another exit: its own is full", kind="detour")
        self.time_s += time.perf_counter() - start
        self.routes += 1
        return rest is not None

    def _pulling_over(self, vid: int) -> bool:
        """Whether a vehicle whose schedule just ended keeps its route to finish pulling over to the kerb.

        A stop is served as soon as the vehicle stands within the pickup radius, which can be mid-way into the kerb,
        angled into the lane; parked there until its next assignment it narrows the lane for everyone (measured on
        city-1000: queue heads stuck beside free taxis parked 2.8 m off their lane at 27 degrees). So with
        `fleet.wait_at: kerb` it drives the last metres of its route, which end beside the road, aligned."""
        fleet = self.world.fleet
        route = fleet.routes[vid]
        if self.world.scenario.fleet.wait_at != "kerb" or route is None or len(route.xy) < 2:
            return False
        idx = route.locate(fleet.states[vid, :2], int(fleet.progress[vid]))
        return 0.5 < route.length - route.s[idx] < PULL_OVER_M

    def recover(self, t: float, off_route_m: float = 1.5, every_s: float = 10.0) -> int:
        """Put standing vehicles pushed more than off_route_m [m] off their route (an evasive plan, a knot at a
        junction) back on a route they can drive from where they stand: a bicycle at rest cannot turn onto a lane
        metres away at a sharp angle, and a 2-s tracking plan then prefers to stay put for ever.

        First choice: a curve from the vehicle's pose that rejoins its own route 6-22 m ahead (routing.lead_in),
        within the bicycle's turning radius. Otherwise a new A* route from where it stands, which starts level with
        the nearest heading-compatible lane node (attach_ends offsets only laterally): for a vehicle spun in a
        junction box that node can lie metres behind it (seen: 21.5 m, re-routed every 10 s to no avail), hence
        the curve first. Scripted vehicles keep their paths. Each vehicle at most once per `every_s`. Returns how
        many were re-routed."""
        fleet = self.world.fleet
        standing = np.flatnonzero((np.abs(fleet.states[:, 3]) < 0.5) & (fleet.status != SCRIPTED))
        v = self.world.scenario.vehicle
        max_curvature = math.tan(v.steer_max) / v.wheelbase
        done = 0
        for vid in map(int, standing):
            route = fleet.routes[vid]
            if route is None or len(route.xy) < 2 or t - self._recovered.get(vid, -np.inf) < every_s:
                continue
            state = fleet.states[vid]
            idx = route.locate(state[:2], int(fleet.progress[vid]))
            offset = float(np.hypot(*(state[:2] - route.xy[idx])))
            if offset <= off_route_m:
                continue
            self._recovered[vid] = t
            new, how = None, "rejoins its route"
            for ahead in REJOIN_AHEAD_M:
                new = lead_in(route, state, idx, ahead, max_curvature, self.world.scenario.route_step_m)
                if new is not None:
                    break
            if new is None:
                new, how = self.route(vid, route.xy[-1]), "re-routed from where it stands"
            if new is not None:
                fleet.set_route(vid, new)
                turn = abs((state[2] - route.heading[idx] + np.pi) % (2 * np.pi) - np.pi)
                self.journal.event(t, f"vehicle {vid} {how} ({offset:.1f} m, {np.degrees(turn):.0f} deg off its "
                                      f"route)", kind="reroute")
                done += 1
        self.recoveries += done
        return done

    def metrics(self) -> dict:
        return {"routes_computed": self.routes}


class RouteRecovery:
    """Stage, every re-plan: standing vehicles pushed off their routes get one they can drive (Router.recover)."""

    name, clock, after_step = "recover", "planning", False

    def __init__(self, router: Router):
        self.router = router
        self.every = router.world.scenario.timing.replan_steps

    def __call__(self, t: float) -> int:
        return self.router.recover(t)

    def metrics(self) -> dict:
        return {"off_route_recoveries": self.router.recoveries}
