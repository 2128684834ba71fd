"""OpenDRIVE (.xodr) maps through the `carla` wheel, offline (no simulator server).

`carla.Map(name, xodr_text)` parses the file; `get_topology()` lists (lane start, successor lane start)
pairs of driving lanes. CARLA's frame is left-handed (y_carla = -y_xodr); we convert back to the file's own
right-handed frame (x, y as in the .xodr; heading = -yaw_carla), so every view draws right-hand traffic on the
right and coordinates match other OpenDRIVE tools. Negate y to get CARLA coordinates.
Lane changes follow the waypoint's `lane_change` flag (from the lane markings) and only go to a
Driving lane of the same direction, outside junctions.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from codrive_cli.roads.builder import LANE_CHANGE_AHEAD_M, LaneChangeRequests, LaneDraft, assemble
from codrive_cli.roads.georef import read_georeference
from codrive_cli.roads.network import MapError, RoadNetwork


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


def _sample_lane(entry, lane_end, key, step: float) -> list:
    """Waypoints from the lane start, equidistant in s, with centreline gaps <= step (lane end excluded).

    s runs along the road's reference line; on a lane offset to the outside of a curve the centreline is
    longer than the s range, so the count grows until the largest gap fits.
    """
    length = abs(lane_end.s - entry.s)
    count = max(1, math.ceil(length / step - 1e-9))
    for _ in range(4):
        waypoints = [entry]
        for k in range(1, count):
            ahead = [w for w in entry.next(k * length / count) if _key(w) == key]
            if ahead:
                waypoints.append(ahead[0])
        xy = np.array([_xy(w) for w in waypoints + [lane_end]])
        largest_gap = np.hypot(*np.diff(xy, axis=0).T).max()
        if largest_gap <= step:
            break
        count = math.ceil(count * largest_gap / (0.98 * step))
    return waypoints


def build_opendrive(path: str | Path, step: float = 1.0) -> RoadNetwork:
    """Lane graph of an OpenDRIVE file with nodes at most `step` [m] apart."""
    import carla  # heavy import, only needed for .xodr maps

    path = Path(path).expanduser()
    text = read_xodr(path)
    try:
        cmap = carla.Map(path.stem, text)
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
        lane_end = entry.next_until_lane_end(step)[-1]
        waypoints = _sample_lane(entry, lane_end, key, step)
        node_waypoints.append(waypoints)
        drafts.append(
            LaneDraft(
                node_xy=np.array([_xy(w) for w in waypoints]),
                node_heading=-np.radians([w.transform.rotation.yaw for w in waypoints]),
                end_xy=np.array(_xy(lane_end)),
                width=float(np.mean([w.lane_width for w in waypoints])),
                in_junction=bool(entry.is_junction),
                key=key,
                successors=sorted({lane_index[k] for k in successors.get(key, []) if k in lane_index}),
            )
        )

    changes = LaneChangeRequests()
    allow_left = (carla.LaneChange.Left, carla.LaneChange.Both)
    allow_right = (carla.LaneChange.Right, carla.LaneChange.Both)
    for lane_i, (draft, waypoints) in enumerate(zip(drafts, node_waypoints)):
        if draft.in_junction:
            continue
        for node_i, wp in enumerate(waypoints):
            for allowed, neighbour_of in ((allow_left, wp.get_left_lane), (allow_right, wp.get_right_lane)):
                if wp.lane_change not in allowed:
                    continue
                neighbour = neighbour_of()
                if neighbour is None or neighbour.lane_type != driving or neighbour.lane_id * wp.lane_id <= 0:
                    continue
                for target in neighbour.next(LANE_CHANGE_AHEAD_M)[:1]:
                    target_lane = lane_index.get(_key(target))
                    if target_lane is not None and not target.is_junction:
                        changes.add(lane_i, node_i, target_lane, _xy(target))
    network = assemble(path.stem, drafts, changes, step)
    network.georef = read_georeference(path)
    return network
