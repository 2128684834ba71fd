"""Background trips from SUMO route files (`traffic.model: sumo`): the `<vehicle>`, `<trip>` and `<flow>` elements
of one or more .rou.xml files, with the .net.xml they refer to (read with the standard library's ElementTree).

Each passenger car (a vType of PASSENGER_CLASSES; no type is SUMO's default passenger car) makes one trip. It
departs at `depart` [s, or h:m:s]; a flow's vehicles from `begin` to `end` equally spaced at `vehsPerHour`, `period`
or `number`, or drawn with the seeded rng at `probability` per second or `period="exp(rate)"`. It starts on its first
edge at departPos and ends on its last edge at arrivalPos, on lane departLane / arrivalLane (SUMO's index, 0 the
rightmost). As SUMO reads them, a position [m] counts from the lane's start, a negative one from its end; departPos
"base" (the default) is the vehicle's length, "random" and "random_free" are drawn on the lane, and "free", "last"
and "stop", which SUMO decides from the traffic at insertion, are taken as "base" (our insertion waits for room at
the origin instead); arrivalPos "max" (the default) is the lane's end, "center" its middle, "random" drawn. A lane
that SUMO picks by traffic ("first", the default, "free", "allowed", "best", "current") is the rightmost lane that
allows passenger cars; "random" draws one. vTypeDistribution and routeDistribution members are drawn per vehicle.

An end's point on its SUMO lane (positions scaled by the shape's length over the lane's length, as SUMO does) is
taken into our frame through lon/lat when the net has a projection (`<location projParameter>` and netOffset) and
our map is georeferenced; otherwise the two frames are taken to coincide, as they do for a net from `codrive map
export`. It then snaps to the nearest of our lane nodes outside junctions (flows.lane_places) whose heading is within
SNAP_HEADING_DEG of the SUMO lane's there, at most traffic.sumo.snap_radius_m away. Our A* chooses the path between
the two ends, as for the other sources: a route's intermediate edges and a trip's `via` are checked against the net
but not followed.

Not read: persons and containers (counted), stops, TAZ, junction and xy ends (fromTaz, fromJunction, fromXY, ...),
`<include>`. Vehicles of other classes (pedestrians, bicycles, buses, trucks, rail, ...) are skipped and counted in
one event; vehicles departing at or after the episode's end are dropped (a flow stops there). A bad file (an unknown
edge, route or type, a malformed number, a flow without a rate, depart="triggered") raises TrafficError naming the
file, the element's id and the attribute.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from codrive_cli.roads.georef import Georeference
from codrive_cli.traffic.flows import LanePlaces, TrafficError

PASSENGER_CLASSES = frozenset({"passenger", "private", "taxi", "hov", "evehicle", "vip", "emergency", "authority",
                               "army"})
BUILTIN_TYPES = {"DEFAULT_VEHTYPE": "passenger", "DEFAULT_TAXITYPE": "taxi", "DEFAULT_PEDTYPE": "pedestrian",
                 "DEFAULT_BIKETYPE": "bicycle", "DEFAULT_RAILTYPE": "rail", "DEFAULT_CONTAINERTYPE": "ignoring"}
DEFAULT_LENGTH_M = 5.0       # SUMO's passenger car: departPos "base" puts its back at the lane's start
FLOW_END_S = 86400.0         # SUMO's end of a flow without one
SNAP_HEADING_DEG = 45.0      # our lane node's heading within this of the SUMO lane's at the point
NOT_VEHICLES = ("person", "personFlow", "container", "containerFlow")
UNSUPPORTED_DEPART = ("triggered", "containerTriggered", "split", "now")
DEPART_POSITIONS = ("base", "free", "last", "stop", "random", "random_free")
ARRIVAL_POSITIONS = ("max", "center", "random")
TRAFFIC_LANES = ("first", "free", "allowed", "best", "best_prob", "current")


@dataclass(frozen=True)
class SumoLane:
    """shape (K, 2) [m] in SUMO's frame, in driving direction; length [m] (positions count along it); cars: it
    allows passenger cars."""

    shape: np.ndarray
    length: float
    cars: bool


@dataclass(frozen=True)
class SumoNet:
    """edges: each normal edge's lanes by index (0 the rightmost); projection: SUMO's xy -> lon/lat, None when the
    net has none."""

    path: Path
    edges: dict[str, tuple[SumoLane, ...]]
    projection: Georeference | None


@dataclass
class _Definitions:
    """What vehicles refer to, over all the route files: vType id -> (vClass, length [m]), route id -> edges, and
    distributions: id -> (member ids, probabilities)."""

    types: dict[str, tuple[str, float]] = field(
        default_factory=lambda: {k: (c, DEFAULT_LENGTH_M) for k, c in BUILTIN_TYPES.items()})
    routes: dict[str, tuple[str, ...]] = field(default_factory=dict)
    type_choices: dict[str, tuple[list[str], np.ndarray]] = field(default_factory=dict)
    route_choices: dict[str, tuple[list[str], np.ndarray]] = field(default_factory=dict)


# --- numbers ------------------------------------------------------------------------------------------------------

def _number(text, where: str, attr: str, words: tuple[str, ...] = ()) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        value = math.nan
    if not math.isfinite(value):
        also = f" or one of {', '.join(words)}" if words else ""
        raise TrafficError(f"{where}: {attr}={text!r} is not a number{also}")
    return value


def _time(text, where: str, attr: str) -> float:
    """SUMO's time: seconds, or [[d:]h:]m:s."""
    parts = str(text).split(":")
    if len(parts) > 4:
        raise TrafficError(f"{where}: {attr}={text!r} is not a time [s or h:m:s]")
    value = sum(_number(p, where, attr) * w for p, w in zip(reversed(parts), (1, 60, 3600, 86400)))
    if value < 0:
        raise TrafficError(f"{where}: {attr}={text!r} is negative")
    return value


def _positive(elem, attr: str, where: str) -> float:
    value = _number(elem.get(attr), where, attr)
    if value <= 0:
        raise TrafficError(f"{where}: {attr}={elem.get(attr)!r} must be > 0")
    return value


# --- the network --------------------------------------------------------------------------------------------------

def _allows_cars(lane) -> bool:
    allow, disallow = lane.get("allow"), lane.get("disallow")
    if allow is not None:
        return bool({"passenger", "all"} & set(allow.split()))
    return disallow is None or not {"passenger", "all"} & set(disallow.split())


def _lane(elem, path: Path) -> SumoLane:
    where = f"{path}: lane {elem.get('id')!r}"
    try:
        shape = np.array([[float(v) for v in point.split(",")[:2]] for point in elem.get("shape", "").split()])
    except ValueError:
        raise TrafficError(f"{where}: shape={elem.get('shape')!r} is not a list of x,y points") from None
    if len(shape) < 2:
        raise TrafficError(f"{where}: shape has fewer than two points")
    keep = np.concatenate(([True], np.hypot(*np.diff(shape, axis=0).T) > 1e-9))   # no zero-length segments
    shape = shape[keep] if keep.sum() >= 2 else shape[[0, -1]]
    return SumoLane(shape, _number(elem.get("length"), where, "length"), _allows_cars(elem))


def _projection(location, path: Path) -> Georeference | None:
    proj = location.get("projParameter", "!")
    if proj.strip() in ("", "!"):
        return None
    parts = location.get("netOffset", "0,0").split(",")
    where = f"{path}: location"
    dx, dy = (_number(v, where, "netOffset") for v in (parts + ["0"])[:2])
    return Georeference(proj, -dx, -dy)   # SUMO's xy = projected + netOffset


def read_net(path: Path) -> SumoNet:
    """A .net.xml's normal edges (not internal, crossing or walking areas) and projection."""
    edges, projection = {}, None
    try:
        for _, elem in ET.iterparse(str(path)):
            if elem.tag == "location":
                projection = _projection(elem, path)
            elif elem.tag == "edge":
                if elem.get("function", "normal") == "normal":
                    lanes = sorted(elem.findall("lane"), key=lambda lane: int(lane.get("index", 0)))
                    edges[elem.get("id")] = tuple(_lane(lane, path) for lane in lanes)
                elem.clear()
            elif elem.tag in ("junction", "connection"):
                elem.clear()   # large nets: keep only what is read
    except (ET.ParseError, OSError, ValueError) as exc:
        raise TrafficError(f"{path}: cannot be read as a SUMO network ({exc})") from None
    if not edges:
        raise TrafficError(f"{path}: has no edges: not a SUMO network (.net.xml)")
    return SumoNet(Path(path), edges, projection)


def _point(lane: SumoLane, pos: float) -> tuple[float, float, float]:
    """(x, y, heading [rad]) at pos [m] along the lane, SUMO's frame."""
    seg = np.diff(lane.shape, axis=0)
    s = np.concatenate(([0.0], np.cumsum(np.hypot(*seg.T))))
    at = pos * s[-1] / lane.length if lane.length > 0 else 0.0
    k = int(np.clip(np.searchsorted(s, at, side="right") - 1, 0, len(seg) - 1))
    x, y = lane.shape[k] + seg[k] * (at - s[k]) / (s[k + 1] - s[k])
    return float(x), float(y), math.atan2(seg[k, 1], seg[k, 0])


# --- the route files ------------------------------------------------------------------------------------------------

def _read_xml(path: Path):
    try:
        return ET.parse(str(path)).getroot()
    except (ET.ParseError, OSError) as exc:
        raise TrafficError(f"{path}: cannot be read as a SUMO route file ({exc})") from None


def _edges(text, where: str, attr: str, net: SumoNet) -> tuple[str, ...]:
    edges = tuple(str(text or "").split())
    if not edges:
        raise TrafficError(f"{where}: {attr} names no edge")
    missing = next((e for e in edges if e not in net.edges), None)
    if missing is not None:
        raise TrafficError(f"{where}: {attr}: edge {missing!r} is not in the network {net.path}")
    return edges


def _distribution(elem, member: str, where: str) -> tuple[list[str], np.ndarray, list]:
    """A vTypeDistribution's / routeDistribution's member ids and probabilities: nested members with their
    `probability`, or the ids in vTypes / routes with `probabilities`."""
    nested = elem.findall(member)
    if nested:
        ids, weights = [m.get("id") for m in nested], [m.get("probability", "1") for m in nested]
    else:
        ids = elem.get(f"{member}s", "").split()
        weights = elem.get("probabilities", "").split() or ["1"] * len(ids)
    if not ids or len(weights) != len(ids):
        raise TrafficError(f"{where}: needs {member} members and one probability each")
    p = np.array([_number(w, where, "probability") for w in weights])
    if (p < 0).any() or p.sum() <= 0:
        raise TrafficError(f"{where}: probabilities must be >= 0, not all 0")
    return ids, p / p.sum(), nested


def _vtype(elem, where: str) -> tuple[str, float]:
    length = _number(elem.get("length"), where, "length") if elem.get("length") is not None else DEFAULT_LENGTH_M
    return elem.get("vClass", "passenger"), length


def _definitions(roots, net: SumoNet) -> _Definitions:
    found = _Definitions()
    for path, root in roots:
        for elem in root:
            where = f"{path}: {elem.tag} {elem.get('id')!r}"
            if elem.tag == "vType":
                found.types[elem.get("id")] = _vtype(elem, where)
            elif elem.tag == "route":
                found.routes[elem.get("id")] = _edges(elem.get("edges"), where, "edges", net)
            elif elem.tag in ("vTypeDistribution", "routeDistribution"):
                member = "vType" if elem.tag == "vTypeDistribution" else "route"
                ids, p, nested = _distribution(elem, member, where)
                for m in nested:
                    inner = f"{path}: {member} {m.get('id')!r}"
                    if member == "vType":
                        found.types[m.get("id")] = _vtype(m, inner)
                    else:
                        found.routes[m.get("id")] = _edges(m.get("edges"), inner, "edges", net)
                (found.type_choices if member == "vType" else found.route_choices)[elem.get("id")] = (ids, p)
    return found


def _routes(elem, found: _Definitions, where: str, net: SumoNet) -> tuple[list[tuple[str, ...]], np.ndarray]:
    """The element's possible edge lists and their probabilities (one, unless it names a routeDistribution)."""
    nested = elem.find("route")
    if nested is not None:
        return [_edges(nested.get("edges"), where, "route edges", net)], np.ones(1)
    name = elem.get("route")
    if name is not None:
        if name in found.routes:
            return [found.routes[name]], np.ones(1)
        if name in found.route_choices:
            ids, p = found.route_choices[name]
            missing = next((r for r in ids if r not in found.routes), None)
            if missing is not None:
                raise TrafficError(f"{where}: route {name!r}: member route {missing!r} is not defined")
            return [found.routes[r] for r in ids], p
        raise TrafficError(f"{where}: route={name!r} is not defined (no <route> or <routeDistribution> of that id)")
    if elem.get("from") is not None and elem.get("to") is not None:
        ends = _edges(elem.get("from"), where, "from", net), _edges(elem.get("to"), where, "to", net)
        if elem.get("via"):
            _edges(elem.get("via"), where, "via", net)
        return [ends[0] + ends[1]], np.ones(1)
    raise TrafficError(f"{where}: no route: give route, a nested <route edges> or from and to edges (fromTaz, "
                       "fromJunction, fromXY and stops are not read)")


def _departures(elem, where: str, duration_s: float, rng: np.random.Generator) -> np.ndarray:
    """Departure times [s]: a vehicle's or trip's depart; a flow's vehicles up to its end or the episode's."""
    if elem.tag != "flow":
        depart = elem.get("depart")
        if depart is None:
            raise TrafficError(f"{where}: no depart")
        if depart in UNSUPPORTED_DEPART:
            raise TrafficError(f"{where}: depart={depart!r} is not supported: a background vehicle departs at a "
                               "time [s]")
        return np.array([0.0 if depart == "begin" else _time(depart, where, "depart")])
    begin = _time(elem.get("begin", "0"), where, "begin")
    number = elem.get("number")
    count = int(_positive(elem, "number", where)) if number is not None else None
    rates = [a for a in ("vehsPerHour", "period", "probability") if elem.get(a) is not None]
    if len(rates) > 1:
        raise TrafficError(f"{where}: {' and '.join(rates)} together: a flow takes one of them")
    if not rates and count is None:
        raise TrafficError(f"{where}: a flow needs a rate: one of vehsPerHour, period, probability or number")
    end = (_time(elem.get("end"), where, "end") if elem.get("end") is not None
           else math.inf if rates and count is not None else FLOW_END_S)   # number and a rate: the number ends it
    if end < begin:
        raise TrafficError(f"{where}: end={elem.get('end')!r} is before begin={elem.get('begin', '0')!r}")
    stop = min(end, duration_s)
    limit = count if count is not None else math.inf
    if rates == ["probability"]:
        p = _number(elem.get("probability"), where, "probability")
        if not 0 < p <= 1:
            raise TrafficError(f"{where}: probability={elem.get('probability')!r} must be in (0, 1]")
        t = begin + np.flatnonzero(rng.random(max(0, math.ceil(stop - begin))) < p)
    elif rates == ["period"] and elem.get("period").strip().startswith("exp("):
        text = elem.get("period").strip()
        rate = _number(text[4:-1] if text.endswith(")") else None, where, "period exp(rate)")
        if rate <= 0:
            raise TrafficError(f"{where}: period={text!r}: the rate must be > 0")
        gaps = rng.exponential(1.0 / rate, max(1, math.ceil(2.0 * rate * max(stop - begin, 0.0) + 20)))
        t = begin + np.cumsum(gaps)
    else:
        period = (3600.0 / _positive(elem, "vehsPerHour", where) if rates == ["vehsPerHour"]
                  else _positive(elem, "period", where) if rates else (end - begin) / count)
        t = begin + period * np.arange(max(0, math.ceil((stop - begin) / period)))
    t = t[t < stop]
    return t[:limit] if math.isfinite(limit) else t


# --- trips ----------------------------------------------------------------------------------------------------------

def _lane_of(lanes: tuple[SumoLane, ...], value, edge: str, attr: str, where: str, rng) -> SumoLane:
    cars = [lane for lane in lanes if lane.cars]
    if not cars:
        raise TrafficError(f"{where}: edge {edge!r} has no lane for passenger cars")
    if value is None or value in TRAFFIC_LANES:
        return cars[0]
    if value == "random":
        return cars[int(rng.integers(len(cars)))]
    index = _number(value, where, attr, ("random", *TRAFFIC_LANES))
    if index != int(index) or not 0 <= index < len(lanes):
        raise TrafficError(f"{where}: {attr}={value!r}: edge {edge!r} has lanes 0 to {len(lanes) - 1}")
    if not lanes[int(index)].cars:
        raise TrafficError(f"{where}: {attr}={value!r}: that lane of edge {edge!r} does not allow passenger cars")
    return lanes[int(index)]


def _position(lane: SumoLane, value, edge: str, attr: str, length_m: float, where: str, rng) -> float:
    """departPos / arrivalPos on the lane [m] (module docstring)."""
    depart = attr == "departPos"
    value = value if value is not None else ("base" if depart else "max")
    if value in ("random", "random_free"):
        return float(rng.uniform(0.0, lane.length))
    if depart and value in DEPART_POSITIONS:
        return min(length_m, lane.length)
    if not depart and value in ARRIVAL_POSITIONS:
        return lane.length if value == "max" else 0.5 * lane.length
    pos = _number(value, where, attr, DEPART_POSITIONS if depart else ARRIVAL_POSITIONS)
    pos = pos + lane.length if pos < 0 else pos
    if not depart:
        return min(max(pos, 0.0), lane.length)   # SUMO arrives at the lane's end past it
    if not 0 <= pos <= lane.length:
        raise TrafficError(f"{where}: departPos={value!r} lies off edge {edge!r} ({lane.length:.1f} m)")
    return pos


def _to_map(xyh: np.ndarray, net: SumoNet, network) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) SUMO x, y, heading -> our xy (N, 2) [m] and heading (N,) [rad], through lon/lat where both frames
    are georeferenced (a point 1 m ahead gives the heading)."""
    xy, heading = xyh[:, :2], xyh[:, 2]
    if net.projection is None or network.georef is None or not len(xy):
        return xy, heading
    points = np.vstack([xy, xy + np.column_stack([np.cos(heading), np.sin(heading)])])
    try:
        lon, lat = net.projection.xy_to_lonlat(points[:, 0], points[:, 1])
    except Exception as exc:  # noqa: BLE001 - pyproj raises several types for an unusable projection
        raise TrafficError(f"{net.path}: location projParameter={net.projection.proj!r} is unusable ({exc})") from None
    mapped = np.column_stack(network.georef.lonlat_to_xy(lon, lat))
    ahead = mapped[len(xy):] - mapped[:len(xy)]
    return mapped[:len(xy)], np.arctan2(ahead[:, 1], ahead[:, 0])


def _snap(xy: np.ndarray, heading: np.ndarray, names: list[str], places: LanePlaces, radius_m: float) -> np.ndarray:
    """Our nearest lane node (ids) to each point whose heading agrees within SNAP_HEADING_DEG, within radius_m."""
    keys, inverse = np.unique(np.round(np.column_stack([xy, heading]), 6), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    tree = cKDTree(places.xy)
    node_heading = places.network.node_heading[places.nodes]
    chosen = np.empty(len(keys), np.int64)
    for k, near in enumerate(tree.query_ball_point(keys[:, :2], radius_m)):
        near = np.asarray(near, np.int64)
        near = near[np.cos(node_heading[near] - keys[k, 2]) >= math.cos(math.radians(SNAP_HEADING_DEG))]
        if not near.size:
            raise TrafficError(f"{names[int(np.argmax(inverse == k))]} at ({keys[k, 0]:.1f}, {keys[k, 1]:.1f}): no "
                               f"lane node of map {places.network.name!r} heading its way (within "
                               f"{SNAP_HEADING_DEG:g} deg) lies within traffic.sumo.snap_radius_m={radius_m:g} m")
        chosen[k] = places.nodes[near[np.argmin(np.hypot(*(places.xy[near] - keys[k, :2]).T))]]
    return chosen[inverse]


def sumo_trips(cfg, duration_s: float, places: LanePlaces, rng: np.random.Generator):
    """(t, origin nodes, destination nodes, events) from traffic.sumo (module docstring)."""
    net = read_net(cfg.net)
    roots = [(path, _read_xml(path)) for path in cfg.files]
    found = _definitions(roots, net)
    times, ends, names = [], [], []      # ends: (start x, y, heading, end x, y, heading) per vehicle
    skipped, late, elements = Counter(), 0, 0
    for path, root in roots:
        for elem in root:
            if elem.tag in NOT_VEHICLES:
                skipped[elem.tag] += 1
            if elem.tag not in ("vehicle", "trip", "flow"):
                continue
            elements += 1
            where = f"{path}: {elem.tag} {elem.get('id')!r}"
            routes, route_p = _routes(elem, found, where, net)
            departures = _departures(elem, where, duration_s, rng)
            late += int(elem.tag != "flow" and departures[0] >= duration_s)
            for t in departures[departures < duration_s]:
                type_id = elem.get("type", "DEFAULT_VEHTYPE")
                if type_id in found.type_choices:
                    ids, p = found.type_choices[type_id]
                    type_id = ids[int(rng.choice(len(ids), p=p))]
                if type_id not in found.types:
                    raise TrafficError(f"{where}: type={type_id!r} is not defined (no <vType> of that id)")
                vclass, length_m = found.types[type_id]
                if vclass not in PASSENGER_CLASSES:
                    skipped[vclass] += 1
                    continue
                edges = routes[int(rng.choice(len(routes), p=route_p))] if len(routes) > 1 else routes[0]
                point = []
                for edge, lane_attr, pos_attr in ((edges[0], "departLane", "departPos"),
                                                  (edges[-1], "arrivalLane", "arrivalPos")):
                    lane = _lane_of(net.edges[edge], elem.get(lane_attr), edge, lane_attr, where, rng)
                    point += _point(lane, _position(lane, elem.get(pos_attr), edge, pos_attr, length_m, where, rng))
                times.append(t)
                ends.append(point)
                names.append(where)
    ends = np.asarray(ends, float).reshape(-1, 6)
    origin = _snap(*_to_map(ends[:, :3], net, places.network), [f"{n}: its start" for n in names], places,
                   cfg.snap_radius_m)
    destination = _snap(*_to_map(ends[:, 3:], net, places.network), [f"{n}: its end" for n in names], places,
                        cfg.snap_radius_m)
    t = np.asarray(times, float)
    order = np.argsort(t, kind="stable")
    keep = origin[order] != destination[order]
    events = [f"background traffic: SUMO routes {', '.join(str(p) for p in cfg.files)} on {cfg.net}: "
              f"{int(keep.sum())} vehicles from {elements} vehicle, trip and flow elements"
              + (f", {int((~keep).sum())} starting and ending at one lane node left out" if (~keep).any() else "")
              + (f", {late} departing after the episode's {duration_s:g} s dropped (flows stop there)" if late else "")]
    if skipped:
        events.append(f"background traffic: SUMO routes: {sum(skipped.values())} not passenger cars skipped ("
                      + ", ".join(f"{n} {kind}" for kind, n in sorted(skipped.items())) + ")")
    return t[order][keep], origin[order][keep], destination[order][keep], events
