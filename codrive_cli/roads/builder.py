"""Turn lane drafts (from OpenDRIVE or the generated town) into a `RoadNetwork`.

A draft is one driving lane with its waypoint nodes already placed (at most step apart, the lane's
end point excluded because it is the first node of each successor lane), its successor lanes and
lane-change requests. The builder adds the three edge kinds with weight = Euclidean length [m]:
same-lane successors, last node -> first node of each successor lane, and lane changes snapped to
the nearest node of the target lane; a lane change also costs LANE_CHANGE_PENALTY_M, so routes do not
weave between lanes to shave the inner lane's shorter curve.

Only the largest strongly connected component is kept (every node can reach every other): islands, dead ends
and one-way fragments a vehicle could enter but never leave are pruned, and `RoadNetwork.pruned` says how much.
A lane keeps its whole centreline (for drawing) when only some of its nodes are pruned.

Before that, hairpins become turning loops: a connection that turns back by more than HAIRPIN_TURN_RAD on an
arc tighter than MIN_TURN_RADIUS_M, which no car drives without reversing, is laid anew as the shortest path of
that radius between the same poses (roads/turning.py), a turning circle as at the end of a cul-de-sac.
netconvert writes such a U-turn at every dead end of an OSM import (2.8 m radius, from the inbound lane onto
the outbound one, where the extract cuts a street or a cul-de-sac ends); routed through it, a bicycle stood at
its mouth for good (Helsinki, 50 taxis: 29 such turns, 350 re-routes, 20 of the 50 stuck within 10 minutes).
Cutting them instead would prune the dead-end streets with them (6 of Helsinki's 31 lane-km).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from codrive_cli.roads import turning
from codrive_cli.roads.network import Lane, Pruned, RoadNetwork

log = logging.getLogger(__name__)

# Bump when the built network changes for the same input (invalidates on-disk caches).
BUILDER_VERSION = 4
# Lane changes end this far ahead along the target lane, so the smoothed manoeuvre stays drivable.
LANE_CHANGE_AHEAD_M = 10.0
# Extra cost of a lane change [m]: changes happen where they shorten a route by more than this.
LANE_CHANGE_PENALTY_M = 5.0
# Zero-length edges would vanish from a sparse matrix.
MIN_EDGE_M = 1e-3
# A lane turning back by more than this ...
HAIRPIN_TURN_RAD = math.radians(120.0)
# ... on an arc tighter than this radius becomes a turning loop of this radius: a car's turning circle with a
# margin (the default vehicle turns at 2.8 m / tan 0.6 = 4.1 m).
MIN_TURN_RADIUS_M = 5.0
# Polyline segments shorter than this [m] carry no heading worth judging.
SEGMENT_MIN_M = 0.25


@dataclass
class LaneDraft:
    """node_xy: (n, 2) [m] nodes from the lane start; node_heading: (n,) [rad]; end_xy: (2,) [m] lane end."""

    node_xy: np.ndarray
    node_heading: np.ndarray
    end_xy: np.ndarray
    width: float
    in_junction: bool
    key: tuple
    successors: list[int] = field(default_factory=list)


@dataclass
class LaneChangeRequests:
    """Lane-change edges to add: from (lane, node index within lane) to the node of target lane nearest target_xy."""

    from_lane: list[int] = field(default_factory=list)
    from_node: list[int] = field(default_factory=list)
    to_lane: list[int] = field(default_factory=list)
    target_xy: list[tuple[float, float]] = field(default_factory=list)

    def add(self, from_lane: int, from_node: int, to_lane: int, target_xy) -> None:
        self.from_lane.append(from_lane)
        self.from_node.append(from_node)
        self.to_lane.append(to_lane)
        self.target_xy.append((float(target_xy[0]), float(target_xy[1])))

    def extend(self, from_lane: int, from_node: np.ndarray, to_lane: int, target_xy: np.ndarray) -> None:
        """Many requests from one lane to one target lane: from_node (K,) int, target_xy (K, 2) [m]."""
        self.from_lane.extend([int(from_lane)] * len(from_node))
        self.from_node.extend(np.asarray(from_node, dtype=np.int64).tolist())
        self.to_lane.extend([int(to_lane)] * len(from_node))
        self.target_xy.extend(map(tuple, np.asarray(target_xy, dtype=np.float64).reshape(-1, 2).tolist()))


def drop_cusps(points: np.ndarray) -> np.ndarray:
    """The polyline without the points where it turns back on itself (consecutive segments more than 90 deg apart).

    points: (K, 2) [m] -> (K', 2) [m], first and last point kept. A lane offset to the inside of a curve tighter than
    the offset (netconvert's junction lanes) folds back; nodes placed by arc length on the fold would bunch up.
    """
    for _ in range(len(points)):
        seg = np.diff(points, axis=0)
        turn_back = np.flatnonzero(np.einsum("ij,ij->i", seg[:-1], seg[1:]) < 0.0) + 1
        if turn_back.size == 0:
            break
        keep = np.ones(len(points), dtype=bool)
        keep[turn_back[::2]] = False  # every other one: removing one changes its neighbours' turns
        points = points[keep]
    return points


def resample_polyline(points: np.ndarray, step: float):
    """Equidistant nodes on a polyline, its end excluded.

    points: (K, 2) [m] -> (node_xy (n, 2), node_heading (n,) [rad], end_xy (2,)), n = ceil(length / step),
    node spacing length / n <= step.
    """
    seg = np.diff(points, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    s = np.concatenate(([0.0], np.cumsum(seg_len)))
    count = max(1, math.ceil(s[-1] / step - 1e-9))
    s_nodes = np.arange(count) * (s[-1] / count)
    def at(s_query):
        return np.column_stack((np.interp(s_query, s, points[:, 0]), np.interp(s_query, s, points[:, 1])))

    xy = at(s_nodes)
    # Tangents from a central chord a quarter step either side (exact on straights, second order on curves).
    half = 0.25 * min(step, s[-1])
    chord = at(np.minimum(s_nodes + half, s[-1])) - at(np.maximum(s_nodes - half, 0.0))
    heading = np.arctan2(chord[:, 1], chord[:, 0])
    return xy, heading, points[-1].copy()


def assemble(
    name: str, drafts: list[LaneDraft], changes: LaneChangeRequests, step: float, prune: bool = True
) -> RoadNetwork:
    """Build the network: nodes from the drafts, then successor, link and lane-change edges.

    prune: keep only the largest strongly connected component (maps); False keeps every node (hand-made graphs).
    """
    drafts, changes = _bypass_short_lanes(drafts, changes, 0.5 * step)
    hairpins = _reshape_hairpins(drafts, step) if prune else 0
    counts = np.array([len(d.node_xy) for d in drafts], dtype=np.int64)
    first = np.concatenate(([0], np.cumsum(counts)[:-1]))
    node_xy = np.vstack([d.node_xy for d in drafts])
    node_heading = np.concatenate([d.node_heading for d in drafts])
    node_heading = (node_heading + math.pi) % (2 * math.pi) - math.pi
    node_lane = np.repeat(np.arange(len(drafts), dtype=np.int32), counts)

    # Same-lane successors: every node except each lane's last.
    is_last = np.zeros(len(node_xy), dtype=bool)
    is_last[first + counts - 1] = True
    src = [np.flatnonzero(~is_last)]
    dst = [src[0] + 1]
    # Lane end -> successor lane start.
    link_src = [first[i] + counts[i] - 1 for i, d in enumerate(drafts) for _ in d.successors]
    link_dst = [first[j] for d in drafts for j in d.successors]
    src.append(np.array(link_src, dtype=np.int64))
    dst.append(np.array(link_dst, dtype=np.int64))
    # Lane changes, snapped to the nearest node of the target lane.
    if changes.from_lane:
        from_lane = np.array(changes.from_lane)
        to_lane = np.array(changes.to_lane)
        target = np.array(changes.target_xy)
        dist, idx = cKDTree(node_xy).query(target, k=min(8, len(node_xy)))
        idx = np.atleast_2d(idx)
        dist = np.atleast_2d(dist)
        hit = (node_lane[idx] == to_lane[:, None]) & (dist <= 1.5 * step)
        found = hit.any(axis=1)
        pick = idx[np.arange(len(idx)), hit.argmax(axis=1)]
        src.append((first[from_lane] + np.array(changes.from_node))[found])
        dst.append(pick[found])
    penalty = [np.zeros(len(a)) for a in src]
    if len(src) == 3:
        penalty[2] += LANE_CHANGE_PENALTY_M
    src_all = np.concatenate(src)
    dst_all = np.concatenate(dst)
    penalty_all = np.concatenate(penalty)
    keep = src_all != dst_all
    src_all, dst_all, penalty_all = src_all[keep], dst_all[keep], penalty_all[keep]
    # One edge per ordered pair (coo -> csr would sum duplicates); a pair that is both kinds keeps the cheaper.
    order = np.lexsort((penalty_all, dst_all, src_all))
    pair, first_of_pair = np.unique(np.column_stack((src_all, dst_all))[order], axis=0, return_index=True)
    penalty_pair = penalty_all[order][first_of_pair]
    weight = np.maximum(np.hypot(*(node_xy[pair[:, 1]] - node_xy[pair[:, 0]]).T), MIN_EDGE_M) + penalty_pair
    count = len(node_xy)
    graph = sp.csr_matrix((weight, (pair[:, 0], pair[:, 1])), shape=(count, count))
    keep, pruned = _largest_component(graph, node_lane, drafts, hairpins) if prune else (None, Pruned(0, 0, 0.0))
    if pruned.nodes:
        graph = graph[keep][:, keep]
        node_xy, node_heading, node_lane = node_xy[keep], node_heading[keep], node_lane[keep]
        lane_kept = np.unique(node_lane)
        drafts = [drafts[i] for i in lane_kept]
        node_lane = np.searchsorted(lane_kept, node_lane).astype(np.int32)
        log.info("map %s: pruned %s", name, pruned.summary())

    lanes = tuple(
        Lane(
            centerline=np.vstack((d.node_xy, d.end_xy[None, :])),
            width=float(d.width),
            in_junction=bool(d.in_junction),
            key=tuple(d.key),
        )
        for d in drafts
    )
    for lane in lanes:
        lane.centerline.flags.writeable = False
    return RoadNetwork(name, lanes, node_xy, node_heading, node_lane, graph, step, pruned=pruned)


def lane_length(draft: LaneDraft) -> float:
    """Centreline length [m] from the first node to the lane end."""
    return float(np.hypot(*np.diff(np.vstack((draft.node_xy, draft.end_xy)), axis=0).T).sum())


def _bypass_short_lanes(drafts: list[LaneDraft], changes: LaneChangeRequests, min_length: float):
    """Drop lanes shorter than min_length [m] (netconvert writes centimetre stubs): their predecessors link
    straight to their successors, so no node sits closer than min_length to the next lane's first node."""
    short = {i for i, d in enumerate(drafts) if d.successors and lane_length(d) < min_length}
    if not short:
        return drafts, changes

    def onward(lane: int, seen: frozenset) -> set[int]:
        if lane not in short:
            return {lane}
        if lane in seen:  # a loop of stubs leads nowhere new
            return set()
        return set().union(*(onward(s, seen | {lane}) for s in drafts[lane].successors))

    kept = [i for i in range(len(drafts)) if i not in short]
    new_index = {old: new for new, old in enumerate(kept)}
    out = []
    for i in kept:
        d = drafts[i]
        successors = sorted({new_index[t] for s in d.successors for t in onward(s, frozenset())})
        out.append(LaneDraft(d.node_xy, d.node_heading, d.end_xy, d.width, d.in_junction, d.key, successors))
    moved = LaneChangeRequests()
    if changes.from_lane:
        remap = np.full(len(drafts), -1, dtype=np.int64)
        remap[kept] = np.arange(len(kept))
        lane, target = remap[np.array(changes.from_lane)], remap[np.array(changes.to_lane)]
        ok = (lane >= 0) & (target >= 0)
        moved.from_lane = lane[ok].tolist()
        moved.from_node = np.array(changes.from_node)[ok].tolist()
        moved.to_lane = target[ok].tolist()
        moved.target_xy = [xy for xy, k in zip(changes.target_xy, ok) if k]
    return out, moved


def _segments(draft: LaneDraft) -> tuple[np.ndarray, np.ndarray]:
    """Headings (K,) [rad] of a lane polyline's segments and the arc length (K,) [m] at their starts; segments
    under SEGMENT_MIN_M (the stub before a lane's end point) are left out, as their headings are noise."""
    seg = np.diff(np.vstack((draft.node_xy, draft.end_xy[None, :])), axis=0)
    length = np.hypot(*seg.T)
    start = np.concatenate(([0.0], np.cumsum(length)[:-1]))
    long_enough = length >= SEGMENT_MIN_M
    return np.arctan2(seg[long_enough, 1], seg[long_enough, 0]), start[long_enough]


def is_hairpin(draft: LaneDraft, min_radius: float = MIN_TURN_RADIUS_M, turn: float = HAIRPIN_TURN_RAD) -> bool:
    """Whether some stretch of the lane turns back by more than `turn` [rad] on an arc shorter than
    `turn` x `min_radius` [m], i.e. tighter on average than a car's turning circle."""
    heading, s = _segments(draft)
    phi = np.concatenate(([0.0], np.cumsum((np.diff(heading) + math.pi) % (2 * math.pi) - math.pi)))
    if len(phi) < 2 or np.ptp(phi) < turn:
        return False
    swing = np.abs(phi[None, :] - phi[:, None])
    arc = s[None, :] - s[:, None]
    return bool(((swing >= turn) & (arc >= 0) & (arc < swing * min_radius)).any())


def _reshape_hairpins(drafts: list[LaneDraft], step: float) -> int:
    """Lay a turning loop (turning.dubins_path, radius MIN_TURN_RADIUS_M) in place of every hairpin lane, from
    the pose its predecessor arrives in to the pose its successor leaves in, and cut any link that itself turns
    back by more than HAIRPIN_TURN_RAD (no lane to reshape); in place. Returns how many hairpins there were."""
    headings = [_segments(d)[0] for d in drafts]
    arriving: dict[int, float] = {}
    for d, out in zip(drafts, headings):
        for j in d.successors:
            if len(out):
                arriving.setdefault(j, float(out[-1]))
    count = 0
    for i, d in enumerate(drafts):
        if not len(headings[i]) or not is_hairpin(d):
            continue
        start_heading = arriving.get(i, float(headings[i][0]))
        leaving = [headings[j][0] for j in d.successors if len(headings[j])]
        end_heading = float(leaving[0]) if leaving else float(headings[i][-1])
        loop = turning.dubins_path(d.node_xy[0], start_heading, d.end_xy, end_heading, MIN_TURN_RADIUS_M)
        d.node_xy, d.node_heading = turning.sample_path(loop, step)
        headings[i] = _segments(d)[0]   # the loop's own, for the turn-back test of its links below
        count += 1
    for d, out in zip(drafts, headings):
        kept = [j for j in d.successors if not (len(out) and len(headings[j]) and abs(
            (headings[j][0] - out[-1] + math.pi) % (2 * math.pi) - math.pi) > HAIRPIN_TURN_RAD)]
        count += len(d.successors) - len(kept)
        d.successors = kept
    return count


def _largest_component(graph: sp.csr_matrix, node_lane: np.ndarray, drafts: list[LaneDraft], hairpins: int = 0):
    """Mask (P,) of the nodes in the largest strongly connected component, and what lies outside it."""
    _, labels = connected_components(graph, directed=True, connection="strong")
    keep = labels == np.bincount(labels).argmax()
    if keep.all():
        return keep, Pruned(0, 0, 0.0, hairpins)
    kept_lanes = np.zeros(len(drafts), dtype=bool)
    kept_lanes[node_lane[keep]] = True
    lane_m = sum(
        np.hypot(*np.diff(np.vstack((d.node_xy, d.end_xy)), axis=0).T).sum()
        for d, kept in zip(drafts, kept_lanes) if not kept
    )
    return keep, Pruned(int((~keep).sum()), int((~kept_lanes).sum()), float(lane_m), hairpins)
