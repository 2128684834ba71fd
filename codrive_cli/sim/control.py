"""Plan and control stages: every T_e the planner re-plans the whole fleet (plan); at every step each vehicle applies
the plan's control with its feedback gains, u = u_plan[j] + K[j] (z - z_plan[j]), clipped to the input box
(control, one kernel over the fleet: sim/feedback.py)."""

from __future__ import annotations

import time

import numpy as np

from codrive_cli.planning.admm.dynamics import steer_limits
from codrive_cli.planning.base import PlanningProblem
from codrive_cli.planning.traffic.state import TrafficState
from codrive_cli.sim.episode_planner import episode_planner
from codrive_cli.sim.feedback import AccelBox, feedback_controls
from codrive_cli.sim.world import World


class PlanStage:
    """Stage, every re-plan: references to the stop lines (world.stop_s), the plan, the traffic mechanisms' state
    (planning.traffic.state) and the speed floor backing off needs (world.speed_floor). With background traffic
    also at the step after a cooperative vehicle's emergency brake, so that the fleet's plans, made together, take
    the braking vehicle into account (`early_replans`)."""

    name, clock, after_step = "plan", "planning", False

    def __init__(self, world: World, journal, recorder, run_dir, vlm_client=None):
        self.world, self.journal, self.recorder = world, journal, recorder
        self.period = world.scenario.timing.replan_steps
        # with background traffic it also re-plans right after an emergency brake (sim/background.py): asked
        # every step
        self.every = 1 if world.background is not None else self.period
        self.early_replans = 0
        self._grouping_records: list[tuple[float, dict]] = []
        self.planner, self.grouping = episode_planner(world.scenario, run_dir, world.network,
                                       lambda t, rec: self._grouping_records.append((t, rec)), fleet=world.fleet,
                                       client=vlm_client)
        self.plan = None
        self.plan_step = 0
        self.times_ms: list[float] = []
        self.paths: dict[str, float] = {}      # the planner's per-path counts and times, summed over cycles
        n = len(world.fleet.states)
        self.traffic = TrafficState.new(n)
        self.safety_fallbacks = 0              # vehicle-cycles braked by the safety net
        self.creeps = 0                        # vehicles that started to creep past standing ones
        self.backoffs = 0                      # back-offs started (a vehicle backing over several cycles: once)
        world.speed_floor = np.full(n, world.scenario.vehicle.v_min)
        if world.background is not None:   # a row's new trip starts its traffic mechanisms afresh
            world.background.on_enter.append(self.traffic.reset)

    def __call__(self, t: float) -> None:
        w = self.world
        if self.every == 1 and self.plan is not None and w.k % self.period:
            if not w.background.braked:
                return
            self.early_replans += 1
        if w.background is not None:
            w.background.braked = False
        refs = w.fleet.references(t, w.scenario.timing.horizon_steps, w.dt, w.stop_s)
        self.traffic.observe(t, w.fleet.states)
        problem = PlanningProblem(states=w.fleet.states.copy(), references=refs, vehicle_ids=w.fleet.ids.copy(),
                                  dt=w.dt, t=t, **self.traffic.inputs(t), **self._predictions(refs))
        start = time.perf_counter()
        self.plan = self.planner.plan(problem)
        report = self.plan.traffic
        started = self.traffic.update(t, w.fleet.ids, report)
        self.creeps += self._journal_starts(t, started.creeping, "creep past standing vehicles that lock them in",
                                            "creep")
        self.backoffs += self._journal_starts(t, started.backing, "back off to let a locked vehicle through",
                                              "backoff")
        self._floor_speeds()
        self.times_ms.append(1e3 * (time.perf_counter() - start))
        for key in PATH_STATS:
            if key in self.plan.stats:
                self.paths[key] = self.paths.get(key, 0.0) + self.plan.stats[key]
        self.plan_step = w.k
        for rt, rec in self._grouping_records:
            self.journal.dialogue(rt, "grouping", rec)
        self._grouping_records.clear()
        if len(report.safety_fallbacks):
            self.safety_fallbacks += len(report.safety_fallbacks)
            self.journal.event(t, f"safety fallback (braking plan) for vehicles {sorted(report.safety_fallbacks)}: "
                                  f"{report.safety_fallback_reason}", kind="safety_fallback")
        self.recorder.log_plan(t, problem.vehicle_ids, self.plan.states, self.plan.groups, self.plan.stats)

    def _predictions(self, refs: np.ndarray) -> dict:
        """With background traffic, the PlanningProblem's external rows: the human-driven vehicles' predicted
        motion (sim/background.py), which the cooperative planner plans around and never changes."""
        w = self.world
        if w.background is None:
            return {}
        n, horizon = refs.shape[0], refs.shape[1] - 1
        rows, states, controls = w.background.predict(horizon, w.dt, w.k)
        external = np.zeros(n, dtype=bool)
        external[rows] = True
        external_states = refs.copy()
        external_states[rows] = states
        external_controls = np.zeros((n, horizon, 2))
        external_controls[rows] = controls
        external_reach = np.ones((n, 2))
        external_reach[rows] = w.background.reaches(rows)
        return {"external": external, "external_states": external_states, "external_controls": external_controls,
                "external_reach": external_reach}

    def _floor_speeds(self) -> None:
        """A vehicle backing off may go as slow as its plan reverses (less 0.1 m/s), no slower; others v_min."""
        floor, speed_floor = self.world.scenario.vehicle.v_min, self.world.speed_floor
        index = np.flatnonzero(self.traffic.backing)
        speed_floor[:] = floor
        speed_floor[index] = np.minimum(floor, self.plan.states[index, :, 3].min(axis=1) - 0.1)

    def _journal_starts(self, t: float, rows: np.ndarray, what: str, kind: str) -> int:
        """Journal the vehicles `rows` that started a manoeuvre as one `kind` event; returns how many."""
        if len(rows):
            self.journal.event(t, f"vehicles {self.world.fleet.ids[rows].tolist()} {what}", kind=kind)
        return len(rows)

    def time_ms_at(self, k: int) -> float:
        """The planner's compute time [ms] of a plan made at step k; NaN when step k did not plan."""
        return self.times_ms[-1] if k == self.plan_step and self.times_ms else float("nan")

    def metrics(self) -> dict:
        plan_ms = np.array(self.times_ms)
        paths = {PATH_STATS[key]: (round(value, 6) if key.endswith("_s") else int(value))
                 for key, value in self.paths.items()}
        early = {"early_replans": self.early_replans} if self.world.background is not None else {}
        return {"safety_fallbacks": self.safety_fallbacks, "creeps": self.creeps, "backoffs": self.backoffs, **early,
                "plan_time_ms_median": float(np.median(plan_ms)) if plan_ms.size else 0.0,
                "plan_time_ms_p95": float(np.quantile(plan_ms, 0.95)) if plan_ms.size else 0.0, **paths}


# The cooperative planner's per-cycle path statistics (planning/cooperative.py), summed over cycles into these
# summary fields: vehicle-cycles by path, ADMM iterations x moving members, and wall-clock seconds per part.
PATH_STATS = {
    "vehicles_parked": "plan_parked_vehicle_cycles",
    "vehicles_fixed": "plan_fixed_vehicle_cycles",
    "vehicles_free": "plan_free_vehicle_cycles",
    "vehicles_cooperative": "plan_cooperative_vehicle_cycles",
    "admm_work": "plan_admm_vehicle_iterations",
    "tracking_time_s": "wall_plan_tracking_s",
    "prepare_time_s": "wall_plan_prepare_s",
    "admm_time_s": "wall_plan_admm_s",
    "net_time_s": "wall_plan_net_s",
}


class ControlStage:
    """Stage, every step: the feedback law on the last plan (world.controls)."""

    name, clock, every, after_step = "control", "planning", 1, False

    def __init__(self, world: World, planning: PlanStage):
        self.world, self.planning = world, planning

    def __call__(self, t: float) -> None:
        self.world.controls = self.controls(self.world.k)
        plan = self.planning.plan
        self.world.plan_ahead = plan.states[:, min(self.world.k - self.planning.plan_step, plan.states.shape[1] - 1):]

    def metrics(self) -> dict:
        return {}

    def controls(self, k: int) -> np.ndarray:
        """(N, 2) [delta rad, a m/s^2] for step k."""
        plan = self.planning.plan
        j = min(k - self.planning.plan_step, plan.controls.shape[1] - 1)
        v, states = self.world.scenario.vehicle, self.world.fleet.states
        steer = steer_limits(states[:, 3], v.steer_max, v.lateral_grip, v.wheelbase)   # the tyres' grip, as planned
        return feedback_controls(states, plan.states, plan.controls, plan.gains, j, steer,
                                 AccelBox(float(v.accel_min), float(v.accel_max)))
