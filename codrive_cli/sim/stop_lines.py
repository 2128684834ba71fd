"""Junctions and following stage, every re-plan: where each vehicle's reference is to stop this cycle.

The nearer of two stop lines (arc length along each vehicle's route): a junction's (sim/junctions.py, unless
junctions.control is none) and the one behind its leader (sim/following.py, with following.mode: leader). The plan
stage builds the references from world.stop_s.
"""

from __future__ import annotations

import numpy as np

from codrive_cli.sim.following import leader_stop_lines
from codrive_cli.sim.junctions import NO_JUNCTION_STATS, JunctionControl


class StopLines:
    name, clock, after_step = "stop_lines", "planning", False

    def __init__(self, world, router):
        self.world = world
        sc = world.scenario
        self.every = sc.timing.replan_steps
        self.junctions = JunctionControl(world, router) if sc.junctions.control != "none" else None

    def __call__(self, t: float) -> None:
        w = self.world
        stop_s = self.junctions.stop_lines(t) if self.junctions is not None else None
        if w.scenario.following.mode == "leader":
            behind = leader_stop_lines(w.fleet, w.scenario.following, w.scenario.vehicle, t)
            stop_s = behind if stop_s is None else np.minimum(stop_s, behind)
        w.stop_s = stop_s

    def metrics(self) -> dict:
        return self.junctions.stats() if self.junctions is not None else dict(NO_JUNCTION_STATS)
