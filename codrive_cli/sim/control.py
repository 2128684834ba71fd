"""Plan stage: every T_e the planner re-plans the whole fleet; between re-plans each vehicle applies the plan's
control with its feedback gains, u = u_plan[j] + K[j] (z - z_plan[j]), clipped to the input box."""

from __future__ import annotations

import time

import numpy as np

from codrive_cli.core.states import STANDING_SPEED
from codrive_cli.planning.base import PlanningProblem
from codrive_cli.planning.dynamics import steer_limits
from codrive_cli.sim.episode_planner import episode_planner
from codrive_cli.sim.following import leader_stop_lines
from codrive_cli.sim.junctions import JunctionControl
from codrive_cli.sim.jams import JamAvoidance
from codrive_cli.sim.make_way import MakeWay
from codrive_cli.sim.world import World


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


class PlanStage:
    def __init__(self, world: World, journal, recorder, run_dir, vlm_client=None, router=None):
        self.world, self.journal, self.recorder, self.router = world, journal, recorder, router
        self._grouping_records: list[tuple[float, dict]] = []
        self.planner, self.grouping = episode_planner(world.scenario, run_dir, world.network,
                                       lambda t, rec: self._grouping_records.append((t, rec)), fleet=world.fleet,
                                       client=vlm_client)
        self.junctions = JunctionControl(world, router) if world.scenario.junctions.control != "none" else None
        self.make_way = MakeWay(world, router, journal, recorder) if router is not None else None
        self.jams = JamAvoidance(world, router, journal, recorder) if router is not None else None
        self.plan = None
        self.plan_step = 0
        self.times_ms: list[float] = []
        self.safety_fallbacks = 0
        n = len(world.fleet.states)
        self.still_since = np.zeros(n)         # [s] when each vehicle last moved (planning/creep.py)
        self.creeping = np.zeros(n, dtype=bool)
        self.creeps = 0                        # vehicles that started to creep past standing ones
        self.reversed_m = np.zeros(n)          # [m] backed off in the present lock (planning/backoff.py)
        self.backed_at = np.full(n, -np.inf)   # [s] when each last backed off
        self.backoffs = 0                      # back-offs started (a vehicle backing over several cycles: once)
        self.backing = np.zeros(n, dtype=bool)
        self.speed_floor = np.full(n, world.scenario.vehicle.v_min)  # [m/s] per vehicle, for the simulation step

    def replan(self, t: float, k: int) -> None:
        w = self.world
        if self.jams is not None:
            self.jams(t)
        if self.router is not None:
            self.router.recover(t)
        if self.make_way is not None:
            self.make_way(t)
        stop_s = self.junctions.stop_lines(t) if self.junctions is not None else None
        if w.scenario.following.mode == "leader":
            behind = leader_stop_lines(w.fleet, w.scenario.following, w.scenario.vehicle, t)
            stop_s = behind if stop_s is None else np.minimum(stop_s, behind)
        refs = w.fleet.references(t, w.scenario.timing.horizon_steps, w.dt, stop_s)
        moving = np.abs(w.fleet.states[:, 3]) >= STANDING_SPEED
        self.still_since[moving] = t
        self.reversed_m[w.fleet.states[:, 3] >= STANDING_SPEED] = 0.0   # it drives on: a new lock counts afresh
        problem = PlanningProblem(states=w.fleet.states.copy(), references=refs, vehicle_ids=w.fleet.ids.copy(),
                                  dt=w.dt, t=t, stood_s=t - self.still_since, creeping=self.creeping,
                                  reversed_m=self.reversed_m.copy(), since_backoff_s=t - self.backed_at)
        start = time.perf_counter()
        self.plan = self.planner.plan(problem)
        self.creeping, started = self._starts(t, "creeping", self.creeping,
                                              "creep past standing vehicles that lock them in", "creep")
        self.creeps += started
        self._note_backoffs(t)
        self.times_ms.append(1e3 * (time.perf_counter() - start))
        self.plan_step = k
        for rt, rec in self._grouping_records:
            self.journal.dialogue(rt, "grouping", rec)
        self._grouping_records.clear()
        fallbacks = self.plan.stats.get("safety_fallbacks") or []
        if len(fallbacks):
            self.safety_fallbacks += len(fallbacks)
            reason = self.plan.stats.get("safety_fallback_reason", "collision rows violated beyond tolerance")
            self.journal.event(t, f"safety fallback (braking plan) for vehicles {sorted(map(int, fallbacks))}: "
                                  f"{reason}", kind="safety_fallback")
        self.recorder.log_plan(t, problem.vehicle_ids, self.plan.states, self.plan.groups, self.plan.stats)

    def _note_backoffs(self, t: float) -> None:
        """Book the plan's back-offs: distance per lock, journal, and the speed floor that lets them reverse."""
        w = self.world
        self.backing, started = self._starts(t, "backing", self.backing, "back off to let a locked vehicle through",
                                             "backoff")
        self.backoffs += started
        index = np.flatnonzero(self.backing)
        if len(index):
            distance = dict(zip(self.plan.stats["backing"], self.plan.stats["backing_m"]))
            self.reversed_m[index] += [distance[int(vid)] for vid in w.fleet.ids[index]]
            self.backed_at[index] = t
        floor = w.scenario.vehicle.v_min       # a reverse plan may go as slow as it plans, no slower
        self.speed_floor[:] = floor
        self.speed_floor[index] = np.minimum(floor, self.plan.states[index, :, 3].min(axis=1) - 0.1)

    def _starts(self, t: float, stat: str, before: np.ndarray, what: str, kind: str) -> tuple[np.ndarray, int]:
        """(N,) bool: the vehicles the plan lists under stats[stat]; and how many of them `before` did not hold,
        journalled as one `kind` event."""
        ids = self.world.fleet.ids
        now = np.isin(ids, self.plan.stats.get(stat, ()))
        started = np.flatnonzero(now & ~before)
        if len(started):
            self.journal.event(t, f"vehicles {ids[started].tolist()} {what}", kind=kind)
        return now, len(started)

    def controls(self, k: int) -> np.ndarray:
        """(N, 2) [delta rad, a m/s^2] for step k."""
        plan = self.plan
        j = min(k - self.plan_step, plan.controls.shape[1] - 1)
        error = self.world.fleet.states - plan.states[:, j]
        error[:, 2] = _wrap(error[:, 2])
        u = plan.controls[:, j] + np.einsum("nij,nj->ni", plan.gains[:, j], error)
        v = self.world.scenario.vehicle
        steer = steer_limits(self.world.fleet.states[:, 3], v.steer_max, v.lateral_grip, v.wheelbase)
        u[:, 0] = np.clip(u[:, 0], -steer, steer)   # the tyres' grip, as the planner assumed
        u[:, 1] = np.clip(u[:, 1], v.accel_min, v.accel_max)
        return u
