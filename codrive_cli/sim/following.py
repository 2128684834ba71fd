"""Leader-aware references (`following.mode: leader`): a vehicle's reference speed brakes for the vehicle ahead.

Why. A reference follows the route's speed caps only, blind to the traffic on it; behind a slower or standing
vehicle the planner must then trade along-track against cross-track error, and the cross-track error is the cheaper:
on city-1000 at ten minutes 120 of 320 moving vehicles planned to drift sideways by more than 0.3 m within one
2-s plan (46 by more than 0.6 m). Re-planned every 2 s that drift adds up, vehicles leave the road, stand at odd
angles and, driving forward only, knot. Drivers follow instead: so here each vehicle gets a stop line behind its
leader, which sim/reference.py meets along the braking envelope at the comfortable deceleration, as it meets a
junction's stop line (sim/junctions.py).

The leader of vehicle i is the first vehicle j whose rear axle lies within `LANE_HALF_WIDTH_M` of i's route in
the next `look_ahead_m`, heading within `SAME_WAY_RAD` of the route there (crossing and oncoming traffic is the
planner's, and the junctions'). i's rear axle is to stop `gap_m` plus its front and j's rear overhang behind j's
rear axle, moved on by j's own stopping distance at the comfortable deceleration (a moving leader will not stop
dead) and back by `headway_s` times i's speed.
"""

from __future__ import annotations

import numpy as np

from codrive_cli.sim.leader_kernel import LeaderParams, leader_stops
from codrive_cli.sim.route_pack import LOCATE_WINDOW_M, RoutePack

LANE_HALF_WIDTH_M = 1.5        # a rear axle this close to the route is on it [m]
SAME_WAY_RAD = np.radians(60.0)
SAMPLE_M = 1.5                 # route sampling for the search [m]


def leader_stop_lines(fleet, cfg, vehicle, t: float, routes: RoutePack | None = None) -> np.ndarray:
    """(N,) arc length [m] along each vehicle's route where its rear axle is to stop for its leader (inf: none).

    fleet: sim.fleet.Fleet (states (N, 4) [x m, y m, theta rad, v m/s], routes, progress); cfg: config Following;
    vehicle: config VehicleParams (length, wheelbase, decel_comfort); routes: the fleet's routes packed, with
    ahead_m of at least routes_ahead_m(cfg) (brought up to date here; a fresh pack if None). The search runs in
    sim/leader_kernel.py: the route is sampled every SAMPLE_M from 0.5 m ahead of the rear axle to look_ahead_m, and
    the first sample with a same-way rear axle on it (the lowest vehicle id there) gives the leader."""
    if routes is None:
        routes = RoutePack(len(fleet), routes_ahead_m(cfg))
    if routes.ahead_m < routes_ahead_m(cfg):
        raise ValueError(f"the route pack reaches {routes.ahead_m} m ahead, leaders need {routes_ahead_m(cfg)} m")
    progress = np.asarray(fleet.progress, np.int64)
    routes.update(fleet.routes, progress)
    front_m = 0.5 * (vehicle.length + vehicle.wheelbase)
    params = LeaderParams(float(cfg.look_ahead_m), SAMPLE_M, LANE_HALF_WIDTH_M, float(SAME_WAY_RAD), float(cfg.gap_m),
                          float(cfg.headway_s), front_m, vehicle.length - front_m, float(vehicle.decel_comfort))
    active = np.asarray(fleet.start_at) - 1e-9 <= t
    states = np.ascontiguousarray(fleet.states, np.float64)
    return leader_stops(states, active, progress, routes.lo, routes.first, routes.size, routes.rows, params)


def routes_ahead_m(cfg) -> float:
    """How far beyond a vehicle's progress index the search reads its route [m] (RoutePack.ahead_m): it locates the
    vehicle up to LOCATE_WINDOW_M on and looks look_ahead_m on from there (and 1 m spare)."""
    return LOCATE_WINDOW_M + float(cfg.look_ahead_m) + 1.0
