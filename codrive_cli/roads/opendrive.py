"""OpenDRIVE (.xodr) maps through the `carla` wheel, offline (no simulator server).

`carla.Map(name, xodr_text)` parses the file; `get_topology()` lists (lane start, successor lane start)
pairs of driving lanes. CARLA's frame is left-handed (y_carla = -y_xodr); we convert back to the file's own
right-handed frame (x, y as in the .xodr; heading = -yaw_carla), so every view draws right-hand traffic on the
right and coordinates match other OpenDRIVE tools. Negate y to get CARLA coordinates.
Lane changes follow the waypoint's `lane_change` flag (from the lane markings) and only go to a
Driving lane of the same direction, outside junctions, ending LANE_CHANGE_AHEAD_M ahead on it.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from codrive_cli.roads.builder import (
    LANE_CHANGE_AHEAD_M,
    LaneChangeRequests,
    LaneDraft,
    assemble,
    drop_cusps,
    lane_length,
    resample_polyline,
)
from codrive_cli.roads.georef import read_georeference
from codrive_cli.roads.network import MapError, RoadNetwork


# carla cannot parse PROJ strings such as netconvert's and warns on stdout; roads/georef.py reads them instead.
_GEOREFERENCE = re.compile(r"<geoReference>.*?</geoReference>", re.DOTALL)
_CARLA_GEOREFERENCE = "<geoReference><![CDATA[+lat_0=0 +lon_0=0]]></geoReference>"


def _key(wp) -> tuple[int, int, int]:
    return (int(wp.road_id), int(wp.section_id), int(wp.lane_id))


def _xy(wp) -> tuple[float, float]:
    loc = wp.transform.location
    return (loc.x, -loc.y)  # back to the .xodr's right-handed frame


def read_xodr(path: Path) -> str:
    """The text of an OpenDRIVE file; MapError naming the path when missing or not OpenDRIVE."""
    if not path.is_file():
        raise MapError(f"map file not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise MapError(f"cannot read map file {path}: {exc}") from exc
    try:
        _, root = next(ET.iterparse(path, events=("start",)))
    except (ET.ParseError, StopIteration) as exc:
        raise MapError(f"{path} is not an OpenDRIVE file: not valid XML ({exc})") from exc
    if root.tag != "OpenDRIVE":
        raise MapError(f"{path} is not an OpenDRIVE file: root element is <{root.tag}>, expected <OpenDRIVE>")
    return text


def _lane_polyline(entry, step: float):
    """The lane's centreline from its start to its end, sampled densely in s.

    Returns (points (K, 2) [m] without repeated points (K = 1 for a zero-length lane), waypoints (K,) matching
    them, heading [rad] of the start). Sampling at most step / 2 apart (and at most 0.5 m) in s keeps the
    polyline within millimetres of the curve; nodes are then placed by arc length along it
    (builder.resample_polyline), so lanes offset to the outside of a curve, whose centreline is longer than their
    s range, get no gaps and no piles of nodes; folds of a lane offset inside a too tight curve are cut
    (builder.drop_cusps).
    """
    waypoints = [entry] + list(entry.next_until_lane_end(min(0.5, 0.5 * step)))
    points = np.array([_xy(w) for w in waypoints])
    keep = np.ones(len(points), dtype=bool)
    keep[1:] = np.hypot(*np.diff(points, axis=0).T) > 1e-6
    points, waypoints = points[keep], [w for w, k in zip(waypoints, keep) if k]
    if len(points) > 2:
        clean = drop_cusps(points)
        if len(clean) < len(points):
            index = {p: i for i, p in enumerate(map(tuple, points))}
            waypoints = [waypoints[index[p]] for p in map(tuple, clean)]
            points = clean
    return points, waypoints, -math.radians(entry.transform.rotation.yaw)


def _lane_changes(carla, drafts: list[LaneDraft], node_waypoints: list[list], lane_index: dict) -> LaneChangeRequests:
    """Lane-change requests from every node whose road marking allows it, to the same-direction neighbour lane.

    The neighbour lane is fixed within a lane section (asked once, at the lane's middle); the target is the node
    of that lane LANE_CHANGE_AHEAD_M ahead of the level one (lanes of one section share their s range, so node k of
    n is level with node k * m / n of m). A change that would end beyond the neighbour's end ends on its successor
when it has exactly one outside junctions (as carla's `waypoint.next` would), else it is left out.
    """
    driving = carla.LaneType.Driving
    allowed = {"left": (carla.LaneChange.Left, carla.LaneChange.Both),
               "right": (carla.LaneChange.Right, carla.LaneChange.Both)}
    changes = LaneChangeRequests()
    for lane_i, (draft, waypoints) in enumerate(zip(drafts, node_waypoints)):
        if draft.in_junction:
            continue
        middle = waypoints[len(waypoints) // 2]
        for side, neighbour in (("left", middle.get_left_lane()), ("right", middle.get_right_lane())):
            if neighbour is None or neighbour.lane_type != driving or neighbour.lane_id * middle.lane_id <= 0:
                continue
            target_lane = lane_index.get(_key(neighbour))
            if target_lane is None or drafts[target_lane].in_junction:
                continue
            nodes = np.flatnonzero([w.lane_change in allowed[side] for w in waypoints])
            target = drafts[target_lane]
            count = len(target.node_xy)
            spacing = lane_length(target) / count
            level = np.rint(nodes * count / len(waypoints) + LANE_CHANGE_AHEAD_M / max(spacing, 1e-9)).astype(np.int64)
            ok = level < count
            changes.extend(lane_i, nodes[ok], target_lane, target.node_xy[level[ok]])
            onward = [k for k in target.successors if not drafts[k].in_junction]
            if len(onward) == 1 and not ok.all():  # the change ends on the neighbour's successor lane
                after = drafts[onward[0]]
                beyond = level[~ok] - count
                fits = beyond < len(after.node_xy)
                changes.extend(lane_i, nodes[~ok][fits], onward[0], after.node_xy[beyond[fits]])
    return changes


def build_opendrive(path: str | Path, step: float = 1.0, name: str | None = None) -> RoadNetwork:
    """Lane graph of an OpenDRIVE file with nodes at most `step` [m] apart; name defaults to the file's stem."""
    import carla  # heavy import, only needed for .xodr maps

    path = Path(path).expanduser()
    text = read_xodr(path)
    try:
        cmap = carla.Map(path.stem, _GEOREFERENCE.sub(_CARLA_GEOREFERENCE, text, count=1))
        topology = cmap.get_topology()
    except RuntimeError as exc:
        raise MapError(f"carla could not parse {path}: {exc}") from exc

    driving = carla.LaneType.Driving
    starts: dict[tuple, object] = {}
    successors: dict[tuple, list[tuple]] = {}
    for entry, exit_ in topology:
        if entry.lane_type != driving:
            continue
        starts.setdefault(_key(entry), entry)
        if exit_.lane_type == driving:
            successors.setdefault(_key(entry), []).append(_key(exit_))
    if not starts:
        raise MapError(f"{path} has no driving lanes")

    keys = list(starts)
    lane_index = {key: i for i, key in enumerate(keys)}
    drafts: list[LaneDraft] = []
    node_waypoints: list[list] = []
    for key in keys:
        entry = starts[key]
        points, waypoints, start_heading = _lane_polyline(entry, step)
        if len(points) == 1:
            node_xy, node_heading, end_xy, node_wp = points, np.array([start_heading]), points[0].copy(), [0]
        else:
            node_xy, node_heading, end_xy = resample_polyline(points, step)
            arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))))
            node_wp = np.clip(np.searchsorted(arc, arc[-1] * np.arange(len(node_xy)) / len(node_xy)), 0, len(arc) - 1)
        node_waypoints.append([waypoints[i] for i in node_wp])
        drafts.append(
            LaneDraft(
                node_xy=node_xy,
                node_heading=node_heading,
                end_xy=end_xy,
                width=float(np.mean([w.lane_width for w in waypoints])),
                in_junction=bool(entry.is_junction),
                key=key,
                successors=sorted({lane_index[k] for k in successors.get(key, []) if k in lane_index}),
            )
        )

    changes = _lane_changes(carla, drafts, node_waypoints, lane_index)
    network = assemble(name or path.stem, drafts, changes, step)
    network.georef = read_georeference(path)
    return network
