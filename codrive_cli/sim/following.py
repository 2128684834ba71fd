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
from scipy.spatial import cKDTree

LANE_HALF_WIDTH_M = 1.5        # a rear axle this close to the route is on it [m]
SAME_WAY_RAD = np.radians(60.0)
SAMPLE_M = 1.5                 # route sampling for the search [m]


def leader_stop_lines(fleet, cfg, vehicle, t: float) -> np.ndarray:
    """(N,) arc length [m] along each vehicle's route where its rear axle is to stop for its leader (inf: none).

    fleet: sim.fleet.Fleet (states (N, 4) [x m, y m, theta rad, v m/s], routes, progress); cfg: config Following;
    vehicle: config VehicleParams (length, wheelbase, decel_comfort)."""
    n = len(fleet)
    stop = np.full(n, np.inf)
    states = fleet.states
    front_m = 0.5 * (vehicle.length + vehicle.wheelbase)
    rear_m = vehicle.length - front_m
    owners, s_at, xy_at, heading_at = [], [], [], []
    for i in range(n):
        route = fleet.routes[i]
        if route is None or len(route.xy) < 2 or t < fleet.start_at[i] - 1e-9:
            continue
        s_now = route.s[route.locate(states[i, :2], int(fleet.progress[i]))]
        s = np.arange(s_now + 0.5, min(s_now + cfg.look_ahead_m, route.length) + 1e-9, SAMPLE_M)
        if not len(s):
            continue
        owners.append(np.full(len(s), i))
        s_at.append(s)
        xy_at.append(np.column_stack((np.interp(s, route.s, route.xy[:, 0]), np.interp(s, route.s, route.xy[:, 1]))))
        heading_at.append(np.interp(s, route.s, route.heading))
    if not owners:
        return stop
    owner, s_at = np.concatenate(owners), np.concatenate(s_at)
    xy_at, heading_at = np.concatenate(xy_at), np.concatenate(heading_at)
    hits = cKDTree(states[:, :2]).query_ball_point(xy_at, LANE_HALF_WIDTH_M)
    a = vehicle.decel_comfort
    for p in np.argsort(owner * 1e6 + s_at, kind="stable"):   # each vehicle's samples in order along its route
        i = owner[p]
        if np.isfinite(stop[i]):
            continue
        for j in hits[p]:
            if j == i or abs((states[j, 2] - heading_at[p] + np.pi) % (2 * np.pi) - np.pi) > SAME_WAY_RAD:
                continue
            v_lead, v_own = max(states[j, 3], 0.0), max(states[i, 3], 0.0)
            along = (states[j, 0] - xy_at[p, 0]) * np.cos(heading_at[p]) + (states[j, 1] - xy_at[p, 1]) * np.sin(
                heading_at[p])
            stop[i] = (s_at[p] + along - rear_m - front_m - cfg.gap_m + v_lead * v_lead / (2.0 * a)
                       - cfg.headway_s * v_own)
            break
    return stop
