"""Background traffic (`traffic`): vehicles beside the taxis that make one trip each, human-driven or cooperative.

They live in the fleet's arrays, after the taxis: a pool of rows (`traffic.max_vehicles`), each OFF_MAP between
trips (parked far off the map, start_at = inf, no route) and HUMAN or CAV while on one. So every mechanism that sees
the fleet sees them: leader following, junction rules, the collision check, the recording. The dispatchers never
do (they take FREE taxis only).

- Entering (`TrafficStage`, after the step): a trip whose time has come waits until no vehicle on the map is
  within `insertion.room_m` of its origin, nor approaching it from within its stopping distance, and a row is
  free; then it stands there at rest on an A* route to its destination, driven through (its speed caps do not
  stop it at the end). A trip that waits `insertion.max_wait_s` gives up (background_not_inserted).
- Leaving: at its destination (its rear axle within ARRIVE_M of the route's end) the vehicle leaves the map and
  its trip is a row of `traffic.parquet`: entry, exit, length, free-flow time (the route at its speed caps).
- Driving (`DriveStage`, before the step): a human-driven row's controls are its driver's (traffic/drive.py: IDM
  on the nearest obstacle ahead, the vehicle it last found in its way while they converge, and its junction stop
  line; pure pursuit); a cooperative row keeps the plan's, unless it would run into a driver (traffic/emergency.py:
  one ahead on its route, going the same way, closer than both braking at their hardest need; or one its plan
  meets before it could stop, where braking keeps them apart): then it brakes at its hardest for the step
  (`emergency_brakes`: between re-plans the fleet follows its plans blind), and the fleet re-plans at the next
  step (the others' plans counted on its old one).
- Predicting (`Background.predict`, for the plan stage): each human-driven row's states over the planning horizon,
  which the cooperative planner keeps its collision rows against (planning/cooperative.py); `prediction_error_*`
  in summary.json measure them against what the drivers then did.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from scipy.spatial import cKDTree

from codrive_cli.core.states import CAV, HUMAN, OFF_MAP, STANDING_SPEED, STATUS_NAMES
from codrive_cli.io.stream import TableStream
from codrive_cli.roads.routing import make_route
from codrive_cli.sim.fleet import OFF_MAP_SPACING_M, OFF_MAP_XY
from codrive_cli.sim.route_pack import PerVehicle, RoutePack
from codrive_cli.traffic.drive import NO_LEADER, DriveParams, Drivers, drive_controls, look_ahead, predict
from codrive_cli.traffic.emergency import ConflictParams, conflict_brakes, emergency
from codrive_cli.traffic.flows import background_trips, pool_size

ARRIVE_M = 2.0            # a vehicle this close to its route's end has arrived [m]
LOOK_AHEAD_M = 50.0       # how far a driver looks for obstacles [m]
BODY_MARGIN_M = 0.4       # a body axis this close to the route plus a body width is in the way [m] ...
RAY_M = 12.0              # ... or to the driver's own axis, this far past its front bumper [m]
MERGE_S = 1.5             # a driver changing lanes looks this far ahead in time at the target lane's traffic [s]
SAME_WAY_COS = math.cos(math.radians(45.0))
SAFE_DECEL = 4.0          # MOBIL's b_safe [m/s^2] (Kesting, Treiber and Helbing 2007)
MERGE_OFFSET_M = 1.0      # a route this far beside the driver's lane axis is changing lane [m]
BLOCKED_GAP_M = 3.0       # a standing driver with a cooperative body this close ahead is blocked by it [m] ...
INTENT_SPEED = 1.0        # ... and shown to the planner creeping on at this speed [m/s]
MEMORY_S = 3.0            # a driver keeps a vehicle it found in its way while the two would come within a body
                          # width of each other within this time at their present velocities [s]
EMERGENCY_MARGIN_M = 1.0  # a cooperative vehicle brakes hard for a human driver when closer than its braking
                          # distance (both braking as hard) plus this [m] ...
CONFLICT_MARGIN_M = 0.1   # ... or when, it on its plan and the driver as it drives now, their boxes come this close
                          # before it could stop, and braking now keeps them apart [m] (traffic/emergency.py)
CONFLICT_LONGEST_S = 2.0  # ... looking no further ahead than this [s]
NO_PATHS = np.zeros((1, 1, 4))   # conflict_brakes without predicted paths: the drivers on their present controls
TRIP_COLUMNS = ["trip", "vehicle", "kind", "t_planned", "t_enter", "t_exit", "length_m", "free_flow_s",
                "origin_x", "origin_y", "destination_x", "destination_y"]


class Background:
    """The background rows of a world's fleet: trips, their drivers, entering, leaving and predictions."""

    def __init__(self, scenario, network, fleet, rng: np.random.Generator):
        cfg = self.cfg = scenario.traffic
        self.network, self.fleet, self.rng = network, fleet, rng
        self.trips = background_trips(cfg, scenario.timing, network, rng)
        size = pool_size(cfg, self.trips, network, scenario.timing.duration_s, fleet.taxis, scenario.vehicle)
        self.rows = fleet.add_rows(size)
        self.free_rows = deque(self.rows.tolist())
        v = scenario.vehicle
        n = len(fleet)
        d = cfg.drivers
        self.drivers = Drivers(np.full(n, d.time_headway_s), np.full(n, d.min_gap_m), np.full(n, d.accel),
                               np.full(n, d.decel))
        front = 0.5 * (v.length + v.wheelbase)
        self.params = DriveParams(LOOK_AHEAD_M, front, v.length - front, v.width + BODY_MARGIN_M, RAY_M, MERGE_S,
                                  SAME_WAY_COS, SAFE_DECEL, MERGE_OFFSET_M, v.wheelbase,
                                  v.steer_max, v.accel_min, v.accel_max, d.lookahead_m, d.lookahead_s, d.delta,
                                  MEMORY_S)
        # what the fleet's emergency check looks at: bodies on the route now, no memory
        self.bodies_only = self.params._replace(merge_s=0.0, memory_s=0.0)
        self.conflict = ConflictParams(v.length, v.width, 0.5 * v.wheelbase, v.wheelbase, v.accel_min,
                                       scenario.timing.dt, CONFLICT_MARGIN_M, CONFLICT_LONGEST_S)
        self.seen = np.full(n, NO_LEADER, np.int64)   # each driver's leader at its last step (traffic/drive.py)
        self.pack = RoutePack(n, LOOK_AHEAD_M + 40.0)
        self.caps_pack = PerVehicle(n, 1)   # the speed caps of the pack's windows, row for row (predictions)
        self.step_m = scenario.route_step_m
        self.next_trip = 0
        self.waiting: list[int] = []        # trips whose time has come, in order
        self.trip_of = np.full(n, -1, np.int64)
        self.entered_at = np.full(len(self.trips), np.nan)
        self.free_flow_s = np.zeros(n)
        self.length_m = np.zeros(n)
        self.stop_s: np.ndarray | None = None   # (N,) junction stop lines [m] (sim/stop_lines.py), inf: none
        self.on_enter: list = []            # callbacks (rows, t) when rows enter (the plan stage resets them)
        self.counts = {"background_entered": 0, "background_arrived": 0, "background_not_inserted": 0,
                       "background_unroutable": 0, "emergency_brakes": 0}
        self.arrived_stats: list[tuple[int, float, float, float, float]] = []   # kind, travel, free flow, length,
                                                                                 # insertion delay
        self.table: TableStream | None = None
        self._prediction: tuple | None = None   # (rows, predicted xy (M, H+1, 2), trip ids, step of the plan)
        self.error_sum = None
        self.error_count = None
        self.horizon_errors: list[np.ndarray] = []
        self.braked = False    # a cooperative vehicle braked for a human driver this step (the plan stage reads it)

    def open(self, run_dir) -> None:
        self.table = TableStream(run_dir / "traffic.parquet", TRIP_COLUMNS, rows_per_part=20_000)

    def close(self) -> None:
        if self.table is not None:
            self.table.close()

    # --- drivers --------------------------------------------------------------------------------------------
    def humans(self) -> np.ndarray:
        fleet = self.fleet
        return np.flatnonzero(fleet.status == HUMAN)

    def _ahead(self, rows: np.ndarray, obstacles: np.ndarray | None = None, params: DriveParams | None = None,
               stop: np.ndarray | None = None):
        """look_ahead for rows (their routes packed first); obstacles default to every row on the map, params to the
        drivers', stop lines to the junctions'."""
        fleet = self.fleet
        for i in self.pack.update(fleet.routes, fleet.progress):   # (rows off the map have none)
            caps, lo, size = fleet.caps[i], self.pack.lo[i], self.pack.size[i]
            window = caps[lo:lo + size] if caps is not None and len(caps) >= lo + size else np.zeros(0)
            self.caps_pack.set(i, window.reshape(-1, 1))
        if stop is None:
            stop = self.stop_s if self.stop_s is not None else np.full(len(fleet), np.inf)
        return look_ahead(fleet.states, fleet.on_map() if obstacles is None else obstacles, rows, fleet.progress,
                          self.pack.lo, self.pack.first, self.pack.size, self.pack.rows, stop, self.drivers,
                          params or self.params, self.seen)

    def _desired_speeds(self, rows: np.ndarray) -> np.ndarray:
        fleet = self.fleet
        v0 = np.zeros(len(fleet))
        for i in rows.tolist():
            v0[i] = fleet.caps[i][min(int(fleet.progress[i]), len(fleet.caps[i]) - 1)]
        return v0

    def controls(self, controls: np.ndarray, dt: float, plan_ahead: np.ndarray) -> None:
        """Overwrite the human-driven rows of controls (N, 2) with their drivers', and brake the cooperative ones
        that would run into a driver (_emergency; plan_ahead (N, K, 4): the plan's states from this step on)."""
        rows = self.humans()
        if not len(rows):
            return
        ahead = self._ahead(rows)
        self.fleet.progress[rows] = ahead.progress
        self.seen[rows] = ahead.leader
        p = self.pack
        controls[rows] = drive_controls(self.fleet.states, rows, ahead, self._desired_speeds(rows), self.drivers,
                                        p.lo, p.first, p.size, p.rows, self.params)
        self._emergency(controls, dt, plan_ahead, (rows, ahead))

    def _emergency(self, controls: np.ndarray, dt: float, plan_ahead: np.ndarray, seen: tuple) -> None:
        """Between re-plans the fleet follows its plans blind; a plan made for a human driver who then does what it
        was not predicted to do would run into it (traffic/emergency.py). A cooperative vehicle moving towards a
        human driver's body on its route brakes at its hardest when the gap is shorter than both braking as hard
        need (emergency); one that, on its plan, meets a driver any other way before it could stop, where braking
        now keeps them apart, too (_conflicts). For this step; the next re-plan starts from there. seen: (the
        drivers' rows, what they see: look_ahead's Ahead) this step."""
        fleet = self.fleet
        humans = fleet.status == HUMAN
        moving = np.flatnonzero(fleet.on_map() & ~humans & (fleet.states[:, 3] > 0.5)
                                & np.fromiter((r is not None for r in fleet.routes), bool, len(fleet)))
        if not len(moving) or not humans.any():
            return
        human_rows = np.flatnonzero(humans)
        tree = cKDTree(fleet.states[human_rows, :2])
        # only those with a driver within the look-ahead's reach (look_ahead's own prefilter), searched at once
        reach = self.params.look_ahead_m + self.params.front_m + 8.0
        near = tree.query(fleet.states[moving, :2], distance_upper_bound=reach)[0]
        moving = moving[np.isfinite(near)]
        if not len(moving):
            return
        ahead = self._ahead(moving, humans, self.bodies_only, np.full(len(fleet), np.inf))
        brake = emergency(fleet.states, moving, ahead, self.params.accel_min, dt, EMERGENCY_MARGIN_M)
        # the rear-end check only for a driver ahead going the same way: other meetings are conflict_brakes'
        leader = np.maximum(ahead.leader, 0)
        brake &= np.cos(fleet.states[moving, 2] - fleet.states[leader, 2]) > SAME_WAY_COS
        others = np.flatnonzero(~brake)
        brake[others[self._conflicts(moving[others], human_rows, tree, controls, plan_ahead, seen)]] = True
        if brake.any():
            controls[moving[brake], 1] = self.params.accel_min
            self.counts["emergency_brakes"] += int(brake.sum())
            self.braked = True   # the plan stage re-plans at the next step: the others planned with its old plan

    def _conflicts(self, rows: np.ndarray, human_rows: np.ndarray, tree, controls: np.ndarray,
                   plan_ahead: np.ndarray, seen: tuple) -> np.ndarray:
        """Indices into `rows` (cooperative, moving) of those that conflict_brakes brakes for a human driver: for
        the driver on its present controls, and then, for the pairs that conflict so, for the driver as predicted
        now (predict, from what it sees this step): both must conflict. Constant steering curls a driver leaving a
        turn into the next lane, and the prediction made now is what the driver will do unless what it sees
        changes; it costs a rollout per driver, so only for the pairs the cheap extrapolation flags."""
        if not len(rows):
            return np.zeros(0, np.int64)
        p, speeds = self.conflict, np.maximum(self.fleet.states[:, 3], 0.0)
        radius = (speeds[rows].max() + speeds[human_rows].max()) * p.longest_s + math.hypot(p.length, p.width) \
            + 2.0 * p.offset + p.margin
        near = tree.query_ball_point(self.fleet.states[rows, :2], radius)
        counts = np.fromiter(map(len, near), np.int64, len(near))
        if not counts.sum():
            return np.zeros(0, np.int64)
        # [index into rows, cooperative row, driver row] per pair near enough
        index = np.repeat(np.arange(len(rows)), counts)
        pairs = np.column_stack([index, rows[index], human_rows[np.concatenate(near).astype(np.int64)]])
        none = np.full(len(self.fleet), -1, np.int64)
        flagged = pairs[conflict_brakes(self.fleet.states, controls, plan_ahead, pairs[:, 1:], NO_PATHS, none, p)]
        if not len(flagged):
            return np.zeros(0, np.int64)
        drivers = np.unique(flagged[:, 2])
        paths = self._fresh_paths(drivers, *seen, int(math.ceil(p.longest_s / p.dt - 1e-9)), p.dt)
        path_row = none.copy()
        path_row[drivers] = np.arange(len(drivers))
        brake = conflict_brakes(self.fleet.states, controls, plan_ahead, flagged[:, 1:], paths, path_row, p)
        return np.unique(flagged[brake, 0])

    def _fresh_paths(self, drivers: np.ndarray, rows: np.ndarray, ahead, horizon: int, dt: float) -> np.ndarray:
        """(M, horizon + 1, 4): drivers (M,) predicted now by IDM along their routes (predict) from what they see
        this step (ahead, for the drivers `rows`)."""
        index = np.searchsorted(rows, drivers)
        pk, c = self.pack, self.caps_pack
        paths, _ = predict(self.fleet.states, drivers, _take(ahead, index), self._desired_speeds(drivers),
                           self.drivers, pk.first, pk.size, pk.rows, horizon, dt, False, self.params, c.rows[:, 0],
                           np.where(c.size > 0, c.first, -1))
        return paths

    def predict(self, horizon: int, dt: float, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rows (M,), states (M, H+1, 4), controls (M, H, 2)): the human-driven rows' predicted motion, kept to
        measure the prediction error as the steps go by."""
        rows = self.humans()
        if not len(rows):
            self._prediction = None
            return rows, np.zeros((0, horizon + 1, 4)), np.zeros((0, horizon, 2))
        ahead = self._ahead(rows)
        self.fleet.progress[rows] = ahead.progress
        p, c = self.pack, self.caps_pack
        caps = (c.rows[:, 0], np.where(c.size > 0, c.first, -1))
        states, controls = predict(self.fleet.states, rows, ahead, self._desired_speeds(rows), self.drivers,
                                   p.first, p.size, p.rows, horizon, dt, self.cfg.prediction == "constant_speed",
                                   self.params, *caps)
        if self.error_sum is None:
            self.error_sum, self.error_count = np.zeros(horizon + 1), np.zeros(horizon + 1)
        self._prediction = (rows, states[:, :, :2].copy(), self.trip_of[rows].copy(), k)
        blocked = self._blocked(rows, ahead)
        if blocked.any():   # what the planner sees of them: where they would go (see _blocked)
            intent = self.fleet.states.copy()
            intent[rows[blocked], 3] = INTENT_SPEED
            moving, moving_controls = predict(intent, rows[blocked], _take(ahead, blocked),
                                              self._desired_speeds(rows), self.drivers, p.first, p.size, p.rows,
                                              horizon, dt, True, self.params, *caps)
            states[blocked], controls[blocked] = moving, moving_controls
        return rows, states, controls

    def reaches(self, rows: np.ndarray) -> np.ndarray:
        """(M, 2) [t_r s, d_r m/s^2]: how late and how gently the drivers of `rows` may brake, as the cooperative
        planner's braking envelope allows for them (planning/admm/collision.py)."""
        return np.column_stack([np.full(len(rows), self.cfg.drivers.reaction_s), self.drivers.decel[rows]])

    def _blocked(self, rows: np.ndarray, ahead) -> np.ndarray:
        """(M,) bool: drivers standing with a cooperative vehicle's body less than BLOCKED_GAP_M ahead on their
        route. The planner is given their intent, creeping on along the route at INTENT_SPEED, rather than their
        standing: a taxi whose nose stood in a driver's lane in a junction, held by the driver's standing ellipse,
        and the driver, held by the taxi's body, waited for each other for good (city-200-mixed, seed 0, from
        600 s, with 130 vehicles queued behind them); seen as a driver that wants to go, the taxi's lock
        mechanisms (creep, back-off) make room."""
        fleet = self.fleet
        leader = ahead.leader
        return ((fleet.states[rows, 3] < STANDING_SPEED) & (ahead.gap < BLOCKED_GAP_M) & (leader >= 0)
                & (fleet.status[np.maximum(leader, 0)] != HUMAN))

    def measure(self, k: int) -> None:
        """After the step to k: the distance of each predicted row from where it was predicted to be now."""
        if self._prediction is None:
            return
        rows, xy, trips, k0 = self._prediction
        j = k - k0
        if j >= xy.shape[1]:
            return
        same = self.trip_of[rows] == trips   # still on the trip it was predicted for
        if not same.any():
            return
        error = np.hypot(*(self.fleet.states[rows[same], :2] - xy[same, j]).T)
        self.error_sum[j] += error.sum()
        self.error_count[j] += len(error)
        if j == xy.shape[1] - 1:
            self.horizon_errors.append(error)

    # --- entering and leaving -------------------------------------------------------------------------------
    def update(self, t: float) -> tuple[list[int], list[int]]:
        """Vehicles that arrived leave; trips whose time has come enter where there is room. Returns (rows that
        left, rows that entered)."""
        left = self._leave(t)
        trips = self.trips
        while self.next_trip < len(trips) and trips.t[self.next_trip] <= t:
            self.waiting.append(self.next_trip)
            self.next_trip += 1
        entered = self._enter(t) if self.waiting else []
        return left, entered

    def _leave(self, t: float) -> list[int]:
        fleet = self.fleet
        rows = np.flatnonzero(fleet.background())
        left = []
        for i in rows.tolist():
            route = fleet.routes[i]
            idx = route.locate(fleet.states[i, :2], int(fleet.progress[i]))
            fleet.progress[i] = idx
            if route.s[-1] - route.s[idx] <= ARRIVE_M:
                self._log_trip(i, t)
                self._off_map(i)
                left.append(i)
        return left

    def _off_map(self, i: int) -> None:
        fleet = self.fleet
        fleet.states[i] = (OFF_MAP_XY[0] - OFF_MAP_SPACING_M * i, OFF_MAP_XY[1], 0.0, 0.0)
        fleet.status[i], fleet.start_at[i] = OFF_MAP, np.inf
        fleet.set_route(i, None)
        self.trip_of[i] = -1
        self.seen[i] = NO_LEADER
        self.free_rows.append(i)

    def _enter(self, t: float) -> list[int]:
        fleet, trips, net = self.fleet, self.trips, self.network
        on = np.flatnonzero(fleet.on_map())
        xy, speed = fleet.states[on, :2], np.maximum(fleet.states[on, 3], 0.0)
        heading = fleet.states[on, 2]
        tree = cKDTree(xy) if len(on) else None
        room = self.cfg.insertion.room_m
        reach = room + float(speed.max(initial=0.0)) ** 2 / (2.0 * fleet.vehicle.decel_comfort)
        entered, kept, placed = [], [], []
        for trip in self.waiting:
            if t - trips.t[trip] > self.cfg.insertion.max_wait_s:
                self.counts["background_not_inserted"] += 1
                continue
            if not self.free_rows:
                kept.append(trip)
                continue
            origin = net.node_xy[trips.origin[trip]]
            if not self._has_room(origin, tree, xy, speed, heading, reach, placed):
                kept.append(trip)
                continue
            nodes = net.shortest_path(int(trips.origin[trip]), int(trips.destination[trip]))
            if nodes is None or len(nodes) < 2:
                self.counts["background_unroutable"] += 1
                continue
            route = make_route(net.node_xy[nodes], step_m=self.step_m, nodes=nodes)
            i = self.free_rows.popleft()
            self._start(i, trip, route, t)
            placed.append(origin)
            entered.append(i)
        self.waiting = kept
        if entered:
            for callback in self.on_enter:
                callback(np.asarray(entered), t)
        return entered

    def _has_room(self, origin, tree, xy, speed, heading, reach, placed) -> bool:
        """No vehicle within room_m of origin, none approaching it from within its stopping distance, and no
        vehicle entering this step there."""
        room = self.cfg.insertion.room_m
        if any(math.dist(origin, p) < room for p in placed):
            return False
        if tree is None:
            return True
        for j in tree.query_ball_point(origin, reach):
            d = origin - xy[j]
            dist = float(np.hypot(*d))
            if dist < room:
                return False
            towards = d[0] * math.cos(heading[j]) + d[1] * math.sin(heading[j]) > 0.0
            if towards and dist < room + speed[j] ** 2 / (2.0 * self.fleet.vehicle.decel_comfort):
                return False
        return True

    def _start(self, i: int, trip: int, route, t: float) -> None:
        fleet, trips, d = self.fleet, self.trips, self.cfg.drivers
        status = CAV if trips.cooperative[trip] else HUMAN
        spread = self.rng.lognormal(0.0, d.variation, 4) if d.variation > 0 else np.ones(4)
        self.drivers.time_headway_s[i] = d.time_headway_s * spread[1]
        self.drivers.accel[i] = d.accel * spread[2]
        self.drivers.decel[i] = d.decel * spread[3]
        fleet.speeds[i] = fleet.vehicle.v_ref * d.speed_factor * spread[0]
        fleet.status[i], fleet.start_at[i] = status, t
        fleet.states[i] = (route.xy[0, 0], route.xy[0, 1], route.heading[0], 0.0)
        fleet.set_route(i, route, through=True)
        caps = fleet.caps[i]
        self.free_flow_s[i] = float(np.sum(np.diff(route.s) / np.maximum(0.5 * (caps[1:] + caps[:-1]), 0.1)))
        self.length_m[i] = float(route.s[-1])
        self.trip_of[i] = trip
        self.entered_at[trip] = t
        self.counts["background_entered"] += 1

    def _log_trip(self, i: int, t: float) -> None:
        trip = int(self.trip_of[i])
        trips, net = self.trips, self.network
        o, d = net.node_xy[trips.origin[trip]], net.node_xy[trips.destination[trip]]
        kind = int(self.fleet.status[i])
        self.counts["background_arrived"] += 1
        travel = t - self.entered_at[trip]
        self.arrived_stats.append((kind, travel, self.free_flow_s[i], self.length_m[i],
                                   self.entered_at[trip] - trips.t[trip]))
        if self.table is not None:
            self.table.append(trip=trip, vehicle=i, kind=STATUS_NAMES[kind], t_planned=float(trips.t[trip]),
                              t_enter=float(self.entered_at[trip]), t_exit=t, length_m=self.length_m[i],
                              free_flow_s=self.free_flow_s[i], origin_x=float(o[0]), origin_y=float(o[1]),
                              destination_x=float(d[0]), destination_y=float(d[1]))

    # --- metrics --------------------------------------------------------------------------------------------
    def metrics(self, t: float) -> dict:
        fleet = self.fleet
        out = dict(self.counts)
        out["background_on_map_at_end"] = int(fleet.background().sum())
        out["background_waiting_at_end"] = len(self.waiting)
        out["background_trips_planned"] = int(np.sum(self.trips.t <= t))
        stats = np.array(self.arrived_stats, float).reshape(-1, 5)
        for name, mask in (("", np.ones(len(stats), bool)), ("human_", stats[:, 0] == HUMAN),
                           ("cav_", stats[:, 0] == CAV)):
            rows = stats[mask]
            travel, free, length, delay = rows[:, 1], rows[:, 2], rows[:, 3], rows[:, 4]
            has = len(rows) > 0
            out[f"background_{name}travel_time_s_mean"] = float(travel.mean()) if has else None
            out[f"background_{name}delay_s_mean"] = float((travel - free).mean()) if has else None
            out[f"background_{name}speed_mean"] = float(length.sum() / travel.sum()) if has and travel.sum() > 0 \
                else None
        out["background_insertion_delay_s_mean"] = float(stats[:, 4].mean()) if len(stats) else None
        out["background_throughput_per_h"] = len(stats) / t * 3600.0 if t > 0 else 0.0
        if self.error_count is not None and self.error_count[1:].sum() > 0:
            out["prediction_error_m_mean"] = float(self.error_sum[1:].sum() / self.error_count[1:].sum())
            at_end = np.concatenate(self.horizon_errors) if self.horizon_errors else np.zeros(0)
            out["prediction_error_horizon_m_mean"] = float(at_end.mean()) if at_end.size else None
            out["prediction_error_horizon_m_p95"] = float(np.quantile(at_end, 0.95)) if at_end.size else None
        else:
            out.update(prediction_error_m_mean=None, prediction_error_horizon_m_mean=None,
                       prediction_error_horizon_m_p95=None)
        return out


def _take(ahead, mask: np.ndarray):
    """The rows of mask of a traffic.drive.Ahead."""
    return type(ahead)(*(field[mask] for field in ahead))


class DriveStage:
    """Stage, every step (after control): the human-driven rows' controls are their drivers' (world.controls)."""

    name, clock, every, after_step = "drive", "simulation", 1, False

    def __init__(self, world):
        self.world = world

    def __call__(self, t: float) -> None:
        self.world.background.controls(self.world.controls, self.world.dt, self.world.plan_ahead)

    def metrics(self) -> dict:
        return {}


class TrafficStage:
    """Stage, every step at t + dT: prediction errors, then arrivals leave and waiting trips enter."""

    name, clock, every, after_step = "traffic", "simulation", 1, True

    def __init__(self, world, journal, run_dir):
        self.world, self.journal = world, journal
        world.background.open(run_dir)

    def __call__(self, t: float) -> None:
        bg = self.world.background
        bg.measure(self.world.k + 1)
        bg.update(t)

    def metrics(self) -> dict:
        return self.world.background.metrics(self.world.t)

    def close(self) -> None:
        self.world.background.close()
