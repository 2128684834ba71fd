"""Our lane networks as SUMO networks: SUMO's plain XML (nodes, edges, connections), built by netconvert.

    report = export_sumo(load_network("builtin:city-13"), Path("city-13.net.xml"))

Every road lane (outside junctions) of one road section and direction becomes a lane of one SUMO edge, the
rightmost lane index 0 (right-hand traffic: the larger the |OpenDRIVE lane id|, the farther right); its widths
are ours and its shape is the left border of its leftmost lane, so netconvert (spreadType "right") lays each lane on
our centreline. The lane graph's links (a lane's last node to the next lane's first node, directly or through
junction connector lanes) are the connections, lane to lane, and nothing else (no guessed turns, no U-turns);
lane changes stay inside an edge, as SUMO does them. A SUMO node is where connected edge ends meet: the ends
joined by a connection, the two directions of a road section, and the two halves of a street that the .xodr
draws as two one-way roads where it runs on into the next road, are one node, placed where its lanes point to
(a corner's node at the corner); netconvert draws the junction and the connections' internal lanes (their
curves are netconvert's, not our connector lanes'). Both frames coincide: no offset
(`--offset.disable-normalization`), so our xy is SUMO's xy; a georeferenced map keeps its projection in the
net's `<location>` (netOffset = -offset), so that sumolib's convertLonLat2XY lands in our frame too.

Our networks carry no speed limit: every edge gets `speed_m_s` (50 km/h by default).
"""

from __future__ import annotations

import math
import subprocess
import tempfile
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from codrive_cli.io.atomic import atomic_path
from codrive_cli.roads.builder import LANE_CHANGE_PENALTY_M
from codrive_cli.roads.network import MapError, RoadNetwork

DEFAULT_SPEED_M_S = 50.0 / 3.6
NETCONVERT_TIMEOUT_S = 600
# The two halves of a street end at most this far apart where it continues into the next road [m].
HALVES_RADIUS_M = 8.0
# netconvert keeps our frame and builds only the connections we give.
NETCONVERT_ARGS = ("--offset.disable-normalization", "true", "--no-turnarounds", "true",
                   "--junctions.join", "false", "--no-warnings", "true")


class ExportError(MapError):
    """A network netconvert cannot build, or no netconvert."""


@dataclass(frozen=True)
class Edge:
    """One SUMO edge: lanes (ours, index 0 rightmost), its nodes (indices into PlainNetwork.node_xy), its shape
    (K, 2) [m] (the left border of its leftmost lane) and lane widths (n,) [m]."""

    id: str
    lanes: tuple[int, ...]
    from_node: int
    to_node: int
    shape: np.ndarray
    widths: tuple[float, ...]


@dataclass(frozen=True)
class Connection:
    """From lane from_lane of edge from_edge to lane to_lane of edge to_edge (indices into PlainNetwork.edges)."""

    from_edge: int
    from_lane: int
    to_edge: int
    to_lane: int


@dataclass(frozen=True)
class PlainNetwork:
    """node_xy: (N, 2) [m]; edges and connections as netconvert's plain XML describes them."""

    node_xy: np.ndarray
    edges: tuple[Edge, ...]
    connections: tuple[Connection, ...]

    @property
    def lane_count(self) -> int:
        return sum(len(e.lanes) for e in self.edges)


@dataclass(frozen=True)
class ExportReport:
    """out: the written .net.xml; counts of the plain network given to netconvert; seconds: wall time."""

    out: Path
    nodes: int
    edges: int
    lanes: int
    connections: int
    seconds: float


def lane_links(net: RoadNetwork) -> list[tuple[int, int]]:
    """(lane, successor lane) pairs: graph edges from a lane's last node to another lane's first node that cost no
    lane-change penalty (a lane change onto a first node costs LANE_CHANGE_PENALTY_M more than its length)."""
    lane = net.node_lane
    count = len(net.lanes)
    first = np.full(count, -1, dtype=np.int64)
    last = np.full(count, -1, dtype=np.int64)
    index = np.arange(len(lane))
    last[lane] = index                     # nodes of a lane are consecutive and in driving order
    first[lane[::-1]] = index[::-1]
    graph = net.graph.tocoo()
    src, dst = graph.row.astype(np.int64), graph.col.astype(np.int64)
    length = np.hypot(*(net.node_xy[dst] - net.node_xy[src]).T)
    link = ((lane[src] != lane[dst]) & (last[lane[src]] == src) & (first[lane[dst]] == dst)
            & (graph.data - length < 0.5 * LANE_CHANGE_PENALTY_M))
    return sorted(set(zip(lane[src[link]].tolist(), lane[dst[link]].tolist())))


def _offset_left(line: np.ndarray, distance: float) -> np.ndarray:
    """The polyline (K, 2) moved `distance` [m] to its left, each point along the mean normal of its segments."""
    seg = np.diff(line, axis=0)
    seg /= np.maximum(np.hypot(*seg.T), 1e-12)[:, None]
    tangent = np.vstack((seg[:1], seg[:-1] + seg[1:], seg[-1:]))
    tangent /= np.maximum(np.hypot(*tangent.T), 1e-12)[:, None]
    return line + distance * np.column_stack((-tangent[:, 1], tangent[:, 0]))


def _meeting_point(rays: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Where the lane ends meeting at a node point to: the least-squares point nearest to the lines through each
    end point (2,) [m] along its direction (2,), so that a corner's node is the corner, not the middle of its two
    arms' ends; the mean of the end points where the lines leave it open or meet far off (a road's continuation,
    nearly straight: farther from the mean than twice the ends' spread)."""
    points = np.array([p for p, _ in rays])
    mean = points.mean(axis=0)
    normal_sum, rhs = 1e-6 * np.eye(2), 1e-6 * mean
    for point, direction in rays:
        norm = math.hypot(*direction)
        if norm == 0.0:
            continue
        d = direction / norm
        across = np.eye(2) - np.outer(d, d)
        normal_sum += across
        rhs += across @ point
    meeting = np.linalg.solve(normal_sum, rhs)
    spread = np.hypot(*(points - mean).T).max()
    return meeting if math.hypot(*(meeting - mean)) <= 2.0 * spread else mean


class _Union:
    def __init__(self, size: int):
        self.parent = list(range(size))

    def find(self, i: int) -> int:
        while self.parent[i] != i:
            self.parent[i] = self.parent[self.parent[i]]
            i = self.parent[i]
        return i

    def join(self, a: int, b: int) -> None:
        self.parent[self.find(a)] = self.find(b)


def _join_street_halves(ends: _Union, rightmost: list[np.ndarray]) -> None:
    """Join the two nodes where the two directions of a street, drawn as separate one-way roads (netconvert's
    OpenDRIVE output), continue into the next road: nodes with one edge in and one out, nearest pairs first, within
    HALVES_RADIUS_M, arriving from opposite sides and not linked by an edge. rightmost: each edge's rightmost
    lane centreline (K, 2) [m]."""
    from scipy.spatial import cKDTree

    inward: dict[int, list[int]] = defaultdict(list)
    outward: dict[int, list[int]] = defaultdict(list)
    for e in range(len(rightmost)):
        outward[ends.find(2 * e)].append(e)
        inward[ends.find(2 * e + 1)].append(e)
    through = [r for r in inward if len(inward[r]) == 1 and len(outward.get(r, ())) == 1]
    if len(through) < 2:
        return
    point = np.array([rightmost[inward[r][0]][-1] for r in through])
    heading = np.array([rightmost[inward[r][0]][-1] - rightmost[inward[r][0]][-2] for r in through])
    heading /= np.maximum(np.hypot(*heading.T), 1e-12)[:, None]
    pairs = sorted(cKDTree(point).query_pairs(HALVES_RADIUS_M), key=lambda p: math.hypot(*(point[p[0]] - point[p[1]])))
    taken = set()
    for a, b in pairs:
        ra, rb = through[a], through[b]
        linked = {ends.find(2 * inward[ra][0]), ends.find(2 * outward[ra][0] + 1)}
        if a in taken or b in taken or heading[a] @ heading[b] > -0.5 or rb in linked:
            continue
        ends.join(ra, rb)
        taken.update((a, b))


def plain_network(net: RoadNetwork) -> PlainNetwork:
    """The SUMO edges, nodes and connections of our lane graph (see the module docstring)."""
    groups: dict[tuple, list[int]] = defaultdict(list)
    for i, lane in enumerate(net.lanes):
        if not lane.in_junction:
            road, section, lane_id = lane.key
            groups[(road, section, lane_id < 0)].append(i)
    if not groups:
        raise ExportError(f"map {net.name} has no road lanes outside junctions to export")
    keys = list(groups)
    edge_lanes = [tuple(sorted(groups[k], key=lambda i: -abs(net.lanes[i].key[2]))) for k in keys]
    edge_of = {lane: e for e, lanes in enumerate(edge_lanes) for lane in lanes}
    index_in_edge = {lane: k for lanes in edge_lanes for k, lane in enumerate(lanes)}

    successors: dict[int, list[int]] = defaultdict(list)
    for a, b in lane_links(net):
        successors[a].append(b)
    lane_pairs = set()
    for a in edge_of:               # each road lane onward to the road lanes it reaches through junction lanes
        stack, seen = list(successors[a]), set()
        while stack:
            b = stack.pop()
            if b in seen:
                continue
            seen.add(b)
            if b in edge_of:
                lane_pairs.add((a, b))
            else:
                stack.extend(successors[b])

    ends = _Union(2 * len(keys))    # 2e: the start of edge e, 2e + 1: its end
    for a, b in lane_pairs:
        ends.join(2 * edge_of[a] + 1, 2 * edge_of[b])
    edge_index = {k: e for e, k in enumerate(keys)}
    for e, (road, section, forward) in enumerate(keys):
        other = edge_index.get((road, section, not forward))
        if other is not None:       # the two directions of a road section share its two nodes
            ends.join(2 * e + 1, 2 * other)
            ends.join(2 * e, 2 * other + 1)
    _join_street_halves(ends, [net.lanes[lanes[0]].centerline for lanes in edge_lanes])
    roots = sorted({ends.find(i) for i in range(2 * len(keys))})
    node_of = {r: n for n, r in enumerate(roots)}
    rays: list[list[tuple[np.ndarray, np.ndarray]]] = [[] for _ in roots]
    for e, lanes in enumerate(edge_lanes):
        for lane in lanes:
            line = net.lanes[lane].centerline
            rays[node_of[ends.find(2 * e)]].append((line[0], line[min(1, len(line) - 1)] - line[0]))
            rays[node_of[ends.find(2 * e + 1)]].append((line[-1], line[-1] - line[max(len(line) - 2, 0)]))
    node_xy = np.array([_meeting_point(r) for r in rays])

    edges = []
    for e, (key, lanes) in enumerate(zip(keys, edge_lanes)):
        leftmost = net.lanes[lanes[-1]]
        from_node, to_node = node_of[ends.find(2 * e)], node_of[ends.find(2 * e + 1)]
        if from_node == to_node:
            raise ExportError(f"map {net.name}: road {key[0]} section {key[1]} starts and ends at one node")
        road, section, forward = key
        edges.append(Edge(f"{road}_{section}_{'f' if forward else 'b'}", lanes, from_node, to_node,
                          _offset_left(leftmost.centerline, 0.5 * leftmost.width),
                          tuple(net.lanes[i].width for i in lanes)))
    connections = tuple(Connection(edge_of[a], index_in_edge[a], edge_of[b], index_in_edge[b])
                        for a, b in sorted(lane_pairs, key=lambda p: (edge_of[p[0]], index_in_edge[p[0]],
                                                                      edge_of[p[1]], index_in_edge[p[1]])))
    return PlainNetwork(node_xy, tuple(edges), connections)


def _shape(points: np.ndarray) -> str:
    return " ".join(f"{x:.3f},{y:.3f}" for x, y in points)


def _location(net: RoadNetwork) -> str:
    """The net's `<location>`: our frame as SUMO's, with the georeference's projection where it has one."""
    x0, y0, x1, y1 = net.bounds
    boundary = f"{x0:.2f},{y0:.2f},{x1:.2f},{y1:.2f}"
    georef = net.georef
    if georef is None or georef.offset_hdg != 0.0:   # SUMO's location has no rotation
        return (f'    <location netOffset="0.00,0.00" convBoundary="{boundary}" origBoundary="{boundary}" '
                'projParameter="!"/>')
    lon, lat = georef.xy_to_lonlat(np.array([x0, x1]), np.array([y0, y1]))
    return (f'    <location netOffset="{-georef.offset_x:.2f},{-georef.offset_y:.2f}" convBoundary="{boundary}" '
            f'origBoundary="{lon[0]:.6f},{lat[0]:.6f},{lon[1]:.6f},{lat[1]:.6f}" '
            f'projParameter={quoteattr(georef.proj)}/>')


def write_plain(plain: PlainNetwork, net: RoadNetwork, prefix: Path, speed_m_s: float) -> tuple[Path, Path, Path]:
    """prefix.nod.xml, prefix.edg.xml, prefix.con.xml for netconvert."""
    nodes = ["<nodes>", _location(net)]
    nodes += [f'    <node id="n{i}" x="{x:.3f}" y="{y:.3f}" type="priority"/>' for i, (x, y) in
              enumerate(plain.node_xy)]
    edges = ["<edges>"]
    for e in plain.edges:
        edges.append(f'    <edge id="{e.id}" from="n{e.from_node}" to="n{e.to_node}" numLanes="{len(e.lanes)}" '
                     f'speed="{speed_m_s:.3f}" priority="{len(e.lanes)}" shape="{_shape(e.shape)}">')
        edges += [f'        <lane index="{k}" width="{w:.3f}"/>' for k, w in enumerate(e.widths)]
        edges.append("    </edge>")
    ids = [e.id for e in plain.edges]
    connections = ["<connections>"] + [
        f'    <connection from="{ids[c.from_edge]}" to="{ids[c.to_edge]}" fromLane="{c.from_lane}" '
        f'toLane="{c.to_lane}"/>' for c in plain.connections]
    paths = tuple(prefix.with_name(prefix.name + ext) for ext in (".nod.xml", ".edg.xml", ".con.xml"))
    for path, lines, tag in zip(paths, (nodes, edges, connections), ("nodes", "edges", "connections")):
        path.write_text('<?xml version="1.0" encoding="UTF-8"?>\n' + "\n".join(lines) + f"\n</{tag}>\n")
    return paths


def export_sumo(net: RoadNetwork, out: Path, speed_m_s: float = DEFAULT_SPEED_M_S,
                netconvert_args: tuple[str, ...] = ()) -> ExportReport:
    """Write `net` as the SUMO network `out` (.net.xml, whole or not at all); ExportError with netconvert's reason."""
    from codrive_cli.osm import OsmImportError
    from codrive_cli.osm.convert import netconvert_binary

    if not (math.isfinite(speed_m_s) and speed_m_s > 0):
        raise ValueError(f"speed_m_s must be positive, got {speed_m_s}")
    try:
        binary = netconvert_binary()
    except OsmImportError as exc:
        raise ExportError(str(exc)) from exc
    started = time.perf_counter()
    plain = plain_network(net)
    out = Path(out).expanduser()
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="codrive-sumo-") as tmp, atomic_path(out) as draft:
        nod, edg, con = write_plain(plain, net, Path(tmp) / "net", speed_m_s)
        cmd = [str(binary), "-n", str(nod), "-e", str(edg), "-x", str(con), "--output-file", str(draft),
               *NETCONVERT_ARGS, *netconvert_args]
        try:
            run = subprocess.run(cmd, capture_output=True, text=True, timeout=NETCONVERT_TIMEOUT_S)
        except subprocess.TimeoutExpired as exc:
            raise ExportError(f"netconvert took more than {NETCONVERT_TIMEOUT_S} s on {net.name}") from exc
        if run.returncode != 0 or not Path(draft).is_file():
            errors = [line for line in run.stderr.splitlines() if line.startswith("Error")] or run.stderr.splitlines()
            raise ExportError(f"netconvert could not build {net.name}: {'; '.join(errors[-3:]) or run.returncode}")
    return ExportReport(out, len(plain.node_xy), len(plain.edges), plain.lane_count, len(plain.connections),
                        time.perf_counter() - started)
