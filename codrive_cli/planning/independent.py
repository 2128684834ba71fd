"""`independent`: every vehicle tracks its own reference with box-DDP iLQR, no coordination (the baseline)."""

from __future__ import annotations

import time


from codrive_cli.planning.admm.ilqr import solve_tracking
from codrive_cli.planning.base import Bounds, PlanningProblem, PlanResult
from codrive_cli.planning.options import IndependentOptions


class IndependentPlanner:
    name = "independent"

    def __init__(self, options: IndependentOptions, bounds: Bounds):
        self.options = options
        self.bounds = bounds

    def plan(self, problem: PlanningProblem) -> PlanResult:
        t0 = time.perf_counter()
        tr = self.options.tracking
        result = solve_tracking(problem.states, problem.unwrapped_references(), tr.Q, tr.R,
                                self.bounds.umin, self.bounds.umax, problem.dt, self.bounds.wheelbase,
                                tr.max_iterations, tr.tolerance, v_min=self.bounds.v_min,
                                grip=self.bounds.grip, path_frame=tr.path_frame)
        groups = tuple((int(i),) for i in problem.vehicle_ids)
        stats = {"iterations": int(result.iterations.max(initial=0)), "cost": float(result.cost.sum()),
                 "solve_time_s": time.perf_counter() - t0}
        return PlanResult(result.controls, result.states, result.gains, groups, stats)
