"""Record one episode to `<run_dir>/episode.rrd` (rerun-sdk), on the "sim_time" timeline [s].

Entity layout (blueprint.py arranges the views):
    world/map/{surface, edges, centerlines}   static road mesh, lane edges, centre lines
    world/vehicles/<id>                       pose (Transform3D) and status colour every step; the box and
                                              heading arrow are static, in the vehicle frame
    world/requests/{origins, destinations}    request markers coloured by state, a row whenever the set changes
    world/routes/<id>                         the A* route a vehicle follows; an empty row when it becomes free
    world/plans, world/subgraphs              predicted trajectories per planning cycle, coloured by subgraph,
                                              and a polyline through the members of every multi-vehicle subgraph
    bev/<kind>                                every BEV image sent to a VLM (kind: dispatch | grouping)
    dialogue/<kind>                           one Markdown document per VLM call
    metrics/<name>                            StepFrame.scalars, every step
    planner/<name>                            per-cycle planner statistics (subgraph count and size, stats)
    log/events                                text log of episode events

Speed: a `log` call costs ~0.1-0.3 ms in the SDK, about a whole simulation step of 20 vehicles. So everything
that recurs (vehicles, scalars, requests, routes, plans) is buffered and sent with one `send_columns` per
entity once `flush_rows` vehicle-steps are buffered (a 2000-step episode of 20 vehicles: once, at close);
only the rare VLM calls and events are logged directly. The static map is converted once per network. An explicit
RecordingStream is used (never the global one), so runs in parallel processes or threads never mix.
"""

from __future__ import annotations

import functools
import json
import weakref
from collections import defaultdict
from pathlib import Path

import numpy as np
import rerun as rr

from codrive_cli.config.loader import run_id, scenario_hash
from codrive_cli.dispatch.base import FREE
from codrive_cli.recording import geometry as geo
from codrive_cli.recording.base import ARRIVED, ASSIGNED, ONBOARD, REQUEST_STATE_NAMES, StepFrame
from codrive_cli.recording.blueprint import (BEV_ROOT, DIALOGUE_ROOT, LOG_ROOT, MAP_ROOT, METRICS_ROOT,
                                             PLANNER_ROOT, episode_blueprint)
from codrive_cli.recording.text import dialogue_markdown

TIMELINE = "sim_time"
APPLICATION_ID = "codrive"
RERUN_VERSION = rr.__version__
VEHICLE_HEIGHT_M = 1.5
GROUP_PALETTE = geo.pack_colors(np.array(
    [(230, 25, 75, 255), (60, 180, 75, 255), (0, 130, 200, 255), (245, 130, 48, 255), (145, 30, 180, 255),
     (70, 240, 240, 255), (240, 50, 230, 255), (210, 245, 60, 255), (250, 190, 212, 255), (0, 128, 128, 255)]))

ROUTE_COLORS = {purpose: geo.pack_colors(np.array([rgba])) for purpose, rgba in
                [*geo.ROUTE_COLORS.items(), (None, geo.UNKNOWN_COLOR)]}   # (1,) packed, by route purpose


def _time(times: list[float]) -> list[rr.TimeColumn]:
    return [rr.TimeColumn(TIMELINE, duration=np.asarray(times, dtype=np.float64))]


@functools.lru_cache(maxsize=None)
def _batch_type(component_type: str):
    return getattr(rr.components, component_type.rsplit(".", 1)[-1] + "Batch")


def _column(descriptor, values, lengths=None) -> rr.ComponentColumn:
    """A component column built straight from its batch type: ~3x cheaper than `Archetype.columns(...)`."""
    return rr.ComponentColumn(descriptor, _batch_type(descriptor.component_type)(values), lengths=lengths)


def _concat(parts: list):
    """Join the per-row parts of one component: arrays of equal trailing shape stack, anything else flattens."""
    if all(isinstance(p, np.ndarray) for p in parts) and len({p.shape[1:] for p in parts}) == 1:
        return np.concatenate(parts)
    return [item for part in parts for item in part]


class _Rows:
    """Buffered rows of one entity: each row a batch of `n` instances at one time, sent as partitioned columns."""

    def __init__(self, archetype):
        self.archetype = archetype
        self.times: list[float] = []
        self.lengths: list[int] = []
        self.parts: dict[str, list] = defaultdict(list)

    def add(self, t: float, n: int, **components) -> None:
        self.times.append(float(t))
        self.lengths.append(int(n))
        for name, value in components.items():
            self.parts[name].append(value)

    def send(self, stream: rr.RecordingStream, path: str) -> None:
        if not self.times:
            return
        columns = [_column(getattr(self.archetype, f"descriptor_{name}")(), _concat(parts), self.lengths)
                   for name, parts in self.parts.items()]
        stream.send_columns(path, indexes=_time(self.times), columns=columns)
        self.times, self.lengths, self.parts = [], [], defaultdict(list)


_MAP_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _map_archetypes(network) -> list[tuple[str, object]]:
    """The static map as (entity path, archetype); converted once per network object (networks are memoised)."""
    try:
        return _MAP_CACHE[network]
    except (KeyError, TypeError):
        pass
    lanes = geo.lane_geometry(network.lanes)
    mesh = geo.road_mesh(lanes)
    outside = ~lanes.in_junction   # junction connectors overlap each other: their edges would be noise
    edges = [geo.lift(e, 0.02) for side in (lanes.left, lanes.right)
             for e, keep in zip(geo.split_lanes(side, lanes.offsets), outside) if keep]
    centers = [geo.lift(c, 0.03) for c in geo.split_lanes(lanes.centers, lanes.offsets)]
    center_colors = geo.pack_colors(np.where(lanes.in_junction[:, None], [[120, 120, 200, 255]],
                                             [[200, 200, 200, 255]]))
    archetypes = [
        (f"{MAP_ROOT}/map/surface", rr.Mesh3D(vertex_positions=mesh.vertices, triangle_indices=mesh.triangles,
                                             albedo_factor=(90, 90, 90, 255))),
        (f"{MAP_ROOT}/map/edges", rr.LineStrips3D(edges, radii=0.08, colors=[(255, 255, 255)])),
        (f"{MAP_ROOT}/map/centerlines", rr.LineStrips3D(centers, radii=0.03, colors=center_colors)),
    ]
    try:
        _MAP_CACHE[network] = archetypes
    except TypeError:   # an object that takes no weak reference is simply not cached
        pass
    return archetypes


def _bounds(network) -> tuple[float, float, float, float]:
    if getattr(network, "bounds", None) is not None:
        return tuple(float(b) for b in network.bounds)
    points = np.concatenate([lane.centerline for lane in network.lanes])
    (xmin, ymin), (xmax, ymax) = points.min(axis=0), points.max(axis=0)
    return float(xmin), float(ymin), float(xmax), float(ymax)


class RerunRecorder:
    """codrive_cli.recording.base.Recorder writing a rerun .rrd file."""

    def __init__(self, flush_rows: int = 100_000):
        self.flush_rows = flush_rows   # buffered vehicle-steps before a send (about 5 MB)
        self.path: Path | None = None
        self._stream: rr.RecordingStream | None = None

    # --- Recorder protocol -------------------------------------------------------------------------------

    def start(self, scenario, network, run_dir: Path) -> None:
        run_dir = Path(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        self.path = run_dir / "episode.rrd"
        self._run_dir = run_dir
        self._half_size = (0.5 * scenario.vehicle.length, 0.5 * scenario.vehicle.width, 0.5 * VEHICLE_HEIGHT_M)
        self._vehicle_ids: np.ndarray | None = None   # the fleet of the buffered steps
        self._ids_source = None                       # the array it was copied from (an identity fast path)
        self._times: list[float] = []
        self._states: list[np.ndarray] = []
        self._status: list[np.ndarray] = []
        self._step_scalars: list[dict[str, float]] = []   # StepFrame.scalars of the buffered steps
        self._scalars: dict[str, tuple[list[float], list[float]]] = defaultdict(lambda: ([], []))
        self._rows: dict[str, _Rows] = {}
        self._last_requests: tuple | None = None
        self._last_status: np.ndarray | None = None
        self._last_status_ids: np.ndarray | None = None
        self._static_vehicles: set[int] = set()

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
        stream.log(f"{MAP_ROOT}/requests/origins", rr.Points3D.from_fields(radii=1.5), static=True)
        stream.log(f"{MAP_ROOT}/requests/destinations", rr.Points3D.from_fields(radii=1.0), static=True)
        stream.log(f"{MAP_ROOT}/plans", rr.LineStrips3D.from_fields(radii=0.25), static=True)
        stream.log(f"{MAP_ROOT}/subgraphs", rr.LineStrips3D.from_fields(radii=0.15), static=True)

    def log_step(self, frame: StepFrame) -> None:
        ids = frame.vehicle_ids
        if self._vehicle_ids is not None and ids is not self._ids_source and not np.array_equal(ids, self._vehicle_ids):
            self._drain_steps()   # the fleet changed: its columns end here
        if self._vehicle_ids is None:
            self._vehicle_ids, self._ids_source = np.array(ids), ids
            self._log_vehicle_statics(ids)
        status = np.array(frame.status, dtype=np.int64)   # a copy: the episode updates status in place
        self._times.append(frame.t)
        self._states.append(np.array(frame.states, dtype=np.float64))
        self._status.append(status)
        self._step_scalars.append(dict(frame.scalars))
        self._requests_if_changed(frame)
        self._clear_routes_of_freed(frame.t, ids, status)
        if len(self._times) * len(ids) >= self.flush_rows:
            self._flush()

    def log_route(self, t: float, vehicle_id: int, route_xy: np.ndarray, purpose: str) -> None:
        color = ROUTE_COLORS.get(purpose, ROUTE_COLORS[None])
        self._row(f"{MAP_ROOT}/routes/{int(vehicle_id)}", rr.LineStrips3D).add(
            t, 1, strips=[geo.lift(np.asarray(route_xy)[:, :2], 0.05)], colors=color)   # width: the view default

    def log_plan(self, t: float, vehicle_ids: np.ndarray, predicted: np.ndarray,
                 groups: tuple[tuple[int, ...], ...], stats: dict) -> None:
        """predicted: (N, H+1, 4) [x m, y m, theta rad, v m/s], rows in `vehicle_ids` order."""
        ids = [int(v) for v in np.asarray(vehicle_ids)]
        predicted = np.asarray(predicted, dtype=np.float64).reshape(len(ids), -1, 4)
        group_of = {int(v): g for g, members in enumerate(groups) for v in members}
        colors = GROUP_PALETTE[[group_of.get(v, 0) % len(GROUP_PALETTE) for v in ids]]
        self._row(f"{MAP_ROOT}/plans", rr.LineStrips3D).add(t, len(ids), strips=geo.lift(predicted[..., :2], 0.3),
                                                            colors=colors)
        row_of = {v: i for i, v in enumerate(ids)}
        links, link_colors, labels = [], [], []
        for g, members in enumerate(groups):
            rows = [row_of[int(v)] for v in members if int(v) in row_of]
            if len(rows) > 1:
                links.append(geo.lift(predicted[rows, 0, :2], 1.6))
                link_colors.append(GROUP_PALETTE[g % len(GROUP_PALETTE)])
                labels.append(f"subgraph {g}: {sorted(int(v) for v in members)}")
        self._row(f"{MAP_ROOT}/subgraphs", rr.LineStrips3D).add(
            t, len(links), strips=links, colors=np.array(link_colors, dtype=np.uint32), labels=labels)
        self._scalar(f"{PLANNER_ROOT}/n_subgraphs", t, len(groups))
        self._scalar(f"{PLANNER_ROOT}/largest_subgraph", t, max((len(g) for g in groups), default=0))
        for key, value in stats.items():
            if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_)):
                self._scalar(f"{PLANNER_ROOT}/{key}", t, value)

    def log_dialogue(self, t: float, kind: str, record: dict) -> None:
        self._at(t)
        self._stream.log(f"{DIALOGUE_ROOT}/{kind}",
                         rr.TextDocument(dialogue_markdown(t, kind, record), media_type=rr.MediaType.MARKDOWN))
        for image in record.get("images") or []:
            path = Path(image)
            if not path.is_absolute() and not path.exists():
                path = self._run_dir / path
            if path.is_file():
                self._stream.log(f"{BEV_ROOT}/{kind}", rr.EncodedImage(path=path))
            else:
                self._row(f"{LOG_ROOT}/events", rr.TextLog).add(t, 1, text=[f"missing BEV image {image}"],
                                                                level=["WARN"])

    def log_event(self, t: float, text: str) -> None:
        self._row(f"{LOG_ROOT}/events", rr.TextLog).add(t, 1, text=[text], level=["INFO"])

    def close(self) -> Path | None:
        if self._stream is None:
            return self.path
        self._flush()
        self._stream.flush(timeout_sec=120.0)
        self._stream.disconnect()
        self._stream = None
        return self.path

    # --- buffering ---------------------------------------------------------------------------------------

    def _at(self, t: float) -> None:
        self._stream.set_time(TIMELINE, duration=float(t))

    def _row(self, path: str, archetype) -> _Rows:
        rows = self._rows.get(path)
        if rows is None:
            rows = self._rows[path] = _Rows(archetype)
        return rows

    def _scalar(self, path: str, t: float, value) -> None:
        times, values = self._scalars[path]
        times.append(float(t))
        values.append(float(value))

    def _flush(self) -> None:
        self._drain_steps()
        for path, (times, values) in self._scalars.items():
            if times:
                self._stream.send_columns(path, indexes=_time(times),
                                          columns=[_column(rr.Scalars.descriptor_scalars(), np.asarray(values))])
        self._scalars.clear()
        for path, rows in self._rows.items():
            rows.send(self._stream, path)

    def _drain_steps(self) -> None:
        """Send the buffered vehicle poses and move the buffered step scalars to the scalar buffers."""
        for name in {name for scalars in self._step_scalars for name in scalars}:
            times, values = self._scalars[f"{METRICS_ROOT}/{name}"]
            times += [t for t, scalars in zip(self._times, self._step_scalars) if name in scalars]
            values += [float(scalars[name]) for scalars in self._step_scalars if name in scalars]
        if self._times:
            self._send_vehicle_columns()
        self._times, self._states, self._status, self._step_scalars = [], [], [], []
        self._vehicle_ids = None

    def _send_vehicle_columns(self) -> None:
        """Each vehicle's pose as a Transform3D column (its box and arrow are static, in the vehicle frame)."""
        states = np.stack(self._states, axis=1)                                           # (N, T, 4)
        translations = np.ascontiguousarray(geo.lift(states[..., :2]))                    # (N, T, 3)
        quaternions = np.ascontiguousarray(geo.yaw_quaternions(states[..., 2]))           # (N, T, 4)
        colors = np.ascontiguousarray(geo.pack_colors(
            geo.lookup_colors(geo.VEHICLE_COLOR_TABLE, np.stack(self._status, axis=1))))  # (N, T)
        time = _time(self._times)
        for i, vid in enumerate(int(v) for v in self._vehicle_ids):
            columns = [_column(rr.Transform3D.descriptor_translation(), translations[i]),
                       _column(rr.Transform3D.descriptor_quaternion(), quaternions[i]),
                       _column(rr.Boxes3D.descriptor_colors(), colors[i])]
            self._stream.send_columns(f"{MAP_ROOT}/vehicles/{vid}", indexes=time, columns=columns)

    # --- what is drawn -----------------------------------------------------------------------------------

    def _log_map(self, network) -> None:
        for path, archetype in _map_archetypes(network):
            self._stream.log(path, archetype, static=True)

    def _log_vehicle_statics(self, ids: np.ndarray) -> None:
        """Box and heading arrow in the vehicle frame, and the id label: static, one columnar send per vehicle."""
        length, _, height = (2 * h for h in self._half_size)
        shape = [
            (rr.Boxes3D.descriptor_centers(), [(0.0, 0.0, 0.5 * height)]),
            (rr.Boxes3D.descriptor_half_sizes(), [self._half_size]),
            (rr.Boxes3D.descriptor_fill_mode(), ["solid"]),
            (rr.Arrows3D.descriptor_origins(), [(0.0, 0.0, height + 0.1)]),
            (rr.Arrows3D.descriptor_vectors(), [(0.8 * length, 0.0, 0.0)]),
            (rr.Arrows3D.descriptor_radii(), [0.15]),
            (rr.Arrows3D.descriptor_colors(), [0xFFFFFFFF]),
        ]
        for vid in (int(v) for v in ids):
            if vid not in self._static_vehicles:
                self._static_vehicles.add(vid)
                columns = [_column(d, v) for d, v in shape] + [_column(rr.Boxes3D.descriptor_labels(), [str(vid)])]
                self._stream.send_columns(f"{MAP_ROOT}/vehicles/{vid}", indexes=[], columns=columns)   # static

    def _requests_if_changed(self, frame: StepFrame) -> None:
        state = np.asarray(frame.request_state)
        key = (len(state), state.tobytes())
        if key == self._last_requests:
            return
        self._last_requests = key
        ids = np.asarray(frame.request_ids)
        names = [f"r{int(r)} {REQUEST_STATE_NAMES.get(int(s), s)}" for r, s in zip(ids, state)]
        colors = geo.pack_colors(geo.lookup_colors(geo.REQUEST_COLOR_TABLE, state))
        at_origin = np.flatnonzero((state != ONBOARD) & (state != ARRIVED))
        to_destination = np.flatnonzero((state == ASSIGNED) | (state == ONBOARD))
        self._row(f"{MAP_ROOT}/requests/origins", rr.Points3D).add(
            frame.t, len(at_origin), positions=geo.lift(np.asarray(frame.request_origin)[at_origin], 0.1),
            colors=colors[at_origin], labels=[names[i] for i in at_origin])
        destinations = np.asarray(frame.request_destination)[to_destination]
        self._row(f"{MAP_ROOT}/requests/destinations", rr.Points3D).add(
            frame.t, len(to_destination), positions=geo.lift(destinations, 0.1), colors=colors[to_destination],
            labels=[f"r{int(ids[i])} dest" for i in to_destination])

    def _clear_routes_of_freed(self, t: float, ids: np.ndarray, status: np.ndarray) -> None:
        last, last_ids = self._last_status, self._last_status_ids
        self._last_status, self._last_status_ids = status, ids
        if last is None or last.tobytes() == status.tobytes():
            return
        if last_ids is not ids and not np.array_equal(last_ids, ids):
            return
        for vid in ids[(status == FREE) & (last != FREE)]:
            path = f"{MAP_ROOT}/routes/{int(vid)}"
            if path in self._rows:   # an empty row clears the drawn route
                self._row(path, rr.LineStrips3D).add(t, 0, strips=[], colors=np.zeros(0, np.uint32))
