"""`admm`: cooperative planning per collision-risk subgraph (docs/planner.md).

Every cycle, the paper's planner (admm/) with the traffic mechanisms (traffic/) in front of it and behind it:
(1) each vehicle's box-DDP iLQR plan (admm/ilqr.py) as the warm start; (2) held vehicles (traffic/safety.py):
parked ones, and standing ones whose own plan is blocked, hold still as fixed obstacles, but a vehicle locked by
standing ones for `creep.after_s` may edge past them on its own plan, a fixed obstacle too (traffic/creep.py), and
one whose body blocks a locked partner for `backoff.after_s` may back off straight to let it through
(traffic/backoff.py); (3) subgraphs from the grouping, merged by union-find, singletons kept (these are what
PlanResult.groups reports), with `group_conflicts` also every pair of moving vehicles whose tracking plans
conflict; (4) each subgraph's moving vehicles are split into the connected components of their interaction graph,
linking vehicles whose warm-start plans come within `admm.interaction_distance` at the same step; obstacles never
link two vehicles, but each component carries a copy of every obstacle near one of its members (whatever its
subgraph); (5) every component with a moving vehicle and a neighbour is solved from its starts (traffic/starts.py)
by the re-linearisation loop of admm/sqp.py, whose inner solver is the decentralised dual consensus ADMM of
admm/consensus.py; (6) the safety net checks every close pair of the whole plan and brakes the vehicles of pairs
still violated (traffic/safety.py). PlanResult.traffic reports who creeps, backs off (and how far) and was
braked by the net, and why.

Why (measured on 100 vehicles on Town10HD, /tmp captures of real episodes): in queued traffic half the fleet
stands, and as decision variables the standing vehicles both chained whole road networks into one 100-vehicle
component (through vehicles that were neighbours of everything near them) and made every component run to the
outer-iteration cap, each ADMM solve to its iteration cap, twice (iLQR and braking starts).

Parallelism: components are independent, so `solve_groups` runs them in a numba `prange` (threads sharing the
arrays, no copies), largest first for load balance. A process pool was measured too: ~0.25 ms per task of pickling
and IPC on top of the solve (a typical component takes 0.5-2 ms), a numba cache load per worker and a second copy
of the arrays, with nothing more to gain on 2 cores, so threads it is. `parallel: serial` runs the same kernel on
one thread, as do cycles with fewer than admm.ilqr.PARALLEL_FROM vehicles to solve (20 paper vehicles on the shared
2-core machine: 18.5 -> 8.6 ms per cycle), where a parallel launch costs more than it saves.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from numba import get_num_threads

from codrive_cli.planning.admm.collision import geometry_for, nominal_reach
from codrive_cli.planning.admm.ilqr import PARALLEL_FROM, solve_tracking, tracking_costs
from codrive_cli.planning.admm.sqp import admm_params
from codrive_cli.planning.base import Bounds, Grouping, PlanningProblem, PlanResult, TrafficReport
from codrive_cli.planning.grouping import (RuleGrouping, component_blocks, component_lists, edge_labels,
                                           merge_groups, with_rule_net)
from codrive_cli.planning.options import AdmmOptions
from codrive_cli.planning.traffic.backoff import Backoff, BackoffParams, backing_vehicles, no_backoff
from codrive_cli.planning.traffic.creep import CREEP_LOOKAHEAD_M, Creep, creeping_vehicles, pursuit_plan
from codrive_cli.planning.traffic.safety import (brake_into, candidate_pairs, close_mask, held_vehicles,
                                                 pair_min_rows, safety_net)
from codrive_cli.planning.traffic.starts import GroupStats, solve_group, solve_groups


class AdmmPlanner:
    name = "admm"

    def __init__(self, options: AdmmOptions, bounds: Bounds, vehicle, timing, grouping: Grouping | None = None):
        self.options = options
        self.bounds = bounds
        self.grouping = with_rule_net(grouping, timing, options.safety_net.enabled)
        self.geometry = geometry_for(options.collision, bounds.wheelbase)
        # the net checks the step rows: the braking envelope's rows are a planning device that flags oncoming cars
        # in adjacent lanes; but whom the net brakes, the others must still stop short of: the envelope with
        # closest-approach normals (admm/collision.py)
        self.net_geometry = self.geometry._replace(brake_samples=0)
        self.stop_geometry = self.geometry._replace(closest_normals=True)
        self.box = (vehicle.length, vehicle.width, 0.5 * vehicle.wheelbase)
        self.params = admm_params(options, bounds)
        self._tracking_time_s = 0.0   # the last cycle's iLQR warm start [s]

    def prepare(self, problem: PlanningProblem) -> "Prepared":
        """Steps 1-4 of the module docstring: warm starts, held vehicles, subgraphs and the blocks to solve."""
        o, bnd, dt = self.options, self.bounds, float(problem.dt)
        tr = o.tracking
        refs = problem.unwrapped_references()
        parked = problem.parked()
        external = problem.externals()
        t0 = time.perf_counter()
        controls, states, gains = self._tracking_plans(problem, refs, parked | external)
        if external.any():   # human-driven vehicles: their predicted motion, never braked, never replanned
            states[external] = problem.external_states[external]
            controls[external] = problem.external_controls[external]
            gains[external] = 0.0
        self._tracking_time_s = time.perf_counter() - t0
        reach = self._reaches(problem)
        near = candidate_pairs(states, o.admm.interaction_distance)
        near = near[close_mask(states, near, o.admm.interaction_distance)]
        violated = pair_min_rows(states, near, self.geometry, reach) < 0.0
        held = held_vehicles(states, parked, near, violated, o.hold.speed) & ~external
        yielding = self._yielding(problem) & ~external
        creep, waiting, creep_states, creep_controls = self._creepers(problem, refs, states, controls, near,
                                                                      violated, yielding)
        back = self._backers(problem, creep_states, near, violated, creep | waiting)   # partners: as they'd creep
        backing = np.zeros(problem.size, dtype=bool)
        backing[back.vehicles] = True
        held = (held | waiting | back.waiting | yielding) & ~creep & ~backing & ~external
        brake_into(states, controls, gains, np.flatnonzero(held), False, bnd.umin, bnd.umax, dt, bnd.wheelbase)
        held |= external
        states[back.vehicles], controls[back.vehicles], gains[back.vehicles] = back.states, back.controls, 0.0
        states[creep], controls[creep] = creep_states[creep], creep_controls[creep]
        gains[creep] = 0.0
        fixed = held | creep | backing  # creeping and backing vehicles keep their plans, obstacles for everyone else
        conflicts = self._conflicts(problem, states, reach) if o.group_conflicts.enabled else None
        groups, group_of = self._groups(problem, conflicts)
        if conflicts is not None:
            near = np.concatenate([near, conflicts])   # and in one component
        return Prepared(refs, controls, states, gains, fixed, creep, back, groups,
                        interaction_blocks(groups, near, ~fixed, group_of), reach)

    def _groups(self, problem: PlanningProblem, conflicts: np.ndarray | None) -> tuple:
        """(index lists of the subgraphs (merge_groups), (N,) subgraph of each vehicle or None): the grouping's
        groups merged with the pairs `conflicts` (C, 2) (group_conflicts). The rule's groups are components of
        its edges, so with the rule the merge is one pass over its edges and the conflicts (the same lists, in
        the same order: each ascending, ordered by their first index) without lists of ids in between."""
        if isinstance(self.grouping, RuleGrouping):
            edges = self.grouping.edges(problem)
            if conflicts is not None:
                edges = np.concatenate([edges.astype(np.int64).reshape(-1, 2), conflicts])
            count, group_of = edge_labels(problem.size, edges)
            return component_lists(count, group_of), group_of
        groups = self.grouping.groups(problem)
        if conflicts is not None:
            groups = [*groups, *problem.vehicle_ids[conflicts].tolist()]
        return merge_groups(problem.vehicle_ids, groups), None

    def _reaches(self, problem: PlanningProblem) -> np.ndarray:
        """(N, 2) [t_r s, d_r m/s^2]: each vehicle's reach in the braking envelope (admm/collision.py): a human
        driver's from the problem, a cooperative vehicle's as planned."""
        reach = nominal_reach(problem.size, self.geometry)
        external = problem.externals()
        if external.any() and problem.external_reach is not None:
            reach[external] = problem.external_reach[external]
        return reach

    def _tracking_plans(self, problem: PlanningProblem, refs: np.ndarray, parked: np.ndarray) -> tuple:
        """(controls, states, gains): each vehicle's iLQR plan on its reference; a parked vehicle's plan is to stand
        (braking to rest, no gains), as it holds: two thirds of a city fleet of 1,000 stand parked at a time, and
        their iLQR solves were most of the warm start's work for a plan that `held` then replaced."""
        o, bnd = self.options, self.bounds
        tr = o.tracking
        n, horizon = problem.size, problem.horizon
        controls, gains = np.zeros((n, horizon, 2)), np.zeros((n, horizon, 2, 4))
        states = np.repeat(problem.states[:, None, :].astype(np.float64), horizon + 1, axis=1)
        solved = np.flatnonzero(~parked)
        if len(solved):
            warm = solve_tracking(problem.states[solved], refs[solved], tr.Q, tr.R, bnd.umin, bnd.umax,
                                  float(problem.dt), bnd.wheelbase, tr.max_iterations, tr.tolerance, v_min=bnd.v_min,
                                  parallel=o.admm.parallel == "threads", grip=bnd.grip, path_frame=tr.path_frame)
            controls[solved], states[solved], gains[solved] = warm.controls, warm.states, warm.gains
        brake_into(states, controls, gains, np.flatnonzero(parked), False, bnd.umin, bnd.umax, float(problem.dt),
                   bnd.wheelbase)
        return controls, states, gains

    def _conflicts(self, problem: PlanningProblem, plans: np.ndarray, reach: np.ndarray) -> np.ndarray:
        """(C, 2) pairs of moving vehicles whose tracking plans (N, H+1, 4) violate their collision rows, braking
        envelope included: solved together whatever the rule grouping says (group_conflicts). The rule links two
        cars closing head on at 10 m/s only within 60 m, where their envelopes (12.5 m each) can no longer be met:
        on `city-1000` at 5,000-6,000 trips/h two such pairs, solved apart, collided."""
        cutoff, decel = self.options.admm.pair_cutoff, self.options.collision.brake_decel
        if decel > 0:   # a driver's reach beyond the braking distance v^2 / 2 d, in the search radius
            v = np.maximum(plans[:, -1, 3], 0.0)
            cutoff += float((v * reach[:, 0] + 0.5 * v * v * (1.0 / reach[:, 1] - 1.0 / decel)).max(initial=0.0))
        pairs = candidate_pairs(plans, cutoff, decel)
        pairs = pairs[close_mask(plans, pairs, cutoff, decel)]
        moving = ~problem.parked()
        pairs = pairs[moving[pairs[:, 0]] & moving[pairs[:, 1]]]
        return pairs[pair_min_rows(plans, pairs, self.geometry, reach) < 0.0]

    def _backers(self, problem: PlanningProblem, plans: np.ndarray, near: np.ndarray, violated: np.ndarray,
                 busy: np.ndarray) -> Backoff:
        """Vehicles that back off to let a locked partner through this cycle (traffic/backoff.py; none when
        backoff.after_s is off)."""
        o, bnd = self.options, self.bounds
        bo = o.backoff
        if bo.after_s is None or problem.stood_s is None or not len(near):
            return no_backoff(problem.size, problem.horizon)
        eligible = (problem.stood_s >= bo.after_s) & locked(problem.size, near, violated) & ~problem.externals()
        reversed_m = problem.reversed_m if problem.reversed_m is not None else np.zeros(problem.size)
        trails = (problem.stood_s >= bo.after_s) & ~self._yielding(problem) & ~problem.externals()
        params = BackoffParams(room_m=bo.distance_m - reversed_m, speed=bo.speed, accel=bo.accel,
                               clearance=o.creep.clearance, brake_decel=o.collision.brake_decel,
                               dt=float(problem.dt), wheelbase=bnd.wheelbase, queue=bo.queue, trails=trails)
        return backing_vehicles(plans, near, violated, eligible, busy, o.hold.speed, self.box, params)

    def _yielding(self, problem: PlanningProblem) -> np.ndarray:
        """(N,) bool: vehicles that backed off less than backoff.yield_s ago and stand still meanwhile, so that the
        partner they made room for goes first. Driving on at once, they came back into the lock before it moved: on
        a 1,000-vehicle district at 5,500 trips/h such pairs stood for good, and queues grew round them."""
        if problem.since_backoff_s is None:
            return np.zeros(problem.size, dtype=bool)
        return problem.since_backoff_s < self.options.backoff.yield_s

    def _creepers(self, problem: PlanningProblem, refs: np.ndarray, plans: np.ndarray, controls: np.ndarray,
                  near: np.ndarray, violated: np.ndarray, yielding: np.ndarray) -> Creep:
        """Vehicles that creep past standing ones this cycle, and those that wait for them (traffic/creep.py; none when
        creep.after_s is off)."""
        o = self.options
        cr = o.creep
        none = np.zeros(problem.size, dtype=bool)
        if cr.after_s is None or problem.stood_s is None or not len(near):
            return Creep(none, none, plans, controls)
        eligible = (problem.stood_s >= cr.after_s) & ~problem.externals()   # a human driver is no variable
        if problem.creeping is not None:
            eligible |= problem.creeping
        eligible &= ~yielding   # who made room lets the other go first
        eligible &= locked(problem.size, near, violated)   # (idle taxis at the kerb have stood long enough too)
        if not eligible.any():
            return Creep(none, none, plans, controls)
        if cr.plan == "pursuit":     # the candidates' own plans follow their paths round the junction
            plans, controls = plans.copy(), controls.copy()
            bnd = self.bounds
            for c in np.flatnonzero(eligible):
                plans[c], controls[c] = pursuit_plan(plans[c, 0], refs[c], cr.speed, cr.accel,
                                                     float(problem.dt), bnd.wheelbase, float(bnd.umax[0]),
                                                     CREEP_LOOKAHEAD_M)
        return creeping_vehicles(plans, controls, near, violated, eligible, o.hold.speed, self.box,
                                 cr.clearance, o.collision.brake_decel)

    def solve_block(self, problem: PlanningProblem, prep: "Prepared", block: np.ndarray) -> tuple:
        """Solve one block alone (serial) on copies: (controls, states, gains, solve_group's stats) of its rows."""
        args = (np.ascontiguousarray(problem.states[block], dtype=np.float64), np.ascontiguousarray(prep.refs[block]),
                prep.controls[block], prep.states[block], prep.gains[block], np.ascontiguousarray(~prep.held[block]),
                np.ascontiguousarray(prep.reach[block]))
        out = solve_group(*args, *self._consts(problem))
        return args[2], args[3], args[4], out

    def _consts(self, problem: PlanningProblem) -> tuple:
        tr, bnd = self.options.tracking, self.bounds
        return (np.asarray(tr.Q, dtype=np.float64), np.asarray(tr.R, dtype=np.float64), bnd.umin, bnd.umax,
                float(problem.dt), bnd.wheelbase, self.geometry, self.params)

    def plan(self, problem: PlanningProblem) -> PlanResult:
        t0 = time.perf_counter()
        o, bnd, dt = self.options, self.bounds, float(problem.dt)
        Q = np.asarray(o.tracking.Q, dtype=np.float64)
        R = np.asarray(o.tracking.R, dtype=np.float64)
        refs, controls, states, gains, held, creep, back, groups, blocks, reach = self.prepare(problem)
        t_group = time.perf_counter()
        stats_g = np.zeros((len(blocks), len(GroupStats._fields)))
        if blocks:
            order = np.concatenate(blocks)
            starts = np.concatenate([[0], np.cumsum([len(g) for g in blocks])]).astype(np.int64)
            moving = ~held
            args = (np.ascontiguousarray(problem.states[order], dtype=np.float64), np.ascontiguousarray(refs[order]),
                    controls[order], states[order], gains[order], np.ascontiguousarray(moving[order]),
                    np.ascontiguousarray(reach[order]))
            consts = self._consts(problem)
            if o.admm.parallel == "threads" and len(blocks) > 1 and len(order) >= PARALLEL_FROM:
                solve_groups(starts, *args, *consts, stats_g, get_num_threads())
            else:
                for g in range(len(blocks)):
                    s, e = starts[g], starts[g + 1]
                    stats_g[g] = solve_group(*(a[s:e] for a in args), *consts)
            own = moving[order]  # obstacles are copies: only the members' plans are written back
            controls[order[own]], states[order[own]], gains[order[own]] = args[2][own], args[3][own], args[4][own]
        t_solve = time.perf_counter()
        per = GroupStats(*stats_g.T)   # (components,) each
        ids = problem.vehicle_ids
        stats = {
            "prepare_time_s": t_group - t0,
            "admm_time_s": t_solve - t_group,
            "groups": len(groups),
            "components": len(blocks),
            "held": int(held.sum()) - int(creep.sum()) - len(back.vehicles),
            "max_component_size": max((len(g) for g in blocks), default=0),
            "max_group_size": max((len(g) for g in groups), default=0),
            "outer_iterations": int(per.outer_iterations.max(initial=0)),
            "admm_iterations": int(per.admm_iterations.sum()),
            "primal_residual": float(per.primal.max(initial=0.0)),
            "dual_residual": float(per.dual.max(initial=0.0)),
            "max_violation_m": float(per.violation.max(initial=0.0)),
            "pairs": int(per.pairs.sum()),
        }
        members = (np.add.reduceat((~held[order]).astype(np.int64), starts[:-1]) if blocks
                   else np.zeros(0, dtype=np.int64))   # (components,) moving members of each
        in_blocks = int(members.sum())
        stats.update({   # the planning paths (bench_city's cost model): counts of vehicles and their times
            "tracking_time_s": self._tracking_time_s,
            "vehicles_parked": int(problem.parked().sum()),
            "vehicles_fixed": int(held.sum()),
            "vehicles_cooperative": in_blocks,
            "vehicles_free": int((~held).sum()) - in_blocks,
            "admm_work": int(np.dot(per.admm_iterations, members)) if blocks else 0,
        })
        t_net = time.perf_counter()
        fallbacks, reason = (), ""
        if o.safety_net.enabled:
            tolerance = o.safety_net.tolerance
            net = safety_net(states, controls, gains, held, self.net_geometry, o.admm.pair_cutoff, tolerance,
                             bnd.umin, bnd.umax, dt, bnd.wheelbase, stop_geom=self.stop_geometry)
            fallbacks = tuple(int(ids[i]) for i in net["fallback"])
            reason = (f"collision rows violated by {-net['worst_before']:.3f} m > {tolerance} m: braking to rest"
                      f" ({net['unresolved']} pairs still violated)" if len(net["fallback"]) else "")
            stats["net_min_row_m"] = net["worst_after"]
            stats["max_violation_m"] = max(stats["max_violation_m"], -min(net["worst_after"], 0.0))
        stats["net_time_s"] = time.perf_counter() - t_net
        stats["cost"] = float(tracking_costs(states, controls, refs, Q, R, o.tracking.path_frame).sum())
        stats["solve_time_s"] = time.perf_counter() - t0
        traffic = TrafficReport(tuple(int(i) for i in ids[creep]), tuple(int(i) for i in ids[back.vehicles]),
                                tuple(round(float(d), 3) for d in back.distance), fallbacks, reason)
        id_of = ids.tolist()   # plain ints: a thousand groups of them each cycle
        ids_of = id_of.__getitem__
        return PlanResult(controls, states, gains, tuple(tuple(map(ids_of, g)) for g in groups), stats, traffic)


def locked(n: int, near: np.ndarray, violated: np.ndarray) -> np.ndarray:
    """(n,) bool: vehicles in at least one pair whose plans violate the collision rows."""
    out = np.zeros(n, dtype=bool)
    out[near[violated].ravel()] = True
    return out


class Prepared(NamedTuple):
    """A planning cycle before the cooperative solve (arrays (N, ...) in problem order, plans updated in place)."""

    refs: np.ndarray      # (N, H+1, 4) unwrapped references
    controls: np.ndarray  # (N, H, 2) iLQR plans, held vehicles braking to rest
    states: np.ndarray    # (N, H+1, 4)
    gains: np.ndarray     # (N, H, 2, 4)
    held: np.ndarray      # (N,) bool: fixed obstacles: parked, standing and blocked, creeping or backing off
    creep: np.ndarray     # (N,) bool: creeping past standing vehicles on their tracking plans (traffic/creep.py)
    back: Backoff         # vehicles backing off to let a locked partner through (traffic/backoff.py)
    groups: list          # index lists of the subgraphs
    blocks: list          # index arrays [members..., obstacle copies...], largest first
    reach: np.ndarray     # (N, 2) [t_r s, d_r m/s^2] each vehicle's reach in the braking envelope


def interaction_blocks(groups: list[list[int]], near: np.ndarray, moving: np.ndarray,
                       group_of: np.ndarray | None = None) -> list[np.ndarray]:
    """Components to solve, each as index array [moving members..., obstacle copies...], largest first.

    groups: index lists (merge_groups); near: (P, 2) index pairs whose plans come close (the interaction
    distance); moving: (N,) bool; group_of: (N,) each vehicle's group, if known. Members are linked by close pairs
    of moving vehicles in the same group; an obstacle (not moving) joins every component with a member close to
    it, whatever its group.
    """
    n = len(moving)
    if group_of is None:
        group_of = np.empty(n, dtype=np.int64)
        for g, members in enumerate(groups):
            group_of[members] = g
    order, starts = component_blocks(n, np.ascontiguousarray(near, dtype=np.int64).reshape(-1, 2),
                                     np.ascontiguousarray(moving, dtype=np.bool_),
                                     np.ascontiguousarray(group_of, dtype=np.int64))
    return [order[starts[b]:starts[b + 1]] for b in range(len(starts) - 1)]
