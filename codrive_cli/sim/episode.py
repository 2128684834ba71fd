"""One closed-loop episode: requests spawn, the dispatcher assigns, the planner plans, the bicycle model moves.

Order inside a step k (t = k dT): reveal requests spawned by t -> dispatch (every dispatch_period_s, when a
request waits and a vehicle is free: paper eq. 6) -> re-plan (every T_e) -> apply the plan's control with its
feedback gains -> advance the exact bicycle -> pickups / drop-offs within the pickup radius -> metrics and logs
at t + dT. Everything is seeded from scenario.seed, so a scenario and seed give the same metrics.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from codrive_cli.config import Scenario, run_id, scenario_hash
from codrive_cli.dispatch import DispatchContext, WorldView, invalid_pairs_reason, make_dispatcher
from codrive_cli.dispatch.base import FREE, SCRIPTED, TO_DROPOFF, TO_PICKUP
from codrive_cli.io.atomic import write_json, write_parquet, write_text
from codrive_cli.metrics.boxes import pair_geometry
from codrive_cli.metrics.episode import distance_penalty_slots, request_summary
from codrive_cli.recording import StepFrame, make_recorder
from codrive_cli.roads import load_network
from codrive_cli.roads.routing import attach_ends
from codrive_cli.sim.bicycle import step_fleet
from codrive_cli.sim.fleet import Fleet, scripted_fleet, spawn_fleet
from codrive_cli.sim.requests import RequestTable, StoppingPlaces, csv_schedule, paper_schedule
from codrive_cli.sim.versions import package_versions


@dataclass(frozen=True)
class EpisodeResult:
    run_dir: Path
    summary: dict


def distance_matrix(kind: str, network, src_xy: np.ndarray, src_heading: np.ndarray, dst_xy: np.ndarray) -> np.ndarray:
    """(S, D) distances [m] between vehicles and request origins: euclidean, manhattan or along the roads."""
    delta = src_xy[:, None, :] - dst_xy[None, :, :]
    if kind == "euclidean":
        return np.hypot(delta[..., 0], delta[..., 1])
    if kind == "manhattan":
        return np.abs(delta).sum(axis=-1)
    return network.road_distance_matrix(src_xy, src_heading, dst_xy)


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


class Episode:
    def __init__(self, scenario: Scenario, run_dir: Path, recorder, progress: Callable[[float], None] | None = None,
                 dispatcher=None):
        self.sc, self.run_dir, self.recorder, self.progress = scenario, run_dir, recorder, progress
        timing, vehicle = scenario.timing, scenario.vehicle
        self.dt, self.H = timing.dt, timing.horizon_steps
        self.network = load_network(scenario.map, interp_step_m=scenario.route_step_m)
        rng_fleet, rng_requests = (np.random.default_rng(s) for s in np.random.SeedSequence(scenario.seed).spawn(2))
        places = StoppingPlaces.for_fleet(self.network, scenario.fleet, vehicle)
        if scenario.fleet.scripted is not None:
            self.fleet = scripted_fleet(scenario.fleet.scripted, vehicle, scenario.route_step_m)
        else:
            self.fleet = spawn_fleet(places, scenario.fleet.size, vehicle, rng_fleet, 2.0 * vehicle.length)
        req = scenario.requests
        if req.model == "paper":
            specs = paper_schedule(req, timing, scenario.fleet.size, places, self.network, rng_requests)
        elif req.model == "csv":
            specs = csv_schedule(req.csv, places)
        else:
            specs = []
        self.requests = RequestTable(specs)
        # `dispatcher` replaces the scenario's policy (e.g. the memory seeder's annotating teacher)
        self.dispatcher = (dispatcher or make_dispatcher(scenario.dispatcher.name, scenario, run_dir)) if specs else None
        self.fallback = None
        self.grouping_records: list[tuple[float, dict]] = []
        self.planner = self._make_planner()
        self.box_offset = 0.5 * vehicle.wheelbase
        self.infeasible: set[tuple[int, int]] = set()
        self.decisions: list[dict] = []
        self.dialogues: list[dict] = []
        self.events: list[dict] = []
        self.plan = None
        self.plan_step = 0
        self.plan_times_ms: list[float] = []
        self.dispatch_times_ms: list[float] = []
        self.overlapping: set[tuple[int, int]] = set()
        self.collisions = 0
        self.rows: list[tuple] = []
        self.trajectory: list[np.ndarray] = []  # per step (N, 6): state before the step and the control applied

    # --- construction helpers -------------------------------------------------------------------------------
    def _make_planner(self):
        from codrive_cli.planning import make_planner

        from codrive_cli.planning.grouping import make_grouping

        cfg = self.sc.planner
        if cfg.grouping == "vlm":
            from codrive_cli.vlm.grouping import VLMGrouping

            grouping = VLMGrouping(self.sc, self.run_dir, network=self.network,
                                   on_record=lambda t, rec: self.grouping_records.append((t, rec)))
        else:
            grouping = make_grouping(cfg.grouping, self.sc.timing)
        return make_planner(cfg.name, cfg.options, self.sc.vehicle, self.sc.timing, grouping)

    def _route(self, from_xy, heading: float | None, to_xy):
        """A lane route from a vehicle's position to a stopping point, bent at both ends to start and end beside
        them (kerb stops), or None when unreachable."""
        route = self.network.route(from_xy, to_xy, heading)
        return None if route is None else attach_ends(route, from_xy, to_xy, step_m=self.sc.route_step_m)

    def _event(self, t: float, text: str) -> None:
        self.events.append({"t": round(t, 6), "event": text})
        self.recorder.log_event(t, text)

    # --- dispatch -------------------------------------------------------------------------------------------
    def _context(self, t: float) -> DispatchContext | None:
        fleet, req = self.fleet, self.requests
        waiting = req.waiting_ids()
        free = np.flatnonzero(fleet.status == FREE)
        if not waiting.size or not free.size:
            return None
        kind = self.sc.dispatcher.distance or self.dispatcher.default_distance
        d = distance_matrix(kind, self.network, fleet.states[free, :2], fleet.states[free, 2], req.origin[waiting])
        for i, v in enumerate(free):
            for j, r in enumerate(waiting):
                if (int(v), int(r)) in self.infeasible:
                    d[i, j] = np.inf
        onboard = np.full((len(fleet), 2), np.nan)
        carrying = fleet.status == TO_DROPOFF
        onboard[carrying] = req.destination[fleet.request[carrying]]
        world = WorldView(self.network, fleet.ids.copy(), fleet.states.copy(), fleet.status.copy(),
                          self.sc.vehicle.length, self.sc.vehicle.width, waiting, req.origin[waiting], onboard)
        return DispatchContext(t=t, free_ids=free, free_xy=fleet.states[free, :2].copy(),
                               free_idle_s=t - fleet.idle_since[free], request_ids=waiting,
                               request_xy=req.origin[waiting].copy(), request_wait_s=t - req.t_spawn[waiting],
                               distance=d, distance_kind=kind, max_wait_s=self.sc.timing.max_wait_s, world=world)

    def _dispatch(self, t: float) -> None:
        ctx = self._context(t)
        if ctx is None:
            return
        start = time.perf_counter()
        decision = self.dispatcher.decide(ctx)
        reason = invalid_pairs_reason(ctx, decision.pairs)
        if reason is not None:  # a policy bug must not corrupt the episode: fall back, and say why
            self._event(t, f"dispatcher {decision.policy} returned an invalid assignment ({reason}); using fallback")
            self.fallback = self.fallback or make_dispatcher(self.sc.vlm.fallback, self.sc, self.run_dir)
            decision = self.fallback.decide(ctx)
        elapsed_ms = 1e3 * (time.perf_counter() - start)
        self.dispatch_times_ms.append(elapsed_ms)
        applied = []
        for vid, rid in decision.pairs:
            route = self._route(self.fleet.states[vid, :2], float(self.fleet.states[vid, 2]), self.requests.origin[rid])
            if route is None:
                self.infeasible.add((vid, rid))
                self._event(t, f"no road route from vehicle {vid} to request {rid}: assignment skipped")
                continue
            self.requests.assign(rid, vid, t)
            self.fleet.status[vid], self.fleet.request[vid] = TO_PICKUP, rid
            self.fleet.set_route(vid, route)
            self.recorder.log_route(t, vid, route.xy, "pickup")
            applied.append([int(vid), int(rid)])
        entry = {"t": round(t, 6), "policy": decision.policy, "pairs": applied, "fallback_reason": decision.fallback_reason,
                 "compute_ms": elapsed_ms, "n_free": int(len(ctx.free_ids)), "n_waiting": int(len(ctx.request_ids))}
        self.decisions.append(entry)
        if decision.record:
            record = {"t": round(t, 6), "kind": "dispatch", **decision.record, "applied": applied}
            self.dialogues.append(record)
            self.recorder.log_dialogue(t, "dispatch", record)

    # --- planning and control -------------------------------------------------------------------------------
    def _replan(self, t: float, k: int) -> None:
        from codrive_cli.planning.base import PlanningProblem

        refs = self.fleet.references(t, self.H, self.dt)
        problem = PlanningProblem(states=self.fleet.states.copy(), references=refs, vehicle_ids=self.fleet.ids.copy(),
                                  dt=self.dt, t=t)
        start = time.perf_counter()
        self.plan = self.planner.plan(problem)
        self.plan_times_ms.append(1e3 * (time.perf_counter() - start))
        self.plan_step = k
        for rt, rec in self.grouping_records:
            record = {"t": round(rt, 6), "kind": "grouping", **rec}
            self.dialogues.append(record)
            self.recorder.log_dialogue(rt, "grouping", record)
        self.grouping_records.clear()
        self.recorder.log_plan(t, problem.vehicle_ids, self.plan.states, self.plan.groups, self.plan.stats)

    def _controls(self, k: int) -> np.ndarray:
        j = min(k - self.plan_step, self.plan.controls.shape[1] - 1)
        error = self.fleet.states - self.plan.states[:, j]
        error[:, 2] = _wrap(error[:, 2])
        u = self.plan.controls[:, j] + np.einsum("nij,nj->ni", self.plan.gains[:, j], error)
        v = self.sc.vehicle
        u[:, 0] = np.clip(u[:, 0], -v.steer_max, v.steer_max)
        u[:, 1] = np.clip(u[:, 1], v.accel_min, v.accel_max)
        return u

    # --- events ---------------------------------------------------------------------------------------------
    def _report_outcomes(self, t: float, final: bool = False) -> None:
        """Let a learning dispatcher (VLM + memory) reflect on decisions whose outcome is now known."""
        on_outcome = getattr(self.dispatcher, "on_outcome", None)
        if on_outcome is None:
            return
        for record in on_outcome(t, self.requests.frame(), final=final):
            record = {"t": round(t, 6), "kind": "reflection", **record}
            self.dialogues.append(record)
            self.recorder.log_dialogue(t, "reflection", record)

    def _serve(self, t: float) -> None:
        fleet, req, radius = self.fleet, self.requests, self.sc.requests.pickup_radius
        picked_any = False
        for vid in np.flatnonzero(fleet.status == TO_PICKUP):
            rid = fleet.request[vid]
            if math.dist(fleet.states[vid, :2], req.origin[rid]) <= radius:
                req.pick(rid, t)
                picked_any = True
                route = self._route(fleet.states[vid, :2], float(fleet.states[vid, 2]), req.destination[rid])
                fleet.status[vid] = TO_DROPOFF
                fleet.set_route(vid, route)
                if route is None:
                    self._event(t, f"request {rid}: destination unreachable from vehicle {vid}; passenger stays on board")
                else:
                    self.recorder.log_route(t, vid, route.xy, "dropoff")
        for vid in np.flatnonzero(fleet.status == TO_DROPOFF):
            rid = fleet.request[vid]
            if math.dist(fleet.states[vid, :2], req.destination[rid]) <= radius:
                req.arrive(rid, t)
                fleet.status[vid], fleet.request[vid], fleet.idle_since[vid] = FREE, -1, t
                fleet.set_route(vid, None)
        if picked_any:
            self._report_outcomes(t)

    # --- the loop -------------------------------------------------------------------------------------------
    def run(self) -> dict:
        sc, fleet, req = self.sc, self.fleet, self.requests
        timing = sc.timing
        n_steps = timing.steps(timing.duration_s)
        dispatch_every, replan_every = timing.steps(timing.dispatch_period_s), timing.replan_steps
        report_every = max(1, timing.steps(1.0))
        self.recorder.start(sc, self.network, self.run_dir)
        for vid in np.flatnonzero(fleet.status == SCRIPTED):
            self.recorder.log_route(0.0, int(vid), fleet.routes[vid].xy, "scripted")
        wall_start = time.perf_counter()
        for k in range(n_steps):
            t = k * self.dt
            req.spawn_until(t)
            if self.dispatcher is not None and k % dispatch_every == 0:
                self._dispatch(t)
            if k % replan_every == 0:
                self._replan(t, k)
            previous, controls = fleet.states, self._controls(k)
            fleet.states = step_fleet(previous, controls, self.dt, sc.vehicle.wheelbase)
            self.trajectory.append(np.hstack([previous, controls]))
            moved = np.hypot(*(fleet.states[:, :2] - previous[:, :2]).T)
            fleet.odometer += moved
            fleet.empty_odometer += np.where(fleet.status == TO_DROPOFF, 0.0, moved)
            t_next = (k + 1) * self.dt
            self._serve(t_next)
            self._log_step(t_next, k)
            if self.progress is not None and (k + 1) % report_every == 0:
                self.progress(t_next)
        self._report_outcomes(n_steps * self.dt, final=True)
        self.wall_time_s = time.perf_counter() - wall_start
        return self._finish(n_steps)

    def _log_step(self, t: float, k: int) -> None:
        geo = pair_geometry(self.fleet.states, self.sc.vehicle.length, self.sc.vehicle.width, self.box_offset)
        now = {(int(i), int(j)) for i, j in geo.overlaps}
        for pair in sorted(now - self.overlapping):
            self.collisions += 1
            self._event(t, f"collision between vehicles {pair[0]} and {pair[1]}")
        self.overlapping = now
        c = self.requests.counts()
        status = self.fleet.status
        plan_ms = self.plan_times_ms[-1] if k == self.plan_step else float("nan")
        scalars = {
            "response_rate": c["picked"] / c["spawned"] if c["spawned"] else 0.0,
            "completion_rate": c["arrived"] / c["spawned"] if c["spawned"] else 0.0,
            "min_gap": geo.min_gap, "min_center_distance": geo.min_center_distance,
            "mean_wait_s": float(np.mean(t - self.requests.t_spawn[self.requests.waiting_ids()]))
            if c["waiting"] else 0.0,
            "mean_speed": float(self.fleet.states[:, 3].mean()),
            "collisions": float(self.collisions), "plan_time_ms": plan_ms,
        }
        self.rows.append((t, c["spawned"], c["waiting"], c["assigned"], c["onboard"], c["arrived"], c["picked"],
                          int((status == FREE).sum()), int(((status == TO_PICKUP) | (status == TO_DROPOFF)).sum()),
                          *scalars.values()))
        n = self.requests.n_spawned
        self.recorder.log_step(StepFrame(t, self.fleet.ids, self.fleet.states, status, np.arange(n),
                                         self.requests.origin[:n], self.requests.destination[:n],
                                         self.requests.state[:n], scalars))

    def _trajectory_frame(self) -> pd.DataFrame:
        """Executed trajectories: one row per vehicle and step, the state at t and the control held over [t, t+dT)."""
        data = np.stack(self.trajectory) if self.trajectory else np.zeros((0, len(self.fleet), 6))
        steps, n = data.shape[:2]
        flat = data.reshape(-1, 6)
        return pd.DataFrame({"t": np.repeat(np.arange(steps) * self.dt, n), "vehicle": np.tile(self.fleet.ids, steps),
                             "x": flat[:, 0], "y": flat[:, 1], "theta": flat[:, 2], "v": flat[:, 3],
                             "delta": flat[:, 4], "a": flat[:, 5]})

    def _finish(self, n_steps: int) -> dict:
        sc, out = self.sc, self.run_dir
        columns = ["t", "spawned", "waiting", "assigned", "onboard", "arrived", "picked", "n_free", "n_busy",
                   "response_rate", "completion_rate", "min_gap", "min_center_distance", "mean_wait_s", "mean_speed",
                   "collisions", "plan_time_ms"]
        steps = pd.DataFrame(self.rows, columns=columns)
        requests = self.requests.frame()
        slots = distance_penalty_slots(steps["t"].to_numpy() - self.dt, steps["min_center_distance"].to_numpy(),
                                       sc.metrics.slot_s, sc.metrics.d_max)
        write_parquet(out / "steps.parquet", steps)
        write_parquet(out / "requests.parquet", requests)
        write_parquet(out / "slots.parquet", slots)
        write_parquet(out / "trajectories.parquet", self._trajectory_frame())
        write_text(out / "decisions.jsonl", "".join(json.dumps(d) + "\n" for d in self.decisions))
        write_text(out / "dialogues.jsonl", "".join(json.dumps(d, default=str) + "\n" for d in self.dialogues))
        write_text(out / "events.jsonl", "".join(json.dumps(e) + "\n" for e in self.events))
        rrd = self.recorder.close()
        full = pd.DataFrame({"t_spawn": self.requests.t_spawn, "t_pickup": self.requests.t_pickup,
                             "t_arrival": self.requests.t_arrival,
                             "state": np.array(["waiting", "assigned", "onboard", "arrived", "unreachable"])
                             [self.requests.state]})
        min_gap = float(steps["min_gap"].min()) if len(steps) else float("inf")
        plan_ms = np.array(self.plan_times_ms)
        vkt = float(self.fleet.odometer.sum())
        summary = {
            **request_summary(full),
            "collisions": self.collisions,
            "min_gap": min_gap if math.isfinite(min_gap) else None,
            "distance_penalty_mean": float(slots["DP"].mean()) if len(slots) else None,
            "sim_time_s": n_steps * self.dt,
            "wall_time_s": self.wall_time_s,
            "realtime_factor": n_steps * self.dt / self.wall_time_s if self.wall_time_s > 0 else None,
            "vkt_km": vkt / 1e3,
            "empty_km_share": float(self.fleet.empty_odometer.sum() / vkt) if vkt > 0 else 0.0,
            "dispatch_calls": len(self.decisions),
            "dispatch_time_ms_mean": float(np.mean(self.dispatch_times_ms)) if self.dispatch_times_ms else 0.0,
            "plan_time_ms_median": float(np.median(plan_ms)) if plan_ms.size else 0.0,
            "plan_time_ms_p95": float(np.quantile(plan_ms, 0.95)) if plan_ms.size else 0.0,
            "fallbacks": sum(1 for d in self.decisions if d["fallback_reason"]),
            "vlm_calls": sum(1 for d in self.dialogues if d["kind"] in ("dispatch", "grouping")),
            "reflections": sum(1 for d in self.dialogues if d["kind"] == "reflection"),
            "n_vehicles": len(self.fleet), "n_requests": len(self.requests),
            "setting": f"{len(self.fleet)}x{len(self.requests)}",
            "dispatcher": sc.dispatcher.name, "planner": sc.planner.name, "grouping": sc.planner.grouping,
            "map": sc.map, "scenario_name": sc.name, "scenario_hash": scenario_hash(sc), "seed": sc.seed,
            "run_id": out.name, "recording": str(rrd.name) if rrd else None,
            **{f"version_{k}": v for k, v in package_versions().items()},
        }
        summary = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in summary.items()}
        write_json(out / "summary.json", summary)  # last: its presence marks a finished run
        return summary


def run_episode(scenario: Scenario, *, out_dir: Path | None = None, record: bool | None = None,
                progress: Callable[[float], None] | None = None, dispatcher=None) -> EpisodeResult:
    """Run one episode and write its results to <out_dir>/<run_id>/ (summary.json last, atomically)."""
    run_dir = Path(out_dir or scenario.output.dir) / run_id(scenario)
    run_dir.mkdir(parents=True, exist_ok=True)
    for stale in ("summary.json", "failed.json"):
        (run_dir / stale).unlink(missing_ok=True)
    write_json(run_dir / "scenario.json", scenario.model_dump(mode="json"))
    recorder = make_recorder(scenario.output.record if record is None else record)
    summary = Episode(scenario, run_dir, recorder, progress, dispatcher).run()
    return EpisodeResult(run_dir, summary)
