"""Serve stage: a vehicle standing (|v| <= requests.serve_speed) within the pickup radius of its first stop serves it
(pickup or drop-off), then every following stop at the same place, then drives on to the next one.

Only vehicles already within the radius reach Python: the distance test is one compiled pass over the fleet
(sim/fleet_kernels.py).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from codrive_cli.metrics.episode import request_summary
from codrive_cli.sim.fleet import PICKUP
from codrive_cli.sim.fleet_kernels import at_stops
from codrive_cli.sim.world import World


class ServeStage:
    """Stage, every step after the bicycle step. Reports the request metrics (metrics.episode.request_summary)."""

    name, clock, every, after_step = "serve", "serving", 1, True

    def __init__(self, world: World, router, on_pickup=None):
        self.world, self.router, self.on_pickup = world, router, on_pickup

    def __call__(self, t: float) -> None:
        fleet, req = self.world.fleet, self.world.requests
        radius, serve_speed = self.world.scenario.requests.pickup_radius, self.world.scenario.requests.serve_speed
        picked_any = False
        for vid in at_stops(fleet.states, fleet.target_xy, radius, math.nan if serve_speed is None else serve_speed):
            xy = fleet.states[vid, :2]
            stops = fleet.stops[vid]
            while stops and math.dist(xy, self.router.stop_xy(*stops[0])) <= radius:
                rid, kind = stops.pop(0)
                if kind == PICKUP:
                    req.pick(rid, t)
                    fleet.board(vid, rid)
                    picked_any = True
                else:
                    req.arrive(rid, t)
                    fleet.alight(vid, rid)
            self.router.next_stop(t, int(vid))
        if picked_any and self.on_pickup is not None:
            self.on_pickup(t)

    def metrics(self) -> dict:
        req = self.world.requests   # every request, spawned or not
        return request_summary(pd.DataFrame({
            "t_spawn": req.t_spawn, "t_pickup": req.t_pickup, "t_arrival": req.t_arrival,
            "state": np.array(["waiting", "assigned", "onboard", "arrived", "unreachable"])[req.state]}))
