"""One closed-loop episode: a short pipeline of stages over a typed world state (sim.world.World).

Step k (t = k dT):  spawn (reveal requests spawned by t) -> dispatch (every dispatch_period_s, when a request
waits and a vehicle is free: paper eq. 6; the router installs schedules and routes) -> plan (every T_e) ->
step (the plan's control with its feedback gains through the exact bicycle) -> serve (pickups and drop-offs within
the pickup radius, then on to the next stop) -> record (metrics, trajectories, collisions, rerun) at t + dT.

Everything is seeded from scenario.seed, so a scenario and seed give the same metrics. Every output is streamed
(a killed run leaves readable partial files); an exception still closes the recorder and the tables and writes
summary.json with status "failed" and error.txt with the traceback.
"""

from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from codrive_cli.config import Scenario, scenario_hash
from codrive_cli.core.bicycle import step_fleet
from codrive_cli.core.states import SCRIPTED
from codrive_cli.dispatch import make_dispatcher
from codrive_cli.io.atomic import write_json, write_parquet, write_text
from codrive_cli.memory.snapshot import memory_fingerprint
from codrive_cli.metrics.episode import request_summary
from codrive_cli.recording import make_recorder
from codrive_cli.sim.control import PlanStage
from codrive_cli.sim.dispatching import DispatchStage
from codrive_cli.sim.identity import run_id
from codrive_cli.sim.journal import Journal
from codrive_cli.sim.junctions import NO_JUNCTION_STATS
from codrive_cli.sim.rebalancing_stage import PoolingStage
from codrive_cli.sim.outputs import StepLog
from codrive_cli.sim.router import Router
from codrive_cli.sim.serving import ServeStage
from codrive_cli.sim.versions import package_versions
from codrive_cli.sim.world import World, build_world

STAGES = ("dispatch", "routing", "planning", "simulation", "serving", "recording")


@dataclass(frozen=True)
class EpisodeResult:
    run_dir: Path
    summary: dict


class Episode:
    def __init__(self, scenario: Scenario, run_dir: Path, recorder, progress: Callable[[float], None] | None = None,
                 dispatcher=None, world: World | None = None):
        self.sc, self.run_dir, self.recorder, self.progress = scenario, Path(run_dir), recorder, progress
        self.world = world or build_world(scenario)
        self.journal = Journal(self.run_dir, recorder, scenario.output.recording.bev_every)
        self.router = Router(self.world, self.journal, recorder)
        # `dispatcher` replaces the scenario's policy (e.g. the memory seeder's annotating teacher)
        policy = (dispatcher or make_dispatcher(scenario.dispatcher.name, scenario, run_dir)) \
            if len(self.world.requests) else None
        self.dispatch = DispatchStage(self.world, policy, self.router, self.journal, run_dir) if policy else None
        self.planning = PlanStage(self.world, self.journal, recorder, run_dir,
                                  vlm_client=getattr(policy, "client", None), router=self.router)
        self.serve = ServeStage(self.world, self.router, on_pickup=self._report_outcomes)
        self.log = StepLog(self.world, self.run_dir, recorder, self.journal)
        self.pooling = PoolingStage(self.world, self.router, self.journal, recorder)   # occupancy, rebalancing
        self.stage_s = dict.fromkeys(STAGES, 0.0)   # wall time per stage [s]
        self.wall_time_s = 0.0

    # --- a learning dispatcher (VLM + memory) reflects on decisions whose outcome is now known -------------
    def _report_outcomes(self, t: float, final: bool = False) -> None:
        on_outcome = getattr(self.dispatch.dispatcher if self.dispatch else None, "on_outcome", None)
        if on_outcome is None:
            return
        for record in on_outcome(t, self.world.requests.frame(), final=final):
            self.journal.dialogue(t, "reflection", record)

    # --- the loop -------------------------------------------------------------------------------------------
    def run(self) -> dict:
        """Run the episode; on an exception, write what there is (status "failed") and re-raise."""
        self.recorder.start(self.sc, self.world.network, self.run_dir)
        k = 0
        try:
            for t, text in self.world.startup_events:
                self.journal.event(t, text, kind="input")
            fleet = self.world.fleet
            for vid in np.flatnonzero(fleet.status == SCRIPTED):
                self.recorder.log_route(0.0, int(vid), fleet.routes[vid].xy, "scripted")
            k = self._loop()
            self._report_outcomes(k * self.world.dt, final=True)
        except BaseException as exc:
            self._finish(k, error=exc)
            raise
        return self._finish(k)

    def _loop(self) -> int:
        w, timing = self.world, self.sc.timing
        fleet, dt, wheelbase = w.fleet, w.dt, self.sc.vehicle.wheelbase
        n_steps = timing.steps(timing.duration_s)
        dispatch_every, replan_every = timing.steps(timing.dispatch_period_s), timing.replan_steps
        report_every = max(1, timing.steps(1.0))
        clock, stage_s, router = time.perf_counter, self.stage_s, self.router
        wall_start = clock()
        for k in range(n_steps):
            w.k = k
            t = k * dt
            t0 = clock()
            w.requests.spawn_until(t)
            if self.dispatch is not None and k % dispatch_every == 0:
                routed = router.time_s
                self.dispatch(t)
                stage_s["routing"] += router.time_s - routed
                stage_s["dispatch"] -= router.time_s - routed
            t1 = clock()
            if k % replan_every == 0:
                self.planning.replan(t, k)
            previous, controls = fleet.states, self.planning.controls(k)
            t2 = clock()
            fleet.states = step_fleet(previous, controls, dt, wheelbase, self.planning.speed_floor)
            self.log.trajectory(k, previous, controls)
            moved = np.hypot(*(fleet.states[:, :2] - previous[:, :2]).T)
            fleet.odometer += moved
            fleet.empty_odometer += np.where(fleet.occupied(), 0.0, moved)
            t3 = clock()
            t_next = (k + 1) * dt
            routed = router.time_s
            self.serve(t_next)
            self.pooling(t_next)
            t4 = clock()
            stage_s["routing"] += router.time_s - routed
            plan_ms = self.planning.times_ms[-1] if k == self.planning.plan_step else float("nan")
            self.log(t_next, k, plan_ms)
            t5 = clock()
            stage_s["dispatch"] += t1 - t0
            stage_s["planning"] += t2 - t1
            stage_s["simulation"] += t3 - t2
            stage_s["serving"] += t4 - t3 - (router.time_s - routed)
            stage_s["recording"] += t5 - t4
            if self.progress is not None and (k + 1) % report_every == 0:
                self.progress(t_next)
            self.wall_time_s = clock() - wall_start
        w.k = n_steps
        return n_steps

    # --- results --------------------------------------------------------------------------------------------
    def _finish(self, n_steps: int, error: BaseException | None = None) -> dict:
        """Close every stream and write the tables and summary.json (last: its presence marks the run done)."""
        sc, out, w = self.sc, self.run_dir, self.world
        steps_done = n_steps if error is None else w.k
        try:
            self.log.close()
        finally:
            self.journal.close()
            rrd = self.recorder.close()
        slots = self.log.slots()
        write_parquet(out / "requests.parquet", w.requests.frame())
        write_parquet(out / "slots.parquet", slots)
        if error is not None:
            write_text(out / "error.txt", "".join(traceback.format_exception(error)))
        summary = {"status": "failed" if error is not None else "finished",
                   "error": None if error is None else f"{type(error).__name__}: {error}",
                   **self._metrics(steps_done, slots), "recording": str(rrd.name) if rrd else None}
        summary = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in summary.items()}
        write_json(out / "summary.json", summary)
        return summary

    def _metrics(self, n_steps: int, slots: pd.DataFrame) -> dict:
        sc, w = self.sc, self.world
        req, fleet = w.requests, w.fleet
        full = pd.DataFrame({"t_spawn": req.t_spawn, "t_pickup": req.t_pickup, "t_arrival": req.t_arrival,
                             "state": np.array(["waiting", "assigned", "onboard", "arrived", "unreachable"])
                             [req.state]})
        plan_ms = np.array(self.planning.times_ms)
        dispatch_ms = np.array(self.dispatch.times_ms if self.dispatch else [])
        vkt = float(fleet.odometer.sum())
        counts = self.journal.counts
        sim_s = n_steps * w.dt
        vlm_fields = {}
        for agent in (self.dispatch.dispatcher if self.dispatch else None, self.planning.grouping):
            if hasattr(agent, "summary_fields"):   # a shared client reports once
                vlm_fields = {**agent.summary_fields(), **vlm_fields}
        return {
            **request_summary(full),
            **self.pooling.metrics(dispatch_ms, n_steps * w.dt),
            "collisions": self.log.collisions,
            "min_gap": self.log.min_gap if math.isfinite(self.log.min_gap) else None,
            "min_speed": self.log.min_speed, "reversing_samples": self.log.reversing_samples,
            "safety_fallbacks": self.planning.safety_fallbacks,
            "creeps": self.planning.creeps, "backoffs": self.planning.backoffs,
            **(self.planning.junctions.stats() if self.planning.junctions is not None else NO_JUNCTION_STATS),
            "make_way_moves": self.planning.make_way.moves if self.planning.make_way is not None else 0,
            "jam_switches": self.planning.jams.switches if self.planning.jams is not None else 0,
            "distance_penalty_mean": float(slots["DP"].mean()) if len(slots) else None,
            "sim_time_s": sim_s, "wall_time_s": self.wall_time_s,
            "realtime_factor": sim_s / self.wall_time_s if self.wall_time_s > 0 else None,
            **{f"wall_{name}_s": seconds for name, seconds in self.stage_s.items()},
            "routes_computed": self.router.routes, "off_route_recoveries": self.router.recoveries,
            "vkt_km": vkt / 1e3,
            "empty_km_share": float(fleet.empty_odometer.sum() / vkt) if vkt > 0 else 0.0,
            "dispatch_calls": counts["decisions"],
            "dispatch_time_ms_mean": float(dispatch_ms.mean()) if dispatch_ms.size else 0.0,
            "plan_time_ms_median": float(np.median(plan_ms)) if plan_ms.size else 0.0,
            "plan_time_ms_p95": float(np.quantile(plan_ms, 0.95)) if plan_ms.size else 0.0,
            "fallbacks": counts["fallbacks"],
            "vlm_calls": counts["dialogue:dispatch"] + counts["dialogue:grouping"],
            "reflections": counts["dialogue:reflection"],
            **vlm_fields,
            "memory_hash": memory_fingerprint(sc),
            "distance": sc.dispatcher.distance or getattr(self.dispatch.dispatcher if self.dispatch else None,
                                                           "default_distance", None),
            "requests_skipped": sum(w.schedule_skipped.values()),
            **{f"requests_skipped_{reason}": n for reason, n in sorted(w.schedule_skipped.items())},
            "n_vehicles": len(fleet), "n_requests": len(req), "setting": f"{len(fleet)}x{len(req)}",
            "dispatcher": sc.dispatcher.name, "planner": sc.planner.name, "grouping": sc.planner.grouping,
            "map": sc.map, "scenario_name": sc.name, "scenario_hash": scenario_hash(sc), "seed": sc.seed,
            "run_id": self.run_dir.name,
            **{f"version_{k}": v for k, v in package_versions().items()},
        }


def prepare_run_dir(scenario: Scenario, out_dir: Path | None = None) -> Path:
    """The run's folder <out_dir>/<run_id>/, emptied of a previous attempt's markers, with scenario.json."""
    run_dir = Path(out_dir or scenario.output.dir) / run_id(scenario)
    run_dir.mkdir(parents=True, exist_ok=True)
    for stale in ("summary.json", "failed.json", "error.txt"):
        (run_dir / stale).unlink(missing_ok=True)
    write_json(run_dir / "scenario.json", scenario.model_dump(mode="json"))
    return run_dir


def run_episode(scenario: Scenario, *, out_dir: Path | None = None, record: bool | None = None,
                progress: Callable[[float], None] | None = None, dispatcher=None) -> EpisodeResult:
    """Run one episode and write its results to <out_dir>/<run_id>/ (summary.json last, atomically).

    The world (map, fleet, requests) is built before the run folder is touched, so a scenario that does not fit
    its map fails before any work or output."""
    world = build_world(scenario)
    run_dir = prepare_run_dir(scenario, out_dir)
    recorder = make_recorder(scenario.output.record if record is None else record)
    summary = Episode(scenario, run_dir, recorder, progress, dispatcher, world=world).run()
    return EpisodeResult(run_dir, summary)
