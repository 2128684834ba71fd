"""Junction admission: signal-free junctions are entered by one conflicting passage at a time, and never blocked.

Why. Without a rule, every vehicle drives into a signal-free junction and the cooperative planner negotiates the
crossings. At a few dozen vehicles that is the paper's point; at a thousand it is measured to gridlock
(city-1000: after ten minutes 157 of 461 busy vehicles stand in knots of 4-12 vehicles of every heading inside
junction boxes; evasive plans at speed spin vehicles off the road, and the planner's cost grows with the knots).
Real traffic has two rules for that, and this stage applies them at every re-plan (`junctions.control:
admission`):

- Conflicting passages go one after another. Two passages through one junction conflict when their paths
  (rear-axle polylines from the entry to a vehicle length past the exit) come within `clearance_m`, unless they
  start on the same entry lane (a platoon: the planner keeps the following gap). For a vehicle already in the
  junction (or admitted and on its way) only the rest of its path counts, and only in time: the next one may go
  when, at full acceleration, it would reach the crossing `headway_s` after the other's tail has cleared
  it at its present speed. A standing admitted vehicle blocks wherever its path meets the asker's.
- First come first served, without starvation: a vehicle refused for longer than `reserve_after_s` holds back
  every later conflicting one until it has gone.
- Don't block the box: a passage is admitted only where its exit lane has room, `exit_space_m` clear of standing
  vehicles for itself and for each admitted vehicle still inside bound for the same exit. A vehicle waiting for
  exit space holds back nobody.
- Take another exit rather than wait for ever: a vehicle kept out of a full exit for `detour_after_s` is sent
  through another exit of the junction, from the lane it waits on, whose lane has room, and on from there on a
  new shortest route to its stop (`junction_detours` in summary.json). Drivers do; and where nobody does,
  spillback closes rings of full exits round blocks of junctions (city-1000 under keep_clear at 1,500 s: 29 of
  37 vehicles held at an empty junction faced a full exit, with 302 vehicles queued behind them).
- An admission is for driving through: an admitted vehicle that comes to a stand before the entry (in a queue,
  behind a stop) asks again, keeping its place in the order.

`junctions.control: keep_clear` keeps only the box rule and leaves crossing to the planner, as free junctions do:
a vehicle waits at its line only while its exit lane has no room, or while a vehicle stands inside on a path that
conflicts with its own (a knot forming there), and nobody reserves. Under free junctions a knot of two grows into
one of a dozen as the traffic behind drives into it; here it stays two. With `head_on_apart` it also waits while a
vehicle inside, moving or not, meets its path head on: where the two paths come closest, their headings differ by
more than HEAD_ON_DEG (a straight and the opposing left turn, which crosses the oncoming lane at a shallow angle). A
crossing at right angles the planner solves by letting one car brake; where two cars approach each other, braking
both leaves them nose to nose in the box, each body in the other's way, and forward-only cars stay locked. Over the
city-1000 hour (2,000 trips/h) it delivered 1,580 trips against 1,288 (README). With `merge_in_turn` it also waits
while a vehicle inside is bound for the same exit lane and would not have cleared the merge `headway_s` before it
gets there (admission's time test): two cars racing for one exit at 10 m/s were resolved side by side by the
planner, one pushed into the oncoming lane at the exit's mouth, nose to nose with the queue there. An earlier rule
that held every conflicting passage from the opposite arm, merges included, was measured worse. `signals`
(sim/signals.py) puts two-phase actuated signals in front of admission.

A vehicle that is not admitted gets a stop line `stop_gap_m` before the junction: its reference speed follows
the braking envelope sqrt(2 a_dec (s_stop - s)) (sim/reference.py), so the planner only ever negotiates the
admitted ones. Vehicles ask as soon as the junction is within their braking distance plus one re-plan period,
so a refusal can always be met at the comfortable deceleration. A vehicle is inside by right only when it was admitted,
is leaving, or stands in the box bodily (rear axle inside the junction nodes' hull). One whose front merely
crossed the entry line (it overshot its stop line, or was re-routed at the line and its new route starts in the
box) still asks, and refused, stops where it is: counted inside, such vehicles put 30-41 conflicting pairs among
about 75 admitted vehicles at ten minutes of city-1000, their knots holding 260 vehicles.

Junctions are the clusters of a network's junction nodes (node_in_junction) within `LINK_M` of each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Delaunay, QhullError, cKDTree

from codrive_cli.core.states import HUMAN
from codrive_cli.planning.options import collision_options
from codrive_cli.sim.junction_kernel import (ApproachParams, NextPassages, close_span, closest_pair, next_passages,
                                             occupied_near, passage_indices)
from codrive_cli.sim.route_pack import PerVehicle, RoutePack
from codrive_cli.sim.signals import SignalTimer, junction_axes

LINK_M = 4.0            # junction nodes this close belong to one junction [m]
SAME_ENTRY_M = 1.0      # passages whose first points are this close start on the same entry lane [m]
STANDING_SPEED = 1.0    # a vehicle slower than this stands: in the way inside a junction [m/s]
HEAD_ON_DEG = 135.0     # passages whose headings at their closest approach differ this much meet head on
PARALLEL_DEG = 20.0     # ... and those within this run side by side
SIDE_MARGIN_M = 0.3     # side by side, a human driver's passage and another conflict within the collision ellipse's
                        # half width and this [m]
LANE_HALF_WIDTH_M = 1.6  # a vehicle's rear axle this close to the exit lane's centre line is on it [m]
MAX_CONNECTOR_NODES = 500  # a junction connector longer than this many nodes is not followed (a malformed map)
FORESEE_S = 8.0         # a human driver looks out for vehicles this far from the junction in time [s]
BOX_MARGIN_M = 1e-6     # a point this far outside a box's bounding box is outside it


def junction_labels(node_xy: np.ndarray, in_junction: np.ndarray) -> np.ndarray:
    """(P,) int64 junction id per network node, -1 outside junctions. node_xy: (P, 2) [m]; in_junction: (P,)."""
    labels = np.full(len(node_xy), -1, dtype=np.int64)
    inside = np.flatnonzero(in_junction)
    if len(inside) == 0:
        return labels
    pairs = cKDTree(node_xy[inside]).query_pairs(LINK_M, output_type="ndarray").reshape(-1, 2)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(inside), len(inside)))
    labels[inside] = connected_components(graph, directed=False)[1]
    return labels


class HullBox(NamedTuple):
    """A junction's box: the convex hull of its nodes as half-planes, normals . xy <= offsets inside."""

    lo: np.ndarray       # (2,) bounding box [m]
    hi: np.ndarray       # (2,)
    normals: np.ndarray  # (F, 2) outward unit normals of the hull's edges
    offsets: np.ndarray  # (F,) [m]


HULL_TOLERANCE_M = 1e-9   # a point this close outside a hull edge is on it (inside, as find_simplex's own eps)


def junction_boxes(labels: np.ndarray, node_xy: np.ndarray) -> list[HullBox | None]:
    """Per junction id, the convex hull of its nodes from their Delaunay triangulation (None where the nodes are
    collinear). A city junction has a few hundred nodes: find_simplex on their triangulation cost about 1 ms a
    point, the hull's few dozen edges a few microseconds."""
    boxes = []
    for label in range(int(labels.max(initial=-1)) + 1):
        try:
            tri = Delaunay(node_xy[labels == label])
        except (QhullError, ValueError):   # fewer than 3 nodes, or all on one line
            boxes.append(None)
            continue
        a, b = tri.points[tri.convex_hull[:, 0]], tri.points[tri.convex_hull[:, 1]]
        normals = np.stack([b[:, 1] - a[:, 1], a[:, 0] - b[:, 0]], axis=1)
        normals /= np.linalg.norm(normals, axis=1)[:, None]
        offsets = (normals * a).sum(axis=1)
        outward = (normals * tri.points.mean(axis=0)).sum(axis=1) <= offsets   # the centroid lies inside
        normals[~outward], offsets[~outward] = -normals[~outward], -offsets[~outward]
        boxes.append(HullBox(tri.min_bound, tri.max_bound, normals, offsets))
    return boxes


def inside_box(box: HullBox, xy: np.ndarray) -> bool:
    """Whether the point xy (2,) [m] lies in the box (its hull, within HULL_TOLERANCE_M)."""
    if (xy < box.lo - BOX_MARGIN_M).any() or (xy > box.hi + BOX_MARGIN_M).any():
        return False     # outside its bounding box: no need to test the edges
    return bool((box.normals @ xy <= box.offsets + HULL_TOLERANCE_M).all())


@dataclass(frozen=True)
class Passage:
    """One pass of a route through a junction: route indices of the entry, the exit and a vehicle length on."""

    junction: int
    i_in: int
    i_out: int
    i_tail: int


def route_passages(route, labels: np.ndarray, node_xy: np.ndarray, tail_m: float) -> tuple[Passage, ...]:
    """The junction passages of `route` (routing.Route with its graph nodes), in route order: one per run of its
    nodes in one junction (junction_kernel.passage_indices)."""
    if len(route.nodes) == 0 or len(route.xy) < 2:
        return ()
    rows = passage_indices(np.ascontiguousarray(route.xy, np.float64), np.ascontiguousarray(route.s, np.float64),
                           np.asarray(route.nodes, np.int64), np.asarray(labels, np.int64), _points(node_xy),
                           float(tail_m))
    return tuple(Passage(*row) for row in rows.tolist())


def passages_conflict(path_a: np.ndarray, path_b: np.ndarray, clearance_m: float) -> bool:
    """Whether two passage polylines (K, 2), (L, 2) [m] come within clearance_m, other than as a platoon."""
    return not same_entry(path_a[0], path_b[0]) and conflict_span(path_a, path_b, clearance_m) is not None


def same_entry(entry_a, entry_b) -> bool:
    """Whether two passages start on the same entry lane (their entry points (2,) [m] within SAME_ENTRY_M)."""
    return math.dist(entry_a, entry_b) < SAME_ENTRY_M


def conflict_span(path_a: np.ndarray, path_b: np.ndarray, clearance_m: float) -> tuple[int, int] | None:
    """Where polylines (K, 2), (L, 2) [m] come within clearance_m: (the first such index on path_a, the last on
    path_b), or None when they stay apart."""
    first, last = close_span(_points(path_a), _points(path_b), clearance_m * clearance_m)
    return None if first < 0 else (first, last)


def head_on(a: "_Claim", b: "_Claim") -> bool:
    """Whether two passages meet head on: at their paths' closest approach the headings are more than HEAD_ON_DEG
    apart (two opposing left turns), rather than crossing or merging."""
    i, j = closest_pair(_points(a.path), _points(b.path))
    turn = a.route.heading[a.lo + i] - b.route.heading[b.lo + j]
    return abs((turn + math.pi) % (2.0 * math.pi) - math.pi) > math.radians(HEAD_ON_DEG)


@dataclass
class _Claim:
    """A vehicle at (or in) a junction this cycle."""

    vid: int
    route: object
    passage: Passage
    path: np.ndarray       # (K, 2) the passage polyline still ahead of the rear bumper [m]
    gap_m: float           # distance from the front bumper to the entry [m] (<= 0: inside)
    s_now: float           # the rear axle's arc length along the route [m]
    lo: int                # route index of path[0]
    v: float               # speed [m/s]

    @property
    def entry(self) -> np.ndarray:
        return self.route.xy[self.passage.i_in]


class JunctionControl:
    """Admission at every junction of the world's network (module docstring); `stop_lines` once per re-plan.

    routes: the fleet's routes packed for kernels (route_pack.RoutePack), shared with leader following; its own
    if None."""

    def __init__(self, world, router=None, routes: RoutePack | None = None):
        sc = world.scenario
        self.world, self.cfg, self.router = world, sc.junctions, router
        net = world.network
        self.labels = junction_labels(net.node_xy, net.node_in_junction)
        self.node_xy = net.node_xy
        self.boxes = junction_boxes(self.labels, net.node_xy)
        v = sc.vehicle
        self.front_m = 0.5 * (v.length + v.wheelbase)     # rear axle to front bumper [m]
        self.rear_m = v.length - self.front_m              # rear axle to rear bumper [m]
        self.tail_m = v.length
        self.decel = v.decel_comfort
        self.accel = v.accel_max
        self.replan_s = sc.timing.replan_s
        self._passages: dict[int, tuple[object, tuple[Passage, ...]]] = {}   # vid -> (route, its passages)
        n = len(world.fleet)
        self.routes = routes if routes is not None else RoutePack(n)
        self._passage_rows = PerVehicle(n, 2)   # [s_in, s_tail] [m] of each vehicle's passages, for the kernel
        self._passages_of: list = [None] * n    # the routes whose passages those are
        self._approach = ApproachParams(self.front_m, float(self.decel), float(self.replan_s),
                                        float(self.cfg.approach_margin_m))
        self._admitted: dict[int, tuple[object, Passage]] = {}
        self._asked_at: dict[tuple[int, int, int], float] = {}                # (vid, route id, i_in) -> t
        self.holds = 0          # vehicle-cycles held at a stop line
        self.detours = 0        # vehicles sent through another exit (detour_after_s)
        self._exit_wait: dict[tuple[int, int, int], float] = {}   # waiting for exit space since [s]
        self.critical_gap_s = sc.traffic.drivers.critical_gap_s if sc.traffic is not None else 0.0
        self.human_accel = sc.traffic.drivers.accel if sc.traffic is not None else v.accel_max
        # a human driver's passage and another conflict wherever they come within the planner's collision
        # ellipse (its long semi-axis, margin included): only the other can adapt, and a cooperative vehicle that
        # must keep that ellipse clear of a driver passing close at a corner swerved off its route into its path
        collision = collision_options(sc.planner)
        self.human_clearance_m = max(self.cfg.clearance_m,
                                     (1.0 + collision.safety_margin) * collision.ellipse_semi_axes[0])
        # ... and, running side by side, within its half width (and a margin): straight on in adjacent lanes is no
        # conflict, turns that pass each other within it are
        self.human_side_m = max(self.cfg.clearance_m,
                                (1.0 + collision.safety_margin) * collision.ellipse_semi_axes[1] + SIDE_MARGIN_M)
        self.signals = (SignalTimer(junction_axes(self.labels, net.graph, net.node_heading), self.cfg.min_green_s,
                                    self.cfg.max_green_s) if self.cfg.control == "signals" else None)

    @property
    def signal_switches(self) -> int:
        """Phase changes of all signals so far (0 without signals)."""
        return self.signals.switches if self.signals is not None else 0

    def passages(self, vid: int, route) -> tuple[Passage, ...]:
        cached = self._passages.get(vid)
        if cached is None or cached[0] is not route:
            cached = (route, route_passages(route, self.labels, self.node_xy, self.tail_m))
            self._passages[vid] = cached
        return cached[1]

    def stop_lines(self, t: float) -> np.ndarray:
        """(N,) arc length [m] along each vehicle's route where it must come to rest (inf: nowhere)."""
        fleet = self.world.fleet
        n = len(fleet)
        stop = np.full(n, np.inf)
        self._asking_keys: set = set()
        exit_waits: dict = {}
        standing = np.abs(fleet.states[:, 3]) < STANDING_SPEED
        in_exit = np.abs(fleet.states[:, 3]) < self.cfg.exit_speed   # occupies exit space
        inside: dict[int, list[_Claim]] = {}
        asking: dict[int, list[_Claim]] = {}
        found = self._next_passages()
        near = (found.passage >= 0) & (~(found.gap > found.reach) | (found.gap <= 0.0))   # the others: no claim
        for vid in near.nonzero()[0].tolist():
            claim = self._claim(vid, t, found)
            if claim is None:
                continue
            admitted = self._admitted.get(vid)
            keeps = (admitted is not None and admitted[0] is claim.route and admitted[1] == claim.passage
                     and not standing[vid])
            if claim.gap_m <= 0.0 or keeps:
                inside.setdefault(claim.passage.junction, []).append(claim)
            else:
                asking.setdefault(claim.passage.junction, []).append(claim)
        self._admitted = {c.vid: (c.route, c.passage) for claims in inside.values() for c in claims}
        states = np.ascontiguousarray(fleet.states, np.float64)
        status = getattr(fleet, "status", None)   # (a fleet without one: no background traffic)
        if status is None:
            status = np.zeros(len(fleet.states), np.int64)
        coming = self._coming(found, near, {j for j, claims in asking.items()
                                            if any(status[c.vid] == HUMAN for c in claims)})
        for junction, claims in asking.items():
            # the fleet's vehicles first: a human driver accepts a gap among what they were admitted to
            claims.sort(key=lambda c: (bool(status[c.vid] == HUMAN), self._asked_at[self._key(c)], c.gap_m, c.vid))
            admitted = inside.setdefault(junction, [])
            reserved: list[_Claim] = []    # refused long enough to hold back later conflicting vehicles
            red = self._red(junction, claims, t) if self.signals is not None else set()
            held = 0
            for claim in claims:
                if claim.vid in red:      # waits for its green: holds back nobody
                    held += 1
                    stop[claim.vid] = self._stop_line(claim)
                    continue
                human = bool(status[claim.vid] == HUMAN)
                # nobody negotiates with a human driver: the fleet's vehicles too wait for those admitted
                drivers_in = any(self._crosses_in_time(claim, other, clearance_m=self.human_clearance_m)
                                 for other in admitted if status[other.vid] == HUMAN) if not human else False
                if not human and self.cfg.control == "none" and not drivers_in:
                    admitted.append(claim)
                    self._admitted[claim.vid] = (claim.route, claim.passage)
                    continue
                clear = not drivers_in and self._way_clear(claim, admitted, reserved, human) and not (
                    human and any(self._arrives_first(claim, other) for other in coming.get(junction, ())))
                if clear and self._exit_clear(claim, admitted, states, in_exit):
                    admitted.append(claim)
                    self._admitted[claim.vid] = (claim.route, claim.passage)
                    continue
                held += 1
                stop[claim.vid] = self._stop_line(claim)
                if clear:        # waits for exit space only: it holds back nobody, and may take another exit
                    key = self._key(claim)
                    exit_waits[key] = self._exit_wait.get(key, t)
                    if self._may_detour(exit_waits[key], t) and self._detour(claim, t, states, in_exit):
                        del exit_waits[key]
                    continue
                waited_s = t - self._asked_at[self._key(claim)]
                if self.cfg.control != "keep_clear" and not human and waited_s >= self.cfg.reserve_after_s:
                    reserved.append(claim)
            self.holds += held
        self._asked_at = {key: self._asked_at[key] for key in self._asking_keys}   # forget who no longer asks
        self._exit_wait = exit_waits
        return stop

    def _red(self, junction: int, claims: list[_Claim], t: float) -> set[int]:
        """Vehicles of `claims` asking on the red phase of `junction`, after actuating its signal."""
        phase = {c.vid: self.signals.phase(junction, c.route.heading[c.passage.i_in]) for c in claims}
        green = self.signals.update(junction, set(phase.values()), t)
        return {vid for vid, p in phase.items() if p != green}

    def _stop_line(self, claim: _Claim) -> float:
        return claim.route.s[claim.passage.i_in] - self.front_m - self.cfg.stop_gap_m

    # --- per vehicle ---------------------------------------------------------------------------------------
    def _next_passages(self) -> NextPassages:
        """Each vehicle's next passage (junction_kernel.next_passages), the routes and their passages packed first
        where they changed."""
        fleet = self.world.fleet
        progress = np.asarray(fleet.progress, np.int64)
        self.routes.update(fleet.routes, progress)
        changed = [vid for vid, (route, packed) in enumerate(zip(fleet.routes, self._passages_of))
                   if route is not packed]
        for vid in changed:
            route = self._passages_of[vid] = fleet.routes[vid]
            passages = () if route is None else self.passages(vid, route)
            self._passage_rows.set(vid, np.array([(route.s[p.i_in], route.s[p.i_tail]) for p in passages],
                                                 np.float64).reshape(-1, 2))
        routes, rows = self.routes, self._passage_rows
        return next_passages(np.ascontiguousarray(fleet.states, np.float64), progress, routes.lo, routes.first,
                             routes.size, routes.rows, rows.first, rows.size, rows.rows, self._approach)

    def _claim(self, vid: int, t: float, found: NextPassages) -> _Claim | None:
        """The vehicle's next passage (found: this cycle's next_passages) if it is inside it or close enough to ask
        for it, else None."""
        fleet = self.world.fleet
        route = fleet.routes[vid]
        p = self.passages(vid, route)[found.passage[vid]]
        state = fleet.states[vid]
        s_now = found.s_now[vid]
        gap = found.gap[vid]
        if gap <= 0.0 and not self._inside(vid, p, route, s_now, state):
            gap = 1e-3           # across the line unadmitted: it asks (and, refused, stops where it is)
        if gap > found.reach[vid]:
            return None
        lo = max(p.i_in, int(route.s.searchsorted(s_now - self.rear_m)))
        claim = _Claim(vid, route, p, route.xy[lo:p.i_tail + 1], gap, float(s_now), lo, float(state[3]))
        if gap > 0.0:
            key = self._key(claim)
            self._asked_at.setdefault(key, t)
            self._asking_keys.add(key)
        return claim

    def _way_clear(self, claim: _Claim, admitted: list[_Claim], reserved: list[_Claim], human: bool = False) -> bool:
        """Whether nothing inside keeps the claim out: under keep_clear only a standing vehicle on a conflicting
        path; under admission any conflicting one in time, and any conflicting reservation. A human driver
        (background traffic) accepts a gap, whatever the rule: no conflicting vehicle inside or admitted that it
        would reach before that one has cleared the conflict plus traffic.drivers.critical_gap_s."""
        if human:
            return not any(self._crosses_in_time(claim, other, self.critical_gap_s, self.human_clearance_m)
                           for other in admitted)
        if self.cfg.control == "keep_clear":
            return not any(self._keeps_out(claim, other) for other in admitted)
        return not (any(self._crosses_in_time(claim, other) for other in admitted)
                    or any(self._crosses(claim, other) is not None for other in reserved))

    def _keeps_out(self, claim: _Claim, other: _Claim) -> bool:
        """keep_clear: whether `other`, inside, conflicts with the claim while standing, or head on (moving or not),
        or (merge_in_turn) bound for the same exit lane and not clear of the merge in time."""
        if self._crosses(claim, other) is None:
            return False
        return (other.v < STANDING_SPEED or (self.cfg.head_on_apart and head_on(claim, other))
                or (self.cfg.merge_in_turn and self._merges(claim, other) and self._crosses_in_time(claim, other)))

    def _merges(self, claim: _Claim, other: _Claim) -> bool:
        """Whether two passages end on one lane: each path's end (a vehicle length past the exit) within
        clearance_m of the other path. (A turn's last junction node need not lie on its exit lane: the connector
        may join it past the box.)"""
        def reaches(a: np.ndarray, b: np.ndarray) -> bool:
            return bool(((b - a[-1]) ** 2).sum(axis=1).min() < self.cfg.clearance_m ** 2)
        return reaches(claim.path, other.path) and reaches(other.path, claim.path)

    def _crosses(self, claim: _Claim, other: _Claim, clearance_m: float | None = None) -> tuple[int, int] | None:
        """conflict_span of the two claims' paths (within clearance_m, default junctions.clearance_m), or None for
        a platoon from one entry lane."""
        if same_entry(claim.entry, other.entry):
            return None
        if clearance_m is not None and clearance_m > self.cfg.clearance_m and self._parallel(claim, other):
            clearance_m = self.human_side_m   # side by side, either way: the ellipse's width is what they pass
        return conflict_span(claim.path, other.path, self.cfg.clearance_m if clearance_m is None else clearance_m)

    def _parallel(self, claim: _Claim, other: _Claim) -> bool:
        """Whether two passages run side by side where they come closest, the same way or opposite ways (headings
        within PARALLEL_DEG of each other or of the opposite)."""
        i, j = closest_pair(_points(claim.path), _points(other.path))
        turn = claim.route.heading[claim.lo + i] - other.route.heading[other.lo + j]
        angle = abs((turn + math.pi) % (2.0 * math.pi) - math.pi)
        return min(angle, math.pi - angle) < math.radians(PARALLEL_DEG)

    def _crosses_in_time(self, claim: _Claim, other: _Claim, headway_s: float | None = None,
                         clearance_m: float | None = None) -> bool:
        """Whether an asking vehicle would reach a conflict with an admitted one before that one's tail clears it
        (plus headway_s). A standing admitted vehicle is in the way wherever its path meets the claim's.
        Times: the asker from its speed at full acceleration, the admitted one at its present speed."""
        where = self._crosses(claim, other, clearance_m)
        if where is None:
            return False
        if other.v < STANDING_SPEED:
            return True
        i, j = where
        reach_m = max(claim.route.s[claim.lo + i] - self.front_m - claim.s_now, 0.0)
        v, a = max(claim.v, 0.0), self.accel
        t_reach = (math.sqrt(v * v + 2.0 * a * reach_m) - v) / a
        t_clear = (other.route.s[other.lo + j] + self.rear_m - other.s_now) / other.v
        return t_reach < t_clear + (self.cfg.headway_s if headway_s is None else headway_s)

    def _coming(self, found: NextPassages, near: np.ndarray, junctions: set[int]) -> dict[int, list[_Claim]]:
        """Per junction of `junctions`, the vehicles not yet asking (not `near`) that would reach its entry within
        FORESEE_S at their present speed: the traffic a human driver looks out for before it pulls in."""
        out: dict[int, list[_Claim]] = {}
        if not junctions:
            return out
        fleet = self.world.fleet
        speed = np.maximum(fleet.states[:, 3], 0.0)
        far = (found.passage >= 0) & ~near & (found.gap <= FORESEE_S * speed) & (speed >= STANDING_SPEED)
        for vid in far.nonzero()[0].tolist():
            route = fleet.routes[vid]
            p = self.passages(vid, route)[found.passage[vid]]
            if p.junction in junctions:
                lo = max(p.i_in, int(route.s.searchsorted(found.s_now[vid] - self.rear_m)))
                out.setdefault(p.junction, []).append(_Claim(vid, route, p, route.xy[lo:p.i_tail + 1],
                                                             float(found.gap[vid]), float(found.s_now[vid]), lo,
                                                             float(speed[vid])))
        return out

    def _arrives_first(self, claim: _Claim, other: _Claim) -> bool:
        """Whether a vehicle coming (not yet at the junction) would reach a conflict with the claim before the
        claim's tail has cleared it, plus the critical gap: from standing or at its speed, the asker at the human
        drivers' acceleration, the other at its present speed."""
        if self._crosses(claim, other, self.human_clearance_m) is None:
            return False
        first_other, last_own = conflict_span(other.path, claim.path, self.human_clearance_m)
        clear_m = max(claim.route.s[claim.lo + last_own] + self.rear_m - claim.s_now, 0.0)
        v, a = max(claim.v, 0.0), self.human_accel
        t_clear = (math.sqrt(v * v + 2.0 * a * clear_m) - v) / a
        t_arrive = max(other.route.s[other.lo + first_other] - self.front_m - other.s_now, 0.0) / max(other.v, 0.1)
        return t_arrive < t_clear + self.critical_gap_s

    def _inside(self, vid: int, p: Passage, route, s_now: float, state: np.ndarray) -> bool:
        """Whether a vehicle whose front is across the entry of passage p is in the junction by right: admitted
        there at the last re-plan (whatever its route since), leaving (rear axle past the exit), or in it
        bodily (rear axle inside the junction nodes' hull)."""
        admitted = self._admitted.get(vid)
        if admitted is not None and admitted[1].junction == p.junction:
            return True
        if s_now >= route.s[p.i_out]:
            return True
        box = self.boxes[p.junction]
        if box is None:
            return False
        return inside_box(box, np.asarray(state[:2], float))

    def _exit_clear(self, claim: _Claim, admitted: list[_Claim], states: np.ndarray, occupied: np.ndarray) -> bool:
        """Whether the exit lane has room for this vehicle and every admitted one bound for the same exit."""
        route, p = claim.route, claim.passage
        exit_xy = route.xy[p.i_out]
        ahead = sum(1 for other in admitted   # admitted, bound for the same exit lane and not out yet
                    if other.s_now < other.route.s[other.passage.i_out]
                    and math.dist(other.route.xy[other.passage.i_out], exit_xy) < SAME_ENTRY_M)
        need = (1 + ahead) * self.cfg.exit_space_m
        s_out = route.s[p.i_out]
        lo = int(route.s.searchsorted(s_out - self.front_m))
        hi = int(route.s.searchsorted(s_out + need))
        return not _occupied_on(route.xy[lo:hi + 1], claim.vid, states, occupied)

    # --- detours ---------------------------------------------------------------------------------------------
    def _may_detour(self, since: float, t: float) -> bool:
        return self.router is not None and self.cfg.detour_after_s is not None and t - since >= self.cfg.detour_after_s

    def _detour(self, claim: _Claim, t: float, states: np.ndarray, occupied: np.ndarray) -> bool:
        """Send a vehicle kept out of a full exit through another exit of the junction that has room (the first,
        in the lane graph's order, from the lane it waits on), and from there on a new shortest route to its
        stop. Whether it was re-routed."""
        route, junction = claim.route, claim.passage.junction
        nodes = route.nodes
        in_box = np.flatnonzero(self.labels[nodes] == junction)
        if not len(in_box):
            return False
        k = int(in_box[np.argmin(np.hypot(*(self.node_xy[nodes[in_box]] - route.xy[claim.passage.i_in]).T))])
        while k > 0 and self.labels[nodes[k - 1]] == junction:
            k -= 1
        if k == 0:
            return False            # its route starts in the box: nothing to turn from
        graph = self.world.network.graph
        before = nodes[k - 1]
        for first in graph.indices[graph.indptr[before]:graph.indptr[before + 1]]:
            if first == nodes[k] or self.labels[first] != junction:
                continue
            through = self._connector(int(first), junction)
            if through is not None and self._room_after(through[-1], claim.vid, states, occupied) \
                    and self.router.detour(t, claim.vid, nodes[:k], through):
                self.detours += 1
                return True
        return False

    def _next_node(self, node: int) -> int | None:
        """The node after `node` along its lane (the lane graph's first successor), None at a dead end."""
        graph = self.world.network.graph
        successors = graph.indices[graph.indptr[node]:graph.indptr[node + 1]]
        return int(successors[0]) if len(successors) else None

    def _connector(self, first: int, junction: int) -> np.ndarray | None:
        """Lane-graph nodes from `first` through the junction to the first node past it (None: a dead end)."""
        path, node = [first], first
        while node is not None and self.labels[node] == junction and len(path) < MAX_CONNECTOR_NODES:
            node = self._next_node(node)
            path.append(node)
        return np.asarray(path, dtype=np.int64) if node is not None and self.labels[node] != junction else None

    def _room_after(self, exit_node: int, vid: int, states: np.ndarray, occupied: np.ndarray) -> bool:
        """Whether the lane from exit_node on is clear of vehicles occupying it (other than vid) for exit_space_m."""
        xy, node, covered, points = self.node_xy, exit_node, 0.0, [self.node_xy[exit_node]]
        while covered < self.cfg.exit_space_m and (after := self._next_node(node)) is not None:
            covered += math.dist(xy[node], xy[after])
            node = after
            points.append(xy[node])
        return not _occupied_on(np.asarray(points), vid, states, occupied)

    def stats(self) -> dict[str, int]:
        """The counts summary.json reports."""
        return {"junction_holds": self.holds, "junction_detours": self.detours,
                "signal_switches": self.signal_switches}

    @staticmethod
    def _key(claim: _Claim) -> tuple[int, int, int]:
        return (claim.vid, id(claim.route), claim.passage.i_in)


NO_JUNCTION_STATS = {"junction_holds": 0, "junction_detours": 0, "signal_switches": 0}   # junctions.control: none


def _occupied_on(points: np.ndarray, vid: int, states: np.ndarray, occupied: np.ndarray) -> bool:
    """Whether an occupying vehicle (occupied (N,)) other than vid has its rear axle (states (N, 4)) on the lane
    through points (K, 2) [m]."""
    return bool(occupied_near(_points(points), states, occupied, vid, LANE_HALF_WIDTH_M))


def _points(xy: np.ndarray) -> np.ndarray:
    """(K, 2) float64 C-contiguous, as the kernels take points (a view where it already is)."""
    return np.ascontiguousarray(xy, np.float64).reshape(-1, 2)
