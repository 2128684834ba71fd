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

Speed: a `log` call costs ~0.1-0.3 ms in the SDK, about a whole simulation step of 20 vehicles, and rerun's
Batch classes convert their input item by item. So the hooks only keep raw copies of the numbers (a few us a
step); everything is turned into arrow columns in one piece (columns.py) and sent with one `send_columns` per
entity once `flush_rows` vehicle-steps are buffered or `flush_wall_s` of wall time have passed. The static map
is converted once per network. An explicit RecordingStream is used (never the global one), so parallel runs
never mix.

Kill safety: the stream goes to a rerun MemoryRecording, drained after each send into one encoded segment that
segmented_rrd.py appends to the file (one write and fdatasync). The drain (rerun encodes without the GIL) runs on
one short-lived thread while the episode goes on, joined before the next send: at 1000 vehicles this costs less
than the file sink did, whose thread encoded while the episode waited in `flush`. The file verifies with plain
`rerun rrd verify` at every moment from `start` on (blueprint, map and scenario are written there), so a SIGKILL
loses only the steps of the last one or two flush periods; `close` joins the segments into one ordinary stream.
"""

from __future__ import annotations

import itertools
import json
import math
import mimetypes
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr

from codrive_cli.config import scenario_hash
from codrive_cli.core.states import ARRIVED, ASSIGNED, FREE, ONBOARD, REQUEST_STATE_NAMES
from codrive_cli.recording import geometry as geo
from codrive_cli.recording.base import StepFrame
from codrive_cli.recording.buffers import FleetSteps, PlanRow, RouteRow, SubgraphLayout, subgraph_layout
from codrive_cli.recording.blueprint import (BEV_ROOT, DIALOGUE_ROOT, LOG_ROOT, MAP_ROOT, METRICS_ROOT,
                                             PLANNER_ROOT, episode_blueprint)
from codrive_cli.recording.columns import column, offsets, times, values
from codrive_cli.recording.segmented_rrd import SegmentedRrd
from codrive_cli.recording.static import map_archetypes, map_bounds, state_labels, vehicle_shape
from codrive_cli.recording.text import dialogue_markdown

APPLICATION_ID = "codrive"
RERUN_VERSION = rr.__version__
VEHICLE_HEIGHT_M = 1.5
ROUTE_COLORS = {purpose: int(geo.pack_colors(np.array(rgba))) for purpose, rgba in
                [*geo.ROUTE_COLORS.items(), (None, geo.UNKNOWN_COLOR)]}   # packed, by route purpose

TRANSLATION, QUATERNION = rr.Transform3D.descriptor_translation(), rr.Transform3D.descriptor_quaternion()
BOX_COLORS = rr.Boxes3D.descriptor_colors()
POSITIONS, POINT_COLORS, POINT_LABELS = (rr.Points3D.descriptor_positions(), rr.Points3D.descriptor_colors(),
                                         rr.Points3D.descriptor_labels())
STRIPS, STRIP_COLORS, STRIP_LABELS = (rr.LineStrips3D.descriptor_strips(), rr.LineStrips3D.descriptor_colors(),
                                      rr.LineStrips3D.descriptor_labels())
SCALARS = rr.Scalars.descriptor_scalars()


class RerunRecorder:
    """codrive_cli.recording.base.Recorder writing a rerun .rrd file."""

    def __init__(self, flush_rows: int = 100_000, flush_wall_s: float = 2.0, background_writes: bool = True):
        self.flush_rows = flush_rows     # buffered vehicle-steps before a send (40 B each: 4 MB)
        self.flush_wall_s = flush_wall_s  # and at least this often [wall s], so a killed run loses only the last
                                          # seconds: each flush appends a segment to the file
        self.background_writes = background_writes   # encode and write a segment while the episode goes on
        self._writer: threading.Thread | None = None
        self._writer_error: BaseException | None = None
        self.path: Path | None = None
        self._scenario = None
        self._stream: rr.RecordingStream | None = None
        self._memory: rr.MemoryRecording | None = None
        self._file: SegmentedRrd | None = None

    # --- Recorder protocol -------------------------------------------------------------------------------

    def start(self, scenario, network, run_dir: Path) -> None:
        run_dir = Path(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        self.path = run_dir / "episode.rrd"
        self._run_dir = run_dir
        self._scenario, self._network = scenario, network
        density = scenario.output.recording
        self._route_step_m = float(density.route_step_m)
        full = density.full_rate_vehicles
        self._plan_ids = None if density.plans == "all" or full is None else \
            np.arange(full) if isinstance(full, int) else np.array(sorted(full), dtype=np.int64)
        self._vehicle_shape = vehicle_shape(
            (0.5 * scenario.vehicle.length, 0.5 * scenario.vehicle.width, 0.5 * VEHICLE_HEIGHT_M))
        self._n_steps = 0                                  # log_step calls so far
        self._steps: FleetSteps | None = None
        self._buffers: dict[bytes, FleetSteps] = {}       # one per vehicle set logged (all, full-rate subset)
        self._last_flush = time.monotonic()
        self._static_vehicles: set[int] = set()
        self._request_key: bytes | None = None
        self._requests: list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self._routes: dict[int, list[RouteRow]] = defaultdict(list)
        self._first_route: dict[int, int] = {}             # vehicle id -> number of steps before its first route
        self._plans: list[PlanRow] = []
        self._documents: dict[str, tuple[list[float], list[str]]] = defaultdict(lambda: ([], []))
        self._images: dict[str, tuple[list[float], list[bytes], list[str]]] = defaultdict(lambda: ([], [], []))
        self._events: list[tuple[float, str, str]] = []
        self._open()   # blueprint, map and scenario on disk before the first step: a kill from here on leaves a file

    def log_step(self, frame: StepFrame) -> None:
        steps = self._steps
        if steps is None or not steps.holds(frame.vehicle_ids):
            key = np.asarray(frame.vehicle_ids, dtype=np.int64).tobytes()
            steps = self._buffers.get(key)
            if steps is None:
                if len(self._buffers) >= 2:   # the fleet changed: the old sets' columns end here
                    self._join_writer()
                    self._send_steps()
                    self._buffers.clear()
                capacity = max(1, math.ceil(self.flush_rows / max(1, len(frame.vehicle_ids))))
                steps = self._buffers[key] = FleetSteps(frame.vehicle_ids, self._n_steps, capacity)
            self._steps = steps
        full = steps.add(frame, self._n_steps)
        self._n_steps += 1
        key = np.asarray(frame.request_state).tobytes() + np.asarray(frame.request_ids).tobytes()
        if key != self._request_key:
            self._request_key = key
            self._requests.append((frame.t, np.array(frame.request_ids, dtype=np.int64),
                                   np.array(frame.request_origin, dtype=np.float64).reshape(-1, 2),
                                   np.array(frame.request_destination, dtype=np.float64).reshape(-1, 2),
                                   np.array(frame.request_state, dtype=np.int64)))
        if full or (self._n_steps % 16 == 0 and time.monotonic() - self._last_flush > self.flush_wall_s):
            self._flush()
            self._write_segment(background=self.background_writes)
            self._last_flush = time.monotonic()

    def log_route(self, t: float, vehicle_id: int, route_xy: np.ndarray, purpose: str) -> None:
        vid = int(vehicle_id)
        self._first_route.setdefault(vid, self._n_steps)
        points = geo.lift(geo.thin_polyline(np.asarray(route_xy)[:, :2], self._route_step_m), 0.05)
        self._routes[vid].append(RouteRow(float(t), 2 * self._n_steps - 1, points,
                                        ROUTE_COLORS.get(purpose, ROUTE_COLORS[None])))

    def log_plan(self, t: float, vehicle_ids: np.ndarray, predicted: np.ndarray,
                 groups: tuple[tuple[int, ...], ...], stats: dict) -> None:
        """predicted: (N, H+1, 4) [x m, y m, theta rad, v m/s], rows in `vehicle_ids` order."""
        ids = np.array(vehicle_ids, dtype=np.int64)
        xy = np.asarray(predicted, dtype=np.float64).reshape(len(ids), -1, 4)[..., :2].astype(np.float32)
        if self._plan_ids is not None:   # recording.plans: full_rate
            keep = np.isin(ids, self._plan_ids)
            ids, xy = ids[keep], xy[keep]
        self._plans.append(PlanRow(float(t), ids, xy, tuple(map(tuple, groups)), dict(stats)))

    def log_dialogue(self, t: float, kind: str, record: dict) -> None:
        times_, texts = self._documents[kind]
        times_.append(float(t))
        texts.append(dialogue_markdown(t, kind, record))
        for image in record.get("images") or []:
            path = Path(image)
            if not path.is_absolute() and not path.exists():
                path = self._run_dir / path
            if path.is_file():   # read now: the episode may go on to overwrite or remove its images
                times_, blobs, media_types = self._images[kind]
                times_.append(float(t))
                blobs.append(path.read_bytes())
                media_types.append(mimetypes.guess_type(path.name)[0] or "image/png")
            else:
                self._events.append((float(t), f"missing BEV image {image}", "WARN"))

    def log_event(self, t: float, text: str) -> None:
        self._events.append((float(t), str(text), "INFO"))

    def close(self) -> Path | None:
        if self._scenario is None:   # never started, or closed already
            return self.path
        self._flush()
        self._write_segment()
        self._stream.disconnect()
        self._file.close()
        self._stream = self._memory = self._file = self._scenario = self._network = None
        return self.path

    # --- sending the buffers -----------------------------------------------------------------------------

    def _send(self, path: str, t, columns) -> None:
        self._open().send_columns(path, indexes=times(t), columns=columns)

    def _write_segment(self, background: bool = False) -> None:
        """Encode what was sent since the last segment and append it to the file; with `background`, on a
        thread while the episode goes on (rerun releases the GIL to encode), joined before the next send."""
        self._join_writer()
        if background:
            self._writer = threading.Thread(target=self._append_drained, name="rrd-segment", daemon=True)
            self._writer.start()
        else:
            self._append_drained()

    def _append_drained(self) -> None:
        try:
            self._file.append(self._memory.drain_as_bytes())
        except BaseException as exc:   # raised again in the episode's thread, at the next join
            self._writer_error = exc

    def _join_writer(self) -> None:
        if self._writer is not None:
            self._writer.join()
            self._writer = None
        if self._writer_error is not None:
            error, self._writer_error = self._writer_error, None
            raise error

    def _open(self) -> rr.RecordingStream:
        """The recording stream. The scenario, the static map and the blueprint are written at once: the file's
        first stream, whose footer makes the file verify from then on."""
        if self._stream is not None:
            return self._stream
        scenario, network = self._scenario, self._network
        stream = self._stream = rr.RecordingStream(APPLICATION_ID)
        stream.set_log_time_enabled(False)   # wall-clock stamps would only add a confusing second timeline
        stream.set_log_tick_enabled(False)
        self._memory = stream.memory_recording()
        self._file = SegmentedRrd(self.path)
        stream.send_recording_name(self._run_dir.name)   # the run id: the episode records into <out>/<run_id>/
        stream.send_property("codrive", rr.AnyValues(rerun_sdk=RERUN_VERSION, scenario=scenario.name,
                                                     scenario_hash=scenario_hash(scenario), seed=scenario.seed))
        stream.log("meta/scenario", rr.TextDocument(json.dumps(scenario.model_dump(mode="json"), indent=2),
                                                    media_type="text/plain"), static=True)
        stream.log(MAP_ROOT, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for path, archetype in map_archetypes(network):
            stream.log(path, archetype, static=True)
        stream.log(f"{MAP_ROOT}/requests/origins", rr.Points3D.from_fields(radii=1.5), static=True)
        stream.log(f"{MAP_ROOT}/requests/destinations", rr.Points3D.from_fields(radii=1.0), static=True)
        stream.log(f"{MAP_ROOT}/plans", rr.LineStrips3D.from_fields(radii=0.25), static=True)
        stream.log(f"{MAP_ROOT}/subgraphs", rr.LineStrips3D.from_fields(radii=0.15), static=True)
        stream.send_blueprint(episode_blueprint(map_bounds(network)), make_active=False, make_default=True)
        self._write_segment()
        return stream

    def _flush(self) -> None:
        self._join_writer()   # the stream takes nothing new while a segment is drained
        self._send_steps()   # first: it adds the clearing rows of the routes
        self._send_requests()
        self._send_routes()
        self._send_plans()
        for kind, (t, texts) in self._documents.items():
            self._send(f"{DIALOGUE_ROOT}/{kind}", t,
                       rr.TextDocument.columns(text=texts, media_type=[rr.MediaType.MARKDOWN] * len(texts)))
        for kind, (t, blobs, media_types) in self._images.items():
            self._send(f"{BEV_ROOT}/{kind}", t, rr.EncodedImage.columns(blob=blobs, media_type=media_types))
        self._documents.clear()
        self._images.clear()
        if self._events:
            t, text, level = zip(*self._events)
            self._send(f"{LOG_ROOT}/events", t, [column(rr.TextLog.descriptor_text(), pa.array(text)),
                                                 column(rr.TextLog.descriptor_level(), pa.array(level))])
            self._events = []

    def _send_steps(self) -> None:
        for steps in self._buffers.values():
            self._send_fleet_steps(steps)

    def _send_fleet_steps(self, steps: "FleetSteps") -> None:
        """Each vehicle's pose and status colour as columns of one entity (its box and arrow once, static), then
        the step scalars."""
        if not steps.times:
            return
        ids, n = steps.ids, len(steps.times)
        for vid in ids.tolist():
            if vid not in self._static_vehicles:
                self._static_vehicles.add(vid)
                label = column(rr.Boxes3D.descriptor_labels(), pa.array([str(vid)]))
                self._open().send_columns(f"{MAP_ROOT}/vehicles/{vid}", indexes=[],
                                          columns=[*self._vehicle_shape, label])
        states = steps.states[:n].transpose(1, 0, 2)                  # (N, T, 4), vehicle-major below
        status = steps.status[:n].T                                   # (N, T)
        translations = values(TRANSLATION, geo.lift(states[..., :2]).reshape(-1, 3))
        quaternions = values(QUATERNION, geo.yaw_quaternions(states[..., 2]).reshape(-1, 4))
        colors = values(BOX_COLORS, geo.lookup_colors(geo.VEHICLE_PACKED_COLORS, status).ravel())
        index, rows = times(steps.times), np.arange(n + 1, dtype=np.int32)
        for i, vid in enumerate(ids.tolist()):
            columns = [column(d, a.slice(i * n, n), rows) for d, a in   # slices of the fleet's arrays: no copy
                       ((TRANSLATION, translations), (QUATERNION, quaternions), (BOX_COLORS, colors))]
            self._open().send_columns(f"{MAP_ROOT}/vehicles/{vid}", indexes=index, columns=columns)
        self._clear_routes_of_freed(steps, status)
        self._send_step_scalars(steps.times, steps.scalars)
        steps.first_step += n
        steps.times, steps.scalars, steps.step_index = [], [], []

    def _clear_routes_of_freed(self, steps: FleetSteps, status: np.ndarray) -> None:
        """An empty route row where a routed vehicle becomes free. status: (N, T) of the buffered steps."""
        before = status[:, :-1]
        if steps.last_status is not None:
            before = np.concatenate([steps.last_status[:, None], before], axis=1)
        steps.last_status = status[:, -1].copy()
        skipped = status.shape[1] - before.shape[1]   # the first step has nothing to compare with
        freed = (status[:, skipped:] == FREE) & (before != FREE)
        for i, k in zip(*np.nonzero(freed)):
            vid, k = int(steps.ids[i]), skipped + int(k)
            step = steps.step_index[k]
            if self._first_route.get(vid, step + 1) <= step:
                self._routes[vid].append(RouteRow(float(steps.times[k]), 2 * step, None, 0))

    def _send_step_scalars(self, t: list[float], scalars: list[dict[str, float]]) -> None:
        """StepFrame.scalars: one column per name and run of steps with the same names."""
        first = 0
        for names, run in itertools.groupby(scalars, key=tuple):
            rows = [tuple(step.values()) for step in run]
            table = np.array(rows, dtype=np.float64).reshape(len(rows), len(names))
            index = times(t[first:first + len(rows)])
            first += len(rows)
            for j, name in enumerate(names):
                self._open().send_columns(f"{METRICS_ROOT}/{name}", indexes=index,
                                          columns=[column(SCALARS, values(SCALARS, table[:, j]))])

    def _send_requests(self) -> None:
        """Origins of requests not yet picked up and destinations of those assigned or on board, per change."""
        if not self._requests:
            return
        t, ids, origin, destination, state = zip(*self._requests)
        row = np.repeat(np.arange(len(t)), [len(s) for s in state])
        ids, origin, destination, state = map(np.concatenate, (ids, origin, destination, state))
        colors = geo.lookup_colors(geo.REQUEST_PACKED_COLORS, state)
        at_origin = (state != ONBOARD) & (state != ARRIVED)
        to_destination = (state == ASSIGNED) | (state == ONBOARD)
        labels = {"origins": state_labels(lambda r, s: f"r{r} {REQUEST_STATE_NAMES.get(s, s)}", ids[at_origin],
                                     state[at_origin]),
                  "destinations": state_labels(lambda r: f"r{r} dest", ids[to_destination])}
        for name, keep, points in [("origins", at_origin, origin), ("destinations", to_destination, destination)]:
            rows = offsets(np.bincount(row[keep], minlength=len(t)))
            self._send(f"{MAP_ROOT}/requests/{name}", t, [
                column(POSITIONS, values(POSITIONS, geo.lift(points[keep], 0.1)), rows),
                column(POINT_COLORS, values(POINT_COLORS, colors[keep]), rows),
                column(POINT_LABELS, labels[name], rows)])
        self._requests = []

    def _send_routes(self) -> None:
        for vid, routes in self._routes.items():
            if not routes:
                continue
            routes.sort(key=lambda r: (r.t, r.order))
            drawn = [r for r in routes if r.points is not None]
            rows = offsets([0 if r.points is None else 1 for r in routes])
            points = np.concatenate([r.points for r in drawn]) if drawn else np.zeros((0, 3), np.float32)
            strips = values(STRIPS, points, strip_lengths=[len(r.points) for r in drawn])
            self._send(f"{MAP_ROOT}/routes/{vid}", [r.t for r in routes], [
                column(STRIPS, strips, rows),
                column(STRIP_COLORS, values(STRIP_COLORS, [r.color for r in drawn]), rows)])
        self._routes = defaultdict(list)

    def _send_plans(self) -> None:
        """Predicted trajectories coloured by subgraph, and a link through each multi-vehicle subgraph."""
        plans, self._plans = self._plans, []
        if not plans:
            return
        layouts: dict[tuple, SubgraphLayout] = {}   # planning cycles often repeat the fleet and its grouping
        for plan in plans:
            key = (plan.vehicle_ids.tobytes(), plan.groups)
            if key not in layouts:
                layouts[key] = subgraph_layout(plan.vehicle_ids.tolist(), plan.groups)
        drawn = [layouts[(plan.vehicle_ids.tobytes(), plan.groups)] for plan in plans]
        t, n_vehicles = [plan.t for plan in plans], [len(plan.xy) for plan in plans]
        points = geo.lift(np.concatenate([plan.xy.reshape(-1, 2) for plan in plans]), 0.3)
        strip_lengths = np.repeat([plan.xy.shape[1] for plan in plans], n_vehicles)
        rows = offsets(n_vehicles)
        self._send(f"{MAP_ROOT}/plans", t, [
            column(STRIPS, values(STRIPS, points, strip_lengths), rows),
            column(STRIP_COLORS, values(STRIP_COLORS, np.concatenate([d.colors for d in drawn])), rows)])
        first_rows = rows[:-1]   # where each plan's vehicles start among all plans' vehicles
        link_rows = np.concatenate([first + np.asarray(d.link_rows, dtype=np.int64)
                                    for first, d in zip(first_rows, drawn)])
        starts = np.concatenate([plan.xy[:, 0] for plan in plans])   # (sum N, 2) the vehicles' current positions
        links = geo.lift(starts[link_rows], 1.6)
        rows = offsets([len(d.link_lengths) for d in drawn])
        self._send_planner_scalars(plans)
        self._send(f"{MAP_ROOT}/subgraphs", t, [
            column(STRIPS, values(STRIPS, links, [n for d in drawn for n in d.link_lengths]), rows),
            column(STRIP_COLORS, values(STRIP_COLORS, [c for d in drawn for c in d.link_colors]), rows),
            column(STRIP_LABELS, pa.array([label for d in drawn for label in d.labels], type=pa.string()), rows)])

    def _send_planner_scalars(self, plans: list[PlanRow]) -> None:
        """Subgraph count and size, and every numeric planner statistic (booleans are not plotted), per cycle."""
        series: dict[str, tuple[list[float], list[float]]] = defaultdict(lambda: ([], []))
        for plan in plans:
            numbers = {"n_subgraphs": len(plan.groups), "largest_subgraph": max(map(len, plan.groups), default=0)}
            numbers.update((key, value) for key, value in plan.stats.items() if
                           isinstance(value, (int, float, np.integer, np.floating)) and
                           not isinstance(value, (bool, np.bool_)))
            for key, value in numbers.items():
                times_, values_ = series[key]
                times_.append(plan.t)
                values_.append(float(value))
        for key, (t, v) in series.items():
            self._send(f"{PLANNER_ROOT}/{key}", t, [column(SCALARS, values(SCALARS, v))])
