"""One closed-loop episode: an explicit list of stages over a typed world state (sim.world.World).

Step k (t = k dT), each stage at its cadence, in this order:

  stage       every            module                 what it does (-> what it hands on in the world)
  spawn       step             sim/requests.py        reveal the requests spawned by t
  dispatch    dispatch_period  sim/dispatching.py     when a request waits and a vehicle is free (paper eq. 6): the
                                                      policy's assignment; the router installs schedules and routes
  jams        re-plan (T_e)    sim/jams.py            jam-aware re-routing (routing.avoid_jams)
  recover     re-plan          sim/router.py          standing vehicles pushed off their routes get one back
  make_way    re-plan          sim/make_way.py        idle vehicles in a blocked one's way move on (make_way_after_s)
  stop_lines  re-plan          sim/stop_lines.py      junction stop lines and leader following (-> stop_s)
  plan        re-plan          sim/control.py         references and the fleet's plan; the traffic mechanisms'
                                                      state (planning/traffic/state.py) (-> speed_floor)
  control     step             sim/control.py         the plan's control with its feedback gains (-> controls,
                                                      plan_ahead)
  drive       step             sim/background.py      traffic: human drivers' controls (IDM, pure pursuit); the
                                                      fleet's last resorts against them (-> controls)
  step        step             sim/stepping.py        the exact bicycle from t to t + dT; trajectories, odometers
  traffic     step, at t + dT  sim/background.py      traffic: prediction errors; arrivals leave, trips enter
  energy      step, at t + dT  sim/energy_stage.py    fleet.energy: the batteries pay for the step; range budget
  serve       step, at t + dT  sim/serving.py         pickups and drop-offs within the pickup radius, next stops
  charge      step, at t + dT  sim/charging.py        fleet.energy: low vehicles to chargers, plugs and queues
  pool        step, at t + dT  sim/rebalancing_stage.py  occupancy, idle rebalancing (rebalancing.period_s)
  record      step, at t + dT  sim/outputs.py         per-step metrics, collisions, the rerun frame

Each stage follows the contract of sim/stage.py: its name, cadence, the wall clock it counts in and its own
metrics. The episode times every call (wall_<clock>_s; the router's time, whichever stage asked, counts as
wall_routing_s) and merges the stages' metrics into summary.json with the router's, the journal's and its own.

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

from codrive_cli.config import Scenario, scenario_hash
from codrive_cli.core.bicycle import step_fleet
from codrive_cli.core.heap import startup_frozen
from codrive_cli.core.jit import load_kernels, loaded_kernels, profile_key, record_kernels
from codrive_cli.core.states import SCRIPTED
from codrive_cli.dispatch import make_dispatcher
from codrive_cli.io.atomic import write_json, write_parquet, write_text
from codrive_cli.memory.snapshot import memory_fingerprint
from codrive_cli.recording import make_recorder
from codrive_cli.sim.background import DriveStage, TrafficStage
from codrive_cli.sim.charging import ChargingStage
from codrive_cli.sim.control import ControlStage, PlanStage
from codrive_cli.sim.dispatching import DispatchStage
from codrive_cli.sim.energy_stage import EnergyStage
from codrive_cli.sim.identity import run_id
from codrive_cli.sim.jams import JamAvoidance
from codrive_cli.sim.journal import Journal
from codrive_cli.sim.make_way import MakeWay
from codrive_cli.sim.outputs import StepLog
from codrive_cli.sim.rebalancing_stage import PoolingStage
from codrive_cli.sim.requests import SpawnStage
from codrive_cli.sim.router import RouteRecovery, Router
from codrive_cli.sim.serving import ServeStage
from codrive_cli.sim.stage import CLOCKS, Stage, merged_metrics
from codrive_cli.sim.stepping import StepStage
from codrive_cli.sim.stop_lines import StopLines
from codrive_cli.sim.versions import package_versions
from codrive_cli.sim.world import World, build_world


@dataclass(frozen=True)
class EpisodeResult:
    run_dir: Path
    summary: dict


class Episode:
    def __init__(self, scenario: Scenario, run_dir: Path, recorder, progress: Callable[[float], None] | None = None,
                 dispatcher=None, world: World | None = None):
        self.sc, self.run_dir, self.recorder, self.progress = scenario, Path(run_dir), recorder, progress
        w = self.world = world or build_world(scenario)
        journal = self.journal = Journal(self.run_dir, recorder, scenario.output.recording.bev_every)
        router = self.router = Router(w, journal, recorder)
        # `dispatcher` replaces the scenario's policy (e.g. the memory seeder's annotating teacher)
        policy = (dispatcher or make_dispatcher(scenario.dispatcher.name, scenario, run_dir)) \
            if len(w.requests) else None
        self.dispatch = DispatchStage(w, policy, router, journal, run_dir)
        self.planning = PlanStage(w, journal, recorder, run_dir, vlm_client=getattr(policy, "client", None))
        log = StepLog(w, self.run_dir, recorder, journal, self.planning.time_ms_at)
        self.charging = None if w.electric is None else ChargingStage(w, router, journal, recorder, self.run_dir)
        electric = () if w.electric is None else (EnergyStage(w, journal),)
        self.traffic = None if w.background is None else TrafficStage(w, journal, self.run_dir)
        drive = () if w.background is None else (DriveStage(w),)
        self.stages: tuple[Stage, ...] = (
            SpawnStage(w), self.dispatch,
            JamAvoidance(w, router, journal, recorder), RouteRecovery(router), MakeWay(w, router, journal, recorder),
            StopLines(w, router), self.planning, ControlStage(w, self.planning), *drive,
            StepStage(w, log), *(() if self.traffic is None else (self.traffic,)), *electric,
            ServeStage(w, router, on_pickup=self._report_outcomes),
            *(() if self.charging is None else (self.charging,)),
            PoolingStage(w, router, journal, recorder, self.dispatch.times_ms), log)
        self.log = log
        assert all(a.after_step <= b.after_step for a, b in zip(self.stages, self.stages[1:])), \
            "a stage at t after one at t + dT"
        self.stage_s = dict.fromkeys((stage.name for stage in self.stages), 0.0)   # wall time per stage [s]
        # the kernels a run calls follow from its stages and solvers (core/jit.py)
        self.kernel_profile = profile_key(*self.stage_s, scenario.planner.name, scenario.dispatcher.name)
        self.kernels_before: dict[str, set[str]] = {}   # the kernels loaded when the loop started
        self.routing_s = 0.0   # the router's wall time within the stages [s]
        self.wall_time_s = 0.0

    # --- a learning dispatcher (VLM + memory) reflects on decisions whose outcome is now known -------------
    def _report_outcomes(self, t: float, final: bool = False) -> None:
        on_outcome = getattr(self.dispatch.dispatcher, "on_outcome", None)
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
            with startup_frozen():
                k = self._loop()
            record_kernels(self.kernel_profile, since=self.kernels_before)
            self._report_outcomes(k * self.world.dt, final=True)
        except BaseException as exc:
            self._finish(k, error=exc)
            raise
        return self._finish(k)

    def _loop(self) -> int:
        w, timing = self.world, self.sc.timing
        n_steps = timing.steps(timing.duration_s)
        report_every = max(1, timing.steps(1.0))
        clock, stage_s, router, dt = time.perf_counter, self.stage_s, self.router, w.dt
        schedule = [(stage, stage.name, stage.every, stage.after_step) for stage in self.stages]   # read once
        load_jit(self.kernel_profile)
        w.network.prepare_search()
        self.kernels_before = loaded_kernels()
        wall_start = clock()
        for k in range(n_steps):
            w.k = k
            now, after = k * dt, (k + 1) * dt
            for stage, name, every, after_step in schedule:
                if k % every == 0:
                    start, routed = clock(), router.time_s
                    stage(after if after_step else now)
                    routing = router.time_s - routed
                    stage_s[name] += clock() - start - routing
                    self.routing_s += routing
            if self.progress is not None and (k + 1) % report_every == 0:
                self.progress(after)
            self.wall_time_s = clock() - wall_start
        w.k = n_steps
        return n_steps

    def wall_clocks(self) -> dict[str, float]:
        """Wall time [s] per clock of sim.stage.CLOCKS: the stages that count in it; routing: the router's."""
        out = dict.fromkeys(CLOCKS, 0.0)
        for stage in self.stages:
            out[stage.clock] += self.stage_s[stage.name]
        out["routing"] = self.routing_s
        return out

    # --- results --------------------------------------------------------------------------------------------
    def _finish(self, n_steps: int, error: BaseException | None = None) -> dict:
        """Close every stream and write the tables and summary.json (last: its presence marks the run done)."""
        out, w = self.run_dir, self.world
        steps_done = n_steps if error is None else w.k
        try:
            self.log.close()
            if self.charging is not None:
                self.charging.close()
            if self.traffic is not None:
                self.traffic.close()
        finally:
            self.journal.close()
            rrd = self.recorder.close()
        write_parquet(out / "requests.parquet", w.requests.frame())
        write_parquet(out / "slots.parquet", self.log.slots())
        if error is not None:
            write_text(out / "error.txt", "".join(traceback.format_exception(error)))
        summary = {"status": "failed" if error is not None else "finished",
                   "error": None if error is None else f"{type(error).__name__}: {error}",
                   **self._metrics(steps_done), "recording": str(rrd.name) if rrd else None}
        summary = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in summary.items()}
        write_json(out / "summary.json", summary)
        return summary

    def _metrics(self, n_steps: int) -> dict:
        """The stages' metrics, the router's and the journal's, then the episode's own: time, identity."""
        sc, w = self.sc, self.world
        fleet, req = w.fleet, w.requests
        sim_s = n_steps * w.dt
        vlm_fields = {}
        for agent in (self.dispatch.dispatcher, self.planning.grouping):
            if hasattr(agent, "summary_fields"):   # a shared client reports once
                vlm_fields = {**agent.summary_fields(), **vlm_fields}
        return {
            **merged_metrics((*self.stages, self.router, self.journal)),
            "sim_time_s": sim_s, "wall_time_s": self.wall_time_s,
            "realtime_factor": sim_s / self.wall_time_s if self.wall_time_s > 0 else None,
            **{f"wall_{name}_s": seconds for name, seconds in self.wall_clocks().items()},
            **vlm_fields,
            "memory_hash": memory_fingerprint(sc),
            "n_vehicles": fleet.taxis, "n_requests": len(req), "setting": f"{fleet.taxis}x{len(req)}",
            "dispatcher": sc.dispatcher.name, "planner": sc.planner.name, "grouping": sc.planner.grouping,
            "map": sc.map, "scenario_name": sc.name, "scenario_hash": scenario_hash(sc), "seed": sc.seed,
            "run_id": self.run_dir.name,
            **{f"version_{k}": v for k, v in package_versions().items()},
        }


def load_jit(profile: str) -> None:
    """Load the compiled kernels before the loop's clock (core/jit.py): loading those a run of this kind called
    last time from numba's cache, and the LLVM start-up of the first (about 1 s on the 2-core machine, about a
    tenth of a 600-s Helsinki run's loop at 200 taxis), are start-up costs like the map's import, which the
    realtime factor (the loop's clock) left in the first planning cycles. The bicycle step's first call compiles
    it where the cache holds nothing yet."""
    load_kernels(profile)
    step_fleet(np.zeros((1, 4)), np.zeros((1, 2)), 0.1, 1.0)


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
