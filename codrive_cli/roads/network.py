"""The lane waypoint graph: nodes on driving-lane centrelines, queries for routing and spawning.

Coordinates are the map's planar right-handed frame in metres. For OpenDRIVE maps this is the .xodr file's
own frame (CARLA's is y_carla = -y); headings are atan2(dy, dx) in that frame,
which equals CARLA's yaw. Headings are in (-pi, pi].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from codrive_cli.roads.georef import Georeference
from codrive_cli.roads.routing import Route, make_route
from codrive_cli.roads.search import (Landmarks, PathResult, SearchWorkspace, astar, bounded_distances, build_landmarks,
                                     path_cost, search_workspace)

# Same-direction lanes are stacked this far apart at most when counting lanes to a node's right [lane widths].
_NEIGHBOUR_TOLERANCE = 0.5
# Kerb spots keep this far (along the road) from any junction node [m], clear of turning traffic.
KERB_JUNCTION_CLEARANCE_M = 10.0

# A node is heading-compatible when its lane direction is within this angle of the query heading.
HEADING_TOLERANCE_RAD = math.radians(60.0)


class MapError(Exception):
    """A map that cannot be loaded: missing or unreadable file, not OpenDRIVE, unknown builtin name."""


@dataclass(frozen=True, eq=False)
class Lane:
    """One driving lane (OpenDRIVE lane section / generated road lane or junction connector).

    centreline: (K, 2) float64 [m], in driving direction, from its start to its end.
    width: [m]; in_junction: part of a junction; key: (road_id, section_id, lane_id).
    """

    centerline: np.ndarray
    width: float
    in_junction: bool
    key: tuple


@dataclass(frozen=True)
class Pruned:
    """What the loader dropped outside the largest strongly connected component (unroutable islands), and how many
    hairpins no car could turn it laid anew as turning loops (roads/builder.py)."""

    nodes: int
    lanes: int  # lanes with no node left
    lane_m: float  # their length [m]
    hairpins: int = 0  # hairpin lanes reshaped, and turn-back links cut

    def summary(self) -> str:
        cut = f", {self.hairpins} hairpin turns laid as turning loops" if self.hairpins else ""
        return (f"{self.nodes} nodes, {self.lanes} lanes ({self.lane_m / 1000:.2f} lane-km) outside the largest "
                f"strongly connected component{cut}")


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.flags.writeable = False
    return a


class RoadNetwork:
    """Immutable lane graph.

    node_xy: (P, 2) float64 [m], waypoints at most interp_step_m apart on every driving lane centreline.
    node_heading: (P,) float64 [rad]; node_lane: (P,) int32 index into lanes; node_in_junction: (P,) bool.
    graph: (P, P) csr_matrix, directed, weight = length [m]: same-lane successors, lane-to-successor-lane
    links and lane-change edges to a same-direction neighbour lane a few metres ahead.
    georef: maps (lon, lat) onto this frame (roads/georef.py), None when the map has no georeference.
    pruned: what the builder dropped outside the largest strongly connected component (see roads/builder.py).
    """

    def __init__(
        self,
        name: str,
        lanes: tuple[Lane, ...],
        node_xy: np.ndarray,
        node_heading: np.ndarray,
        node_lane: np.ndarray,
        graph: sp.csr_matrix,
        interp_step_m: float,
        georef: Georeference | None = None,
        pruned: Pruned | None = None,
    ):
        self.name = name
        self.georef = georef
        self.pruned = pruned or Pruned(0, 0, 0.0)
        self.source: dict | None = None  # set by roads.loader.load_network: spec, file, osm_cache
        self.lanes = tuple(lanes)
        self.interp_step_m = float(interp_step_m)
        self.node_xy = _frozen(np.asarray(node_xy, dtype=np.float64))
        self.node_heading = _frozen(np.asarray(node_heading, dtype=np.float64))
        self.node_lane = _frozen(np.asarray(node_lane, dtype=np.int32))
        lane_in_junction = np.array([lane.in_junction for lane in self.lanes], dtype=bool)
        self.node_in_junction = _frozen(lane_in_junction[self.node_lane])
        graph = sp.csr_matrix(graph, dtype=np.float64)
        graph.sort_indices()
        self.graph = graph
        self._csr = (
            graph.indptr.astype(np.int32),
            graph.indices.astype(np.int32),
            graph.data.astype(np.float64),
        )
        all_xy = np.vstack([lane.centerline for lane in self.lanes])
        self.bounds = (
            float(all_xy[:, 0].min()),
            float(all_xy[:, 1].min()),
            float(all_xy[:, 0].max()),
            float(all_xy[:, 1].max()),
        )
        self.total_lane_length_m = float(
            sum(np.hypot(*np.diff(lane.centerline, axis=0).T).sum() for lane in self.lanes)
        )
        self._kdtree = cKDTree(self.node_xy)
        self._heading_cos = np.cos(self.node_heading)
        self._heading_sin = np.sin(self.node_heading)
        self._spawn_nodes: np.ndarray | None = None
        self._landmarks: Landmarks | None = None
        self._workspace: SearchWorkspace | None = None
        self._edge_source: np.ndarray | None = None
        self._kerb_nodes: np.ndarray | None = None
        self.node_width = _frozen(np.array([lane.width for lane in self.lanes])[self.node_lane])

    def __repr__(self) -> str:
        return (
            f"RoadNetwork({self.name!r}, lanes={len(self.lanes)}, nodes={len(self.node_xy)}, "
            f"edges={self.graph.nnz}, lane_km={self.total_lane_length_m / 1000:.2f})"
        )

    # --- nearest-node queries -------------------------------------------------------------

    def _compatible(self, idx: np.ndarray, heading: float) -> np.ndarray:
        cos_diff = self._heading_cos[idx] * math.cos(heading) + self._heading_sin[idx] * math.sin(heading)
        return cos_diff >= math.cos(HEADING_TOLERANCE_RAD)

    def nearest_node(self, xy, heading: float | None = None) -> int:
        """Nearest node to xy (2,) [m]; with heading [rad], the nearest whose lane heading is within 60 deg.

        Falls back to the plain nearest node when no node in the map is heading-compatible.
        """
        xy = np.asarray(xy, dtype=np.float64)
        if heading is None or not math.isfinite(heading):
            return int(self._kdtree.query(xy)[1])
        count = len(self.node_xy)
        k = min(32, count)
        while True:
            _, idx = self._kdtree.query(xy, k=k)
            idx = np.atleast_1d(idx)
            ok = np.flatnonzero(self._compatible(idx, heading))
            if ok.size:
                return int(idx[ok[0]])
            if k == count:
                return int(idx[0])
            k = min(k * 8, count)

    def nearest_nodes(self, xy: np.ndarray, heading: np.ndarray | None = None) -> np.ndarray:
        """Vectorised nearest_node: xy (N, 2) [m], heading (N,) [rad] or None (NaN: no constraint) -> (N,) int64."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if heading is None:
            return self._kdtree.query(xy)[1].astype(np.int64)
        heading = np.asarray(heading, dtype=np.float64).reshape(-1)
        _, idx = self._kdtree.query(xy, k=min(32, len(self.node_xy)))
        idx = idx.reshape(len(xy), -1)
        cos_diff = self._heading_cos[idx] * np.cos(heading)[:, None] + self._heading_sin[idx] * np.sin(heading)[:, None]
        ok = cos_diff >= math.cos(HEADING_TOLERANCE_RAD)
        out = np.where(np.isfinite(heading) & ok.any(axis=1), idx[np.arange(len(idx)), ok.argmax(axis=1)], idx[:, 0])
        for i in np.flatnonzero(np.isfinite(heading) & ~ok.any(axis=1)):  # rare: widen the search one by one
            out[i] = self.nearest_node(xy[i], float(heading[i]))
        return out.astype(np.int64)

    # --- shortest paths ----------------------------------------------------------------------

    def shortest_path(self, start: int, goal: int, weights: np.ndarray | None = None) -> np.ndarray | None:
        """A* (Euclidean and landmark bounds) node indices from start to goal, or None if goal is unreachable.
        weights: (E,) edge costs in the graph's CSR order instead of the lengths (weighted_by), never below them
        (the bounds stay admissible)."""
        result = self.search(start, goal, weights)
        return result.nodes if result.nodes.size else None

    def prepare_search(self) -> None:
        """Build the route search's landmarks now rather than at the first query (an episode's start-up, before
        its loop's clock: 0.09 s of a 600-s Helsinki run's loop at 200 taxis)."""
        self._ensure_landmarks()

    def _ensure_landmarks(self) -> Landmarks:
        if self._landmarks is None:  # built on the first query: maps that never route pay nothing
            self._landmarks = build_landmarks(self.graph, self.node_xy)
            self._workspace = search_workspace(len(self.node_xy), self.graph.nnz)
        return self._landmarks

    def distance_upper_bounds(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """(K,) upper bounds [m] of the road distances from src[k] to dst[k] (K,) nodes: the shortest way through one
        of the landmarks, d(u, v) <= d(u, L) + d(L, v); inf where none links them."""
        marks = self._ensure_landmarks()
        if not len(marks.nodes):
            return np.full(len(src), np.inf)
        return (marks.to_l[np.asarray(src, np.int64)] + marks.from_l[np.asarray(dst, np.int64)]).min(axis=1)

    def search(self, start: int, goal: int, weights: np.ndarray | None = None) -> PathResult:
        """shortest_path's nodes with their cost [m] (length_m: inf where the goal is unreachable)."""
        self._ensure_landmarks()
        indptr, indices, lengths = self._csr
        return astar(indptr, indices, lengths if weights is None else weights, self.node_xy, int(start), int(goal),
                     self._landmarks, self._workspace)

    def weighted_by(self, node_cost: np.ndarray) -> np.ndarray:
        """Edge costs (E,) in CSR order: each edge's length plus the rise of node_cost (P,) [m] >= 0 along it, so a
        path pays a costly stretch of nodes once, on entering it, however it enters (along the lane or by a lane
        change into its middle), and again only where the cost rises further."""
        indptr, indices, lengths = self._csr
        if self._edge_source is None:
            self._edge_source = np.repeat(np.arange(len(indptr) - 1), np.diff(indptr))   # each edge's tail node
        return lengths + np.maximum(node_cost[indices] - node_cost[self._edge_source], 0.0)

    def path_cost(self, nodes: np.ndarray, weights: np.ndarray | None = None) -> float:
        """Sum of the edge costs (default: lengths [m]) along consecutive nodes; inf where two are not linked."""
        indptr, indices, lengths = self._csr
        return path_cost(indptr, indices, lengths if weights is None else weights, nodes)

    def path_length(self, nodes: np.ndarray) -> float:
        """Sum of graph edge weights along consecutive nodes [m]."""
        return self.path_cost(nodes)

    def route(self, start_xy, goal_xy, start_heading: float | None = None,
              weights: np.ndarray | None = None) -> Route | None:
        """Smoothed route from the heading-compatible node nearest start_xy to the node nearest goal_xy.

        Returns None when the goal is unreachable from the start (never raises for that). weights: edge costs
        instead of the lengths (weighted_by: a jam-aware route, sim/jams.py).
        Route.xy runs through the node positions (first and last exact), consecutive points at most
        interp_step_m apart.
        """
        start = self.nearest_node(start_xy, start_heading)
        goal = self.nearest_node(goal_xy)
        nodes = self.shortest_path(start, goal, weights)
        if nodes is None:
            return None
        route = make_route(self.node_xy[nodes], step_m=self.interp_step_m, nodes=nodes)
        if len(route.xy) == 1:  # start and goal on one node: keep the lane's heading
            route = Route(xy=route.xy, heading=self.node_heading[nodes[:1]].copy(), s=route.s, nodes=nodes)
        return route

    def road_distance_matrix(self, src_xy, src_heading, dst_xy, limit_m: float | None = None) -> np.ndarray:
        """Road-network distances [m] from S sources to D destinations, np.inf where unreachable.

        src_xy: (S, 2) [m]; src_heading: (S,) [rad] or None (sources snap to heading-compatible
        nodes); dst_xy: (D, 2) [m] (snap to the nearest node). Returns (S, D) float64.
        limit_m: stop each search at this road distance [m] (np.inf beyond it): bounded searches stay cheap
        on city maps where a full Dijkstra per source visits every node.
        """
        src_nodes = self.nearest_nodes(src_xy, src_heading)
        dst_nodes = self.nearest_nodes(dst_xy)
        out = np.full((len(src_nodes), len(dst_nodes)), np.inf)
        if len(src_nodes) == 0 or len(dst_nodes) == 0:
            return out
        unique_src, inverse = np.unique(src_nodes, return_inverse=True)
        unique_dst, dst_inverse = np.unique(dst_nodes, return_inverse=True)
        limit = np.inf if limit_m is None else float(limit_m)
        dist = bounded_distances(*self._csr, unique_src, unique_dst, limit)
        return dist[np.ix_(inverse, dst_inverse)]

    # --- kerb ---------------------------------------------------------------------------------

    def lanes_to_right(self, nodes: np.ndarray, max_lanes: int = 6) -> np.ndarray:
        """How many same-direction driving lanes lie to the right of each node's lane: (n,) int."""
        nodes = np.asarray(nodes, dtype=np.int64).reshape(-1)
        count = np.zeros(len(nodes), dtype=np.int64)
        active = np.ones(len(nodes), dtype=bool)
        right = np.column_stack((self._heading_sin[nodes], -self._heading_cos[nodes]))
        width = self.node_width[nodes]
        radius = _NEIGHBOUR_TOLERANCE * width
        cos_tol = math.cos(HEADING_TOLERANCE_RAD)
        count_all = len(self.node_xy)
        for k in range(1, max_lanes + 1):
            live = np.flatnonzero(active)
            probe = self.node_xy[nodes[live]] + right[live] * (k * width[live])[:, None]
            # The few nearest nodes around each probe stand for the ball (lanes are metres apart).
            dist, idx = self._kdtree.query(probe, k=min(8, count_all), distance_upper_bound=float(radius.max()))
            dist, idx = dist.reshape(len(live), -1), idx.reshape(len(live), -1)
            near = (idx < count_all) & (dist <= radius[live, None])
            idx = np.where(near, idx, 0)
            own = nodes[live]
            cos_diff = (self._heading_cos[idx] * self._heading_cos[own][:, None]
                        + self._heading_sin[idx] * self._heading_sin[own][:, None])
            same = (near & (cos_diff >= cos_tol)).any(axis=1)
            count[live] += same
            active[live] = same
            if not active.any():
                break
        return count

    def kerb_points(self, nodes: np.ndarray, clearance_m: float) -> np.ndarray:
        """Points beside the road's right edge, level with each node: (n, 2) [m].

        clearance_m: distance from the edge of the rightmost same-direction lane to the point (for a stopped
        vehicle: half its width plus a margin), so a vehicle waiting there leaves every lane free.
        """
        nodes = np.asarray(nodes, dtype=np.int64).reshape(-1)
        offset = (self.lanes_to_right(nodes) + 0.5) * self.node_width[nodes] + clearance_m
        right = np.column_stack((self._heading_sin[nodes], -self._heading_cos[nodes]))
        return self.node_xy[nodes] + right * offset[:, None]

    def kerb_nodes(self) -> np.ndarray:
        """Spawn nodes on a road's rightmost lane, at least KERB_JUNCTION_CLEARANCE_M from any junction node."""
        if self._kerb_nodes is None:
            nodes = self.spawn_nodes()
            nodes = nodes[self.lanes_to_right(nodes) == 0]
            junction = np.flatnonzero(self.node_in_junction)
            if junction.size and nodes.size:
                gap, _ = cKDTree(self.node_xy[junction]).query(self.node_xy[nodes])
                nodes = nodes[gap >= KERB_JUNCTION_CLEARANCE_M]
            self._kerb_nodes = _frozen(nodes)
        return self._kerb_nodes

    # --- spawning ----------------------------------------------------------------------------

    def spawn_nodes(self) -> np.ndarray:
        """Indices of nodes usable for spawning vehicles and requests.

        Driving-lane nodes outside junctions that lie in the largest strongly connected component,
        so every spawn node can reach every other one.
        """
        if self._spawn_nodes is None:
            _, labels = connected_components(self.graph, directed=True, connection="strong")
            largest = np.bincount(labels).argmax()
            mask = (labels == largest) & ~self.node_in_junction
            self._spawn_nodes = _frozen(np.flatnonzero(mask).astype(np.int64))
        return self._spawn_nodes
