"""Record one episode to `<run_dir>/episode.rrd` (rerun-sdk), on the "sim_time" timeline [s].

Entity layout (the blueprint in blueprint.py arranges the views):
    world/map/{surface, edges, centerlines}   static road mesh, lane edges, centre lines
    world/vehicles/<id>                       oriented box (coloured by status) + heading arrow, every step
    world/requests/{origins, destinations}    request markers coloured by state, logged when the set changes
    world/routes/<id>                         the A* route a vehicle follows, cleared when it becomes free
    world/plans, world/subgraphs              predicted trajectories per planning cycle, coloured by subgraph
    bev/<kind>                                every BEV image sent to a VLM (kind: dispatch | grouping)
    dialogue/<kind>                           one Markdown document per VLM call
    metrics/<name>                            StepFrame.scalars, every step
    planner/<name>                            per-cycle planner statistics
    log/events, log/planner                   text logs

Per-step data (vehicles, scalars) is buffered and sent as columns every `flush_every` steps: one
`send_columns` per entity instead of one `log` per entity and step keeps the overhead small. An explicit
RecordingStream is used (never the global one), so runs in parallel processes or threads never mix.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np
import rerun as rr

from codrive_cli.config.loader import run_id, scenario_hash
from codrive_cli.recording import geometry as geo
from codrive_cli.recording.base import REQUEST_STATE_NAMES, StepFrame, ARRIVED, ASSIGNED, ONBOARD
from codrive_cli.recording.blueprint import (BEV_ROOT, DIALOGUE_ROOT, LOG_ROOT, MAP_ROOT, METRICS_ROOT,
                                             PLANNER_ROOT, episode_blueprint)
from codrive_cli.recording.text import dialogue_markdown
from codrive_cli.dispatch.base import FREE

TIMELINE = "sim_time"
APPLICATION_ID = "codrive"
RERUN_VERSION = rr.__version__
VEHICLE_HEIGHT_M = 1.5
GROUP_PALETTE = np.array([(230, 25, 75), (60, 180, 75), (0, 130, 200), (245, 130, 48), (145, 30, 180),
                          (70, 240, 240), (240, 50, 230), (210, 245, 60), (250, 190, 212), (0, 128, 128)],
                         dtype=np.uint8)


def _bounds(network) -> tuple[float, float, float, float]:
    if getattr(network, "bounds", None) is not None:
        return tuple(float(b) for b in network.bounds)
    points = np.concatenate([lane.centerline for lane in network.lanes])
    (xmin, ymin), (xmax, ymax) = points.min(axis=0), points.max(axis=0)
    return float(xmin), float(ymin), float(xmax), float(ymax)


class RerunRecorder:
    """codrive_cli.recording.base.Recorder writing a rerun .rrd file."""

    def __init__(self, flush_every: int = 200):
        self.flush_every = flush_every
        self.path: Path | None = None
        self._stream: rr.RecordingStream | None = None

    # --- Recorder protocol -------------------------------------------------------------------------------

    def start(self, scenario, network, run_dir: Path) -> None:
        run_dir = Path(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        self.path = run_dir / "episode.rrd"
        self._run_dir = run_dir
        self._half_size = (0.5 * scenario.vehicle.length, 0.5 * scenario.vehicle.width, 0.5 * VEHICLE_HEIGHT_M)
        self._arrow_m = 0.8 * scenario.vehicle.length
        self._vehicle_ids: np.ndarray | None = None   # ids of the buffered frames (fixed per buffer)
        self._times: list[float] = []
        self._states: list[np.ndarray] = []
        self._status: list[np.ndarray] = []
        self._scalars: dict[str, tuple[list[float], list[float]]] = defaultdict(lambda: ([], []))
        self._last_requests: tuple | None = None
        self._last_status: tuple[np.ndarray, np.ndarray] | None = None
        self._static_vehicles: set[int] = set()
        self.dialogue_counts: dict[str, int] = defaultdict(int)

        stream = rr.RecordingStream(APPLICATION_ID)
        stream.set_log_time_enabled(False)   # wall-clock stamps would only add a confusing second timeline
        stream.set_log_tick_enabled(False)
        stream.save(self.path, default_blueprint=episode_blueprint(_bounds(network)))
        self._stream = stream
        stream.send_recording_name(run_id(scenario))
        stream.send_property("codrive", rr.AnyValues(rerun_sdk=RERUN_VERSION, scenario=scenario.name,
                                                     scenario_hash=scenario_hash(scenario), seed=scenario.seed))
        stream.log("meta/scenario", rr.TextDocument(json.dumps(scenario.model_dump(mode="json"), indent=2),
                                                    media_type="text/plain"), static=True)
        stream.log(MAP_ROOT, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._log_map(network)

    def log_step(self, frame: StepFrame) -> None:
        ids = np.asarray(frame.vehicle_ids)
        if self._vehicle_ids is not None and not np.array_equal(ids, self._vehicle_ids):
            self._flush()
        if self._vehicle_ids is None:
            self._vehicle_ids = ids.copy()
            self._log_vehicle_statics(ids)
        self._times.append(frame.t)
        self._states.append(np.array(frame.states, dtype=np.float64))
        self._status.append(np.array(frame.status, dtype=np.int64))
        for name, value in frame.scalars.items():
            times, values = self._scalars[name]
            times.append(frame.t)
            values.append(float(value))
        self._log_requests_if_changed(frame)
        self._clear_routes_of_freed(frame.t, ids, frame.status)
        if len(self._times) >= self.flush_every:
            self._flush()

    def log_route(self, t: float, vehicle_id: int, route_xy: np.ndarray, purpose: str) -> None:
        self._at(t)
        color = geo.ROUTE_COLORS.get(purpose, geo.UNKNOWN_COLOR)
        self._stream.log(f"{MAP_ROOT}/routes/{int(vehicle_id)}",
                         rr.LineStrips3D([geo.lift(np.asarray(route_xy)[:, :2], 0.05)], radii=0.3, colors=[color],
                                         labels=[f"{int(vehicle_id)} {purpose}"]))

    def log_plan(self, t: float, vehicle_ids: np.ndarray, predicted: np.ndarray,
                 groups: tuple[tuple[int, ...], ...], stats: dict) -> None:
        """predicted: (N, H+1, 4) [x m, y m, theta rad, v m/s] per vehicle in `vehicle_ids` order."""
        self._at(t)
        ids = [int(v) for v in np.asarray(vehicle_ids)]
        predicted = np.asarray(predicted)
        group_of = {vid: g for g, members in enumerate(groups) for vid in members}
        colors = GROUP_PALETTE[[group_of.get(vid, 0) % len(GROUP_PALETTE) for vid in ids]] if ids else []
        self._stream.log(f"{MAP_ROOT}/plans", rr.LineStrips3D(geo.lift(predicted[..., :2], 0.3) if ids else [],
                                                              radii=0.25, colors=colors))
        row_of = {vid: i for i, vid in enumerate(ids)}
        links, link_colors, link_labels = [], [], []
        for g, members in enumerate(groups):
            rows = [row_of[v] for v in members if v in row_of]
            if len(rows) > 1:   # a polyline through the members' current positions marks one subgraph
                links.append(geo.lift(predicted[rows, 0, :2], 1.6))
                link_colors.append(GROUP_PALETTE[g % len(GROUP_PALETTE)])
                link_labels.append(f"subgraph {g}: {sorted(int(v) for v in members)}")
        self._stream.log(f"{MAP_ROOT}/subgraphs", rr.LineStrips3D(links, radii=0.15, colors=link_colors,
                                                                  labels=link_labels))
        self._stream.log(f"{PLANNER_ROOT}/n_subgraphs", rr.Scalars(float(len(groups))))
        self._stream.log(f"{PLANNER_ROOT}/largest_subgraph",
                         rr.Scalars(float(max((len(g) for g in groups), default=0))))
        for key, value in stats.items():
            if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
                self._stream.log(f"{PLANNER_ROOT}/{key}", rr.Scalars(float(value)))
        self._stream.log(f"{LOG_ROOT}/planner",
                         rr.TextLog(f"subgraphs {[sorted(int(v) for v in g) for g in groups]}", level="INFO"))

    def log_dialogue(self, t: float, kind: str, record: dict) -> None:
        self._at(t)
        self.dialogue_counts[kind] += 1
        self._stream.log(f"{DIALOGUE_ROOT}/{kind}",
                         rr.TextDocument(dialogue_markdown(t, kind, record), media_type=rr.MediaType.MARKDOWN))
        for image in record.get("images") or []:
            path = Path(image)
            if not path.is_absolute() and not path.exists():
                path = self._run_dir / path
            if path.is_file():
                self._stream.log(f"{BEV_ROOT}/{kind}", rr.EncodedImage(path=path))
            else:
                self._stream.log(f"{LOG_ROOT}/events", rr.TextLog(f"missing BEV image {image}", level="WARN"))

    def log_event(self, t: float, text: str) -> None:
        self._at(t)
        self._stream.log(f"{LOG_ROOT}/events", rr.TextLog(text, level="INFO"))

    def close(self) -> Path | None:
        if self._stream is None:
            return self.path
        self._flush()
        self._stream.flush(timeout_sec=120.0)
        self._stream.disconnect()
        self._stream = None
        return self.path

    # --- internals ---------------------------------------------------------------------------------------

    def _at(self, t: float) -> None:
        self._stream.set_time(TIMELINE, duration=float(t))

    def _log_map(self, network) -> None:
        lanes = [lane for lane in network.lanes if len(lane.centerline) >= 2]
        mesh = geo.road_mesh(lanes)
        self._stream.log(f"{MAP_ROOT}/map/surface",
                         rr.Mesh3D(vertex_positions=mesh.vertices, triangle_indices=mesh.triangles,
                                   albedo_factor=(90, 90, 90, 255)), static=True)
        edges = []
        for lane in lanes:
            if not lane.in_junction:   # junction connectors overlap each other: their edges would be noise
                edges.extend(geo.lift(edge, 0.02) for edge in geo.lane_edges(lane.centerline, lane.width))
        self._stream.log(f"{MAP_ROOT}/map/edges", rr.LineStrips3D(edges, radii=0.08, colors=[(255, 255, 255)]),
                         static=True)
        centers = [geo.lift(lane.centerline, 0.03) for lane in lanes]
        colors = [(120, 120, 200) if lane.in_junction else (200, 200, 200) for lane in lanes]
        self._stream.log(f"{MAP_ROOT}/map/centerlines", rr.LineStrips3D(centers, radii=0.03, colors=colors),
                         static=True)

    def _log_vehicle_statics(self, ids: np.ndarray) -> None:
        for vid in (int(v) for v in ids):
            if vid in self._static_vehicles:
                continue
            self._static_vehicles.add(vid)
            self._stream.log(f"{MAP_ROOT}/vehicles/{vid}",
                             rr.Boxes3D(half_sizes=[self._half_size], labels=[str(vid)], fill_mode="solid"),
                             rr.Arrows3D.from_fields(radii=0.15), static=True)

    def _flush(self) -> None:
        if self._times:
            self._send_vehicle_columns()
        for name, (times, values) in self._scalars.items():
            if times:
                self._stream.send_columns(f"{METRICS_ROOT}/{name}",
                                          indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(times))],
                                          columns=rr.Scalars.columns(scalars=np.asarray(values)))
        self._scalars.clear()
        self._times, self._states, self._status = [], [], []
        self._vehicle_ids = None

    def _send_vehicle_columns(self) -> None:
        states = np.stack(self._states)                                  # (T, N, 4)
        centers = geo.lift(states[..., :2], self._half_size[2])           # (T, N, 3)
        quaternions = geo.yaw_quaternions(states[..., 2])                 # (T, N, 4)
        colors = geo.lookup_colors(geo.VEHICLE_COLOR_TABLE, np.stack(self._status))  # (T, N, 4)
        arrows = geo.heading_vectors(states, self._arrow_m)               # (T, N, 3)
        time = [rr.TimeColumn(TIMELINE, duration=np.asarray(self._times))]
        for i, vid in enumerate(int(v) for v in self._vehicle_ids):
            boxes = rr.Boxes3D.columns(centers=centers[:, i], quaternions=quaternions[:, i], colors=colors[:, i])
            heading = rr.Arrows3D.columns(origins=centers[:, i], vectors=arrows[:, i], colors=colors[:, i])
            self._stream.send_columns(f"{MAP_ROOT}/vehicles/{vid}", indexes=time, columns=[*boxes, *heading])

    def _log_requests_if_changed(self, frame: StepFrame) -> None:
        state = np.asarray(frame.request_state)
        key = (len(state), state.tobytes())
        if key == self._last_requests:
            return
        self._last_requests = key
        self._at(frame.t)
        ids = np.asarray(frame.request_ids)
        at_origin = (state != ONBOARD) & (state != ARRIVED)
        to_destination = (state == ASSIGNED) | (state == ONBOARD)
        self._stream.log(f"{MAP_ROOT}/requests/origins", rr.Points3D(
            geo.lift(np.asarray(frame.request_origin)[at_origin], 0.1), radii=1.5,
            colors=geo.lookup_colors(geo.REQUEST_COLOR_TABLE, state[at_origin]),
            labels=[f"r{int(r)} {REQUEST_STATE_NAMES.get(int(s), s)}" for r, s in zip(ids[at_origin], state[at_origin])]))
        self._stream.log(f"{MAP_ROOT}/requests/destinations", rr.Points3D(
            geo.lift(np.asarray(frame.request_destination)[to_destination], 0.1), radii=1.0,
            colors=geo.lookup_colors(geo.REQUEST_COLOR_TABLE, state[to_destination]),
            labels=[f"r{int(r)} dest" for r in ids[to_destination]]))

    def _clear_routes_of_freed(self, t: float, ids: np.ndarray, status: np.ndarray) -> None:
        status = np.asarray(status)
        last = self._last_status
        self._last_status = (ids.copy(), status.copy())
        if last is None or not np.array_equal(last[0], ids):
            return
        freed = ids[(status == FREE) & (last[1] != FREE)]
        if len(freed):
            self._at(t)
            for vid in freed:
                self._stream.log(f"{MAP_ROOT}/routes/{int(vid)}", rr.Clear(recursive=False))
