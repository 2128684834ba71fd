"""`admm`: cooperative planning per collision-risk subgraph (DESIGN §2).

Every cycle: (1) each vehicle's box-DDP iLQR plan (ilqr.py) as the warm start; (2) subgraphs from the grouping,
merged by union-find, singletons kept (these are what PlanResult.groups reports); (3) each subgraph is split into
the connected components of its interaction graph, linking vehicles whose warm-start plans come within
`interaction_distance` at the same step: in a dense grid the rule chains whole road networks into one subgraph,
although each vehicle only ever meets a few others, and separate components converge (and stop) separately;
(4) every component with two or more vehicles, one of them moving, is solved by the re-linearisation loop of
sqp.py, whose inner solver is the decentralised dual consensus ADMM of admm.py.

Parallelism: components are independent, so `solve_groups` runs them in a numba `prange` (threads sharing the
arrays, no copies), largest first for load balance. Measured on the 2-core machine in the benchmark grid: 1.8-2.0x
over one thread (32 vehicles 12.5 -> 7.1 ms, 1000 vehicles 340 -> 175 ms per cycle). A process pool was measured
too: ~0.25 ms per task of pickling and IPC on top of the solve (a typical component takes 0.5-2 ms), a numba cache
load per worker and a second copy of the arrays, with nothing more to gain on 2 cores, so threads it is.
`parallel: serial` runs the same kernel on one thread.
"""

from __future__ import annotations

import time

import numpy as np

from codrive_cli.planning.base import Bounds, Grouping, PlanningProblem, PlanResult
from codrive_cli.planning.collision import geometry_for
from codrive_cli.planning.grouping import RuleGrouping, merge_groups
from codrive_cli.planning.ilqr import solve_tracking
from codrive_cli.planning.options import AdmmOptions
from codrive_cli.planning.sqp import interaction_labels, solve_group, solve_groups


class AdmmPlanner:
    name = "admm"

    def __init__(self, options: AdmmOptions, bounds: Bounds, vehicle, timing, grouping: Grouping | None = None):
        self.options = options
        self.bounds = bounds
        self.grouping = grouping or RuleGrouping(horizon_s=float(timing.horizon_s), dt=float(timing.dt))
        self.geometry = geometry_for(options, bounds.wheelbase)
        o = options
        self.fparams = np.array([o.rho, o.rho_input, o.sigma, o.violation_penalty, o.primal_tolerance,
                                 o.dual_tolerance, o.cost_tolerance, o.violation_tolerance, o.pair_cutoff,
                                 o.relaxation, o.row_activation])
        self.iparams = np.array([o.admm_iterations, o.outer_iterations, o.adapt_every], dtype=np.int64)

    def plan(self, problem: PlanningProblem) -> PlanResult:
        t0 = time.perf_counter()
        o, bnd = self.options, self.bounds
        refs = problem.unwrapped_references()
        Q = np.asarray(o.Q, dtype=np.float64)
        R = np.asarray(o.R, dtype=np.float64)
        warm = solve_tracking(problem.states, refs, Q, R, bnd.umin, bnd.umax, problem.dt, bnd.wheelbase,
                              o.max_iterations, o.tolerance)
        t_ilqr = time.perf_counter()
        moving = ~problem.parked()
        groups = merge_groups(problem.vehicle_ids, self.grouping.groups(problem))
        t_group = time.perf_counter()
        coupled = sorted(interaction_components(groups, warm.states, moving, o.interaction_distance), key=len,
                         reverse=True)
        controls, states, gains = warm.controls, warm.states, warm.gains
        stats_g = np.zeros((len(coupled), 8))
        if coupled:
            order = np.concatenate([np.asarray(g) for g in coupled])
            starts = np.concatenate([[0], np.cumsum([len(g) for g in coupled])]).astype(np.int64)
            args = (np.ascontiguousarray(problem.states[order], dtype=np.float64), np.ascontiguousarray(refs[order]),
                    controls[order], states[order], gains[order], np.ascontiguousarray(moving[order]))
            consts = (Q, R, bnd.umin, bnd.umax, float(problem.dt), bnd.wheelbase, self.geometry, self.fparams,
                      self.iparams)
            if o.parallel == "threads":
                solve_groups(starts, *args, *consts, stats_g)
            else:
                for g in range(len(coupled)):
                    s, e = starts[g], starts[g + 1]
                    stats_g[g] = solve_group(*(a[s:e] for a in args), *consts)
            controls[order], states[order], gains[order] = args[2], args[3], args[4]
        ids = problem.vehicle_ids
        stats = {
            "solve_time_s": time.perf_counter() - t0,
            "ilqr_time_s": t_ilqr - t0,
            "grouping_time_s": t_group - t_ilqr,
            "groups": len(groups),
            "components": len(coupled),
            "max_component_size": max((len(g) for g in coupled), default=0),
            "max_group_size": max((len(g) for g in groups), default=0),
            "outer_iterations": int(stats_g[:, 0].max(initial=0)),
            "admm_iterations": int(stats_g[:, 1].sum()),
            "primal_residual": float(stats_g[:, 2].max(initial=0.0)),
            "dual_residual": float(stats_g[:, 3].max(initial=0.0)),
            "max_violation_m": float(stats_g[:, 4].max(initial=0.0)),
            "pairs": int(stats_g[:, 7].sum()),
            "cost": float(warm.cost[~np.isin(np.arange(problem.size), np.concatenate(coupled or [[]]))].sum()
                          + stats_g[:, 6].sum()),
        }
        return PlanResult(controls, states, gains, tuple(tuple(int(ids[m]) for m in g) for g in groups), stats)


def interaction_components(groups: list[list[int]], traj: np.ndarray, moving: np.ndarray,
                           distance: float) -> list[np.ndarray]:
    """Split subgraphs (index lists) into components of plans within `distance` [m] at one step (sqp.py).

    Returns index arrays of the components with two or more vehicles, at least one of them moving.
    """
    out = []
    for g in groups:
        g = np.asarray(g)
        if len(g) < 2 or not moving[g].any():
            continue
        labels = interaction_labels(np.ascontiguousarray(traj[g]), np.ascontiguousarray(moving[g]), distance)
        for label in np.unique(labels):
            members = g[labels == label]
            if len(members) > 1 and moving[members].any():
                out.append(members)
    return out
