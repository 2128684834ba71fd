"""Record stage: per-step metrics, executed trajectories, collision events and the rerun frame, streamed.

Memory stays flat over an episode: the step and trajectory tables go to disk in parts (io.stream), collisions
and the distance penalty are tracked as running values. Density options (output.recording, output.trajectories)
thin what a long, large run writes: a recording period, a set of vehicles kept at full rate. The trajectory rows
of each step are copied into preallocated blocks and handed to their stream a part at a time (TrajectoryBuffer).
"""

from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from codrive_cli.core.states import (ARRIVED, CAV, CHARGING, FREE, HUMAN, OFF_MAP, QUEUED, STRANDED, TO_CHARGER,
                                    TO_DROPOFF, TO_PICKUP, UNREACHABLE)
from codrive_cli.io.stream import TableStream
from codrive_cli.metrics.boxes import pair_geometry
from codrive_cli.recording import NullRecorder, StepFrame
from codrive_cli.sim.world import World

STEP_COLUMNS = ["t", "spawned", "waiting", "assigned", "onboard", "arrived", "picked", "n_free", "n_busy",
                "response_rate", "completion_rate", "min_gap", "min_center_distance", "mean_wait_s", "mean_speed",
                "min_speed", "collisions", "plan_time_ms"]
ENERGY_STEP_COLUMNS = ["soc_mean", "soc_min", "n_to_charger", "n_queued", "n_charging", "n_stranded"]   # fleet.energy
TRAFFIC_STEP_COLUMNS = ["n_human", "n_cav", "background_mean_speed"]   # traffic: background vehicles on the map
COLLISION_KINDS = ("cooperative_cooperative", "cooperative_human", "human_human")   # traffic: collisions by pair
TRAJECTORY_COLUMNS = ["t", "vehicle", "x", "y", "theta", "v", "delta", "a"]


def _mean(values: np.ndarray) -> float:
    """np.mean of a float array to the bit (numpy sums the same way, then divides by the count), without its
    dispatch, which cost more than the sum on a step's few hundred values."""
    return float(values.sum() / values.size)


def _every(period_s: float | None, dt: float) -> int:
    return 1 if period_s is None else max(1, int(round(period_s / dt)))


def _selection(spec, n: int) -> np.ndarray:
    """Vehicle ids a density option names: None -> none, an int -> the first n, a list -> those ids."""
    if spec is None:
        return np.zeros(0, np.int64)
    if isinstance(spec, int):
        return np.arange(min(spec, n))
    return np.array(sorted(v for v in spec if 0 <= v < n), np.int64)


class TrajectoryBuffer:
    """Trajectory rows (TRAJECTORY_COLUMNS) gathered in one preallocated block and handed to `stream` when a part's
    worth of rows is there or its stream's part_wall_s has passed since the last hand-over (so a killed run loses
    no more than the stream alone would), and at the end (`hand_over`)."""

    def __init__(self, stream: TableStream):
        self.stream = stream
        self._new_block(stream.rows_per_part)
        self._handed = time.monotonic()

    def _new_block(self, rows: int) -> None:
        # a fresh block each time: the stream keeps the handed arrays until it writes its part
        self.t, self.vehicle, self.values, self.size = np.empty(rows), np.empty(rows, np.int64), \
            np.empty((rows, 6)), 0

    def append(self, t: float, vehicles: np.ndarray, states: np.ndarray, controls: np.ndarray) -> None:
        """Rows at time t [s] of `vehicles` (M,) with their states (M, 4) and controls (M, 2)."""
        m = len(vehicles)
        if self.size + m > len(self.t):
            self.hand_over()
            if m > len(self.t):
                self._new_block(m)
        rows = slice(self.size, self.size + m)
        self.t[rows] = t
        self.vehicle[rows] = vehicles
        self.values[rows, :4] = states
        self.values[rows, 4:] = controls
        self.size += m
        if self.size >= self.stream.rows_per_part or time.monotonic() - self._handed > self.stream.part_wall_s:
            self.hand_over()

    def hand_over(self) -> None:
        """Give the stream the rows gathered so far (it writes them as a part by its own rule)."""
        if self.size:
            n, v = self.size, self.values
            self.stream.append(t=self.t[:n], vehicle=self.vehicle[:n], x=v[:n, 0], y=v[:n, 1], theta=v[:n, 2],
                               v=v[:n, 3], delta=v[:n, 4], a=v[:n, 5])
            self._new_block(len(self.t))
        self._handed = time.monotonic()   # after the stream's part, so that the next hand-over writes one too


class StepLog:
    """Record stage, every step after the bicycle step; the step stage writes the trajectory table through it.
    plan_ms(k): the planner's compute time [ms] of a plan made at step k (NaN when none was)."""

    name, clock, every, after_step = "record", "recording", 1, True

    def __init__(self, world: World, run_dir, recorder, journal, plan_ms: Callable[[int], float]):
        self.world, self.recorder, self.journal, self.plan_ms = world, recorder, journal, plan_ms
        self.recording = not isinstance(recorder, NullRecorder)   # no rerun frames to build without a recording
        sc = world.scenario
        out, dt, n = sc.output, world.dt, len(world.fleet)
        self.electric = world.electric is not None
        self.mixed = world.background is not None
        self.collisions_by_kind = dict.fromkeys(COLLISION_KINDS, 0)
        self.steps = TableStream(run_dir / "steps.parquet",
                                 STEP_COLUMNS + (ENERGY_STEP_COLUMNS if self.electric else [])
                                 + (TRAFFIC_STEP_COLUMNS if self.mixed else []), rows_per_part=2_000)
        # Arrow parts: their parquet parts (encoded again when folded) were a tenth of a Helsinki-200 loop
        self.trajectories = TableStream(run_dir / "trajectories.parquet", TRAJECTORY_COLUMNS,
                                        rows_per_part=max(20_000, 50 * n), parts="arrow")
        self.trajectory_rows = TrajectoryBuffer(self.trajectories)
        self.traj_every = _every(out.trajectories.period_s, dt)
        self.traj_full = _selection(out.trajectories.full_rate_vehicles, n)
        self.rec_every = _every(out.recording.period_s, dt)
        self.rec_full = _selection(out.recording.full_rate_vehicles, n)
        self.box_offset = 0.5 * sc.vehicle.wheelbase
        self.overlapping: set[tuple[int, int]] = set()
        self.collisions = 0
        self.min_gap = math.inf
        self.slot_min: dict[int, float] = {}      # distance-penalty slot -> smallest centre distance [m]
        self.min_speed = math.inf                 # slowest executed speed over the episode [m/s]
        self.reversing_samples = 0                # vehicle-steps slower than -0.1 m/s

    def trajectory(self, k: int, previous: np.ndarray, controls: np.ndarray) -> None:
        """The state at t = k dT and the control held over [t, t + dT)."""
        if k % self.traj_every == 0:
            if self.mixed:   # the rows on the map only
                rows = np.flatnonzero(self.world.fleet.on_map())
                self.trajectory_rows.append(k * self.world.dt, rows, previous[rows], controls[rows])
            else:
                self.trajectory_rows.append(k * self.world.dt, self.world.fleet.ids, previous, controls)
        elif self.traj_full.size:
            rows = self.traj_full
            self.trajectory_rows.append(k * self.world.dt, rows, previous[rows], controls[rows])

    def __call__(self, t: float) -> None:
        w, sc = self.world, self.world.scenario
        k = w.k
        plan_ms = self.plan_ms(k)
        fleet, req = w.fleet, w.requests
        rows = np.flatnonzero(fleet.on_map()) if self.mixed else fleet.ids
        geo = pair_geometry(fleet.states[rows] if self.mixed else fleet.states, sc.vehicle.length,
                            sc.vehicle.width, self.box_offset)
        now = {(int(rows[i]), int(rows[j])) for i, j in geo.overlaps}
        for pair in sorted(now - self.overlapping):
            self.collisions += 1
            kinds = ""
            if self.mixed:
                label = self._collision_kind(*pair)
                self.collisions_by_kind[label] += 1
                kinds = f" ({label.replace('_', '-')})"
            self.journal.event(t, f"collision between vehicles {pair[0]} and {pair[1]}{kinds}", kind="collision")
        self.overlapping = now
        self.min_gap = min(self.min_gap, geo.min_gap)
        slot = int(math.floor((t - w.dt) / sc.metrics.slot_s + 1e-9))
        self.slot_min[slot] = min(self.slot_min.get(slot, math.inf), geo.min_center_distance)
        speeds = fleet.states[rows, 3] if self.mixed else fleet.states[:, 3]
        min_speed = float(speeds.min())
        self.min_speed = min(self.min_speed, min_speed)
        self.reversing_samples += int(np.count_nonzero(speeds < -0.1))
        c = req.counts()
        by_status = np.bincount(fleet.status, minlength=STRANDED + 1)
        spawned = c["spawned"]
        waiting = req.waiting_ids()
        self.steps.append_row(
            t=t, spawned=spawned, waiting=c["waiting"], assigned=c["assigned"], onboard=c["onboard"],
            arrived=c["arrived"], picked=c["picked"], n_free=int(by_status[FREE]),
            n_busy=int(by_status[TO_PICKUP] + by_status[TO_DROPOFF]),
            response_rate=c["picked"] / spawned if spawned else 0.0,
            completion_rate=c["arrived"] / spawned if spawned else 0.0,
            min_gap=geo.min_gap, min_center_distance=geo.min_center_distance,
            mean_wait_s=_mean(t - req.t_spawn[waiting]) if waiting.size else 0.0,
            mean_speed=_mean(fleet.states[:fleet.taxis, 3]), min_speed=min_speed,
            collisions=float(self.collisions), plan_time_ms=plan_ms,
            **(self._energy_row(fleet, by_status) if self.electric else {}),
            **(self._traffic_row(fleet) if self.mixed else {}))
        if self.recording:
            self._record(t, k, geo, plan_ms, c)

    def _collision_kind(self, i: int, j: int) -> str:
        """A colliding pair's kinds: cooperative (taxis and CAVs) or human-driven, as COLLISION_KINDS names them."""
        humans = int(self.world.fleet.status[i] == HUMAN) + int(self.world.fleet.status[j] == HUMAN)
        return COLLISION_KINDS[humans]

    @staticmethod
    def _traffic_row(fleet) -> dict:
        background = fleet.background()
        human, cav = fleet.status == HUMAN, fleet.status == CAV
        return {"n_human": int(human.sum()), "n_cav": int(cav.sum()),
                "background_mean_speed": float(fleet.states[background, 3].mean()) if background.any() else 0.0}

    @staticmethod
    def _energy_row(fleet, by_status: np.ndarray) -> dict:
        return {"soc_mean": float(fleet.soc.mean()), "soc_min": float(fleet.soc.min()),
                "n_to_charger": int(by_status[TO_CHARGER]), "n_queued": int(by_status[QUEUED]),
                "n_charging": int(by_status[CHARGING]), "n_stranded": int(by_status[STRANDED])}

    def _record(self, t: float, k: int, geo, plan_ms: float, c: dict) -> None:
        """The rerun frame: every vehicle each recording period, the full-rate set in between."""
        if k % self.rec_every == 0:
            ids, everyone = self.world.fleet.ids, True
        elif self.rec_full.size:
            ids, everyone = self.rec_full, False
        else:
            return
        fleet, req = self.world.fleet, self.world.requests
        n = req.n_spawned
        active = np.flatnonzero((req.state[:n] != ARRIVED) & (req.state[:n] != UNREACHABLE))
        spawned = c["spawned"]
        waiting = req.waiting_ids()
        scalars = {"response_rate": c["picked"] / spawned if spawned else 0.0,
                   "completion_rate": c["arrived"] / spawned if spawned else 0.0,
                   "min_gap": geo.min_gap, "min_center_distance": geo.min_center_distance,
                   "mean_wait_s": float(np.mean(t - req.t_spawn[waiting])) if waiting.size else 0.0,
                   "mean_speed": float(fleet.states[:fleet.taxis, 3].mean()), "collisions": float(self.collisions),
                   "plan_time_ms": plan_ms} if everyone else {}   # scalars once per recorded time
        states = fleet.states[ids] if not everyone else fleet.states
        if self.mixed:   # background rows between trips: invisible, at a point of the map (not far off it)
            off = fleet.status[ids] == OFF_MAP
            if off.any():
                states = states.copy()
                states[off] = (*self.world.network.node_xy[0], 0.0, 0.0)
        self.recorder.log_step(StepFrame(t, ids, states,
                                         fleet.status[ids], active, req.origin[active], req.destination[active],
                                         req.state[active], scalars))

    def slots(self):
        """The distance penalty per slot, from the running minima."""
        import pandas as pd

        sc = self.world.scenario
        rows = []
        for k in sorted(self.slot_min):
            d = self.slot_min[k]
            d_norm = float(np.clip(d / sc.metrics.d_max, 1e-12, 1.0))
            rows.append({"slot": k, "t_start": k * sc.metrics.slot_s, "t_end": (k + 1) * sc.metrics.slot_s,
                         "d_min": d, "DP": float(np.exp(-d_norm))})
        return pd.DataFrame(rows, columns=["slot", "t_start", "t_end", "d_min", "DP"])

    def metrics(self) -> dict:
        slots = self.slots()
        by_kind = {f"collisions_{kind}": count for kind, count in self.collisions_by_kind.items()} if self.mixed \
            else {}
        return {"collisions": self.collisions, **by_kind,
                "min_gap": self.min_gap if math.isfinite(self.min_gap) else None,
                "min_speed": self.min_speed, "reversing_samples": self.reversing_samples,
                "distance_penalty_mean": float(slots["DP"].mean()) if len(slots) else None}

    def close(self) -> None:
        self.steps.close()
        self.trajectory_rows.hand_over()
        self.trajectories.close()
