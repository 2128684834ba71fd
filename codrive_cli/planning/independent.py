"""`independent`: every vehicle tracks its own reference with box-DDP iLQR, no coordination (the baseline)."""

from __future__ import annotations

import time

import numpy as np

from codrive_cli.planning.base import Bounds, PlanningProblem, PlanResult
from codrive_cli.planning.ilqr import solve_tracking
from codrive_cli.planning.options import TrackingOptions


class IndependentPlanner:
    name = "independent"

    def __init__(self, options: TrackingOptions, bounds: Bounds):
        self.options = options
        self.bounds = bounds

    def plan(self, problem: PlanningProblem) -> PlanResult:
        t0 = time.perf_counter()
        result = solve_tracking(problem.states, problem.unwrapped_references(), self.options.Q, self.options.R,
                                self.bounds.umin, self.bounds.umax, problem.dt, self.bounds.wheelbase,
                                self.options.max_iterations, self.options.tolerance, v_min=self.bounds.v_min,
                                grip=self.bounds.grip, path_frame=self.options.path_frame)
        groups = tuple((int(i),) for i in problem.vehicle_ids)
        stats = {"iterations": int(result.iterations.max(initial=0)), "cost": float(result.cost.sum()),
                 "solve_time_s": time.perf_counter() - t0}
        return PlanResult(result.controls, result.states, result.gains, groups, stats)
