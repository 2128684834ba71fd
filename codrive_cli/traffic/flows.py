"""Background trips: when each background vehicle wants to enter, where from and where to, and whether it is
cooperative; and the check that the map has room for the flow.

Origins and destinations are lane nodes outside junctions in the largest strongly connected part of the road
graph (RoadNetwork.spawn_nodes), so every trip is routable. `generated` draws them with the gravity model of
`requests.model: generated` (demand/generated.py) over those nodes; `od` replays an origin-destination table as a
Poisson process per row, each end at a random lane node of its zone; `sumo` reads SUMO route files, each end at the
lane node nearest its edge position (traffic/sumo_routes.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from codrive_cli.demand.errors import RequestFileError
from codrive_cli.demand.generated import generated_schedule

ZONE_ID_COLUMNS = ("zone", "zone_id", "locationid", "id")
OD_COLUMNS = {"origin": ("origin", "from", "o", "origin_zone"),
              "destination": ("destination", "to", "d", "destination_zone"),
              "vehicles_per_hour": ("vehicles_per_hour", "vph", "flow", "veh_per_hour")}
FREE_FLOW_SHARE = 0.7   # a trip's mean speed as a share of the cruise speed, for the expected vehicles on the map
DETOUR_FACTOR = 1.3     # road distance over straight-line distance, for the same estimate
MOVING_SHARE = 0.5      # at most this share of the map's jam capacity may be in it and still move


class TrafficError(RequestFileError):
    """Background traffic that cannot be built: a bad OD or zone table, or a flow the map has no room for (the CLI
    exits 2 before any work)."""


@dataclass(frozen=True)
class BackgroundTrips:
    """Trips in departure order: t (T,) [s]; origin, destination (T,) lane node ids; cooperative (T,) bool."""

    t: np.ndarray
    origin: np.ndarray
    destination: np.ndarray
    cooperative: np.ndarray
    events: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.t)


@dataclass(frozen=True)
class LanePlaces:
    """Lane nodes standing in for stopping places, so the request generators draw over lanes."""

    network: object
    nodes: np.ndarray   # (P,) node ids
    xy: np.ndarray      # (P, 2) [m]


def lane_places(network) -> LanePlaces:
    nodes = np.asarray(network.spawn_nodes(), np.int64)
    return LanePlaces(network, nodes, network.node_xy[nodes])


def background_trips(cfg, timing, network, rng: np.random.Generator) -> BackgroundTrips:
    """The episode's background trips for `traffic` (traffic/options.py), seeded by rng."""
    places = lane_places(network)
    if len(places.nodes) < 2:
        raise TrafficError(f"traffic: map {network.name!r} has no two connected lane nodes outside junctions to "
                           "start and end background trips at")
    if cfg.model == "generated":
        try:
            schedule = generated_schedule(cfg.generated, timing, places, network, rng)
        except RequestFileError as exc:
            raise TrafficError(f"traffic.generated: {exc}") from None
        t = np.array([s.t_spawn for s in schedule.specs], float)
        tree = cKDTree(places.xy)
        origin = places.nodes[tree.query(np.array([s.origin for s in schedule.specs]).reshape(-1, 2))[1]]
        destination = places.nodes[tree.query(np.array([s.destination for s in schedule.specs]).reshape(-1, 2))[1]]
        events = [e["event"].replace("generated demand", "background traffic") for e in schedule.events]
    elif cfg.model == "sumo":
        from codrive_cli.traffic.sumo_routes import sumo_trips   # here: it imports this module

        t, origin, destination, events = sumo_trips(cfg.sumo, timing.duration_s, places, rng)
    else:
        t, origin, destination, events = od_trips(cfg.od, timing.duration_s, places, rng)
    cooperative = rng.random(len(t)) < cfg.cav_share
    events.append(f"background traffic: {len(t)} vehicles, {int(cooperative.sum())} of them cooperative "
                  f"(cav_share {cfg.cav_share:g})")
    return BackgroundTrips(t, origin, destination, cooperative, events)


# --- origin-destination tables ----------------------------------------------------------------------------------

def _column(table: pd.DataFrame, names: tuple[str, ...], path: Path, what: str) -> str:
    lower = {str(c).lower().strip(): c for c in table.columns}
    found = next((lower[n] for n in names if n in lower), None)
    if found is None:
        raise TrafficError(f"{path}: no {what} column (one of {', '.join(names)}); found {list(table.columns)}")
    return found


def _read(path: Path) -> pd.DataFrame:
    try:
        return pd.read_csv(path, dtype=str, skipinitialspace=True)
    except Exception as exc:  # noqa: BLE001 - any failure to read is a bad input file
        raise TrafficError(f"{path}: cannot be read as CSV ({exc})") from None


def read_zones(path: Path, network) -> dict[str, np.ndarray]:
    """Zone id -> centroid (2,) [m] in the map frame, from id plus lon,lat (through the map's georeference) or x,y.
    A row without a number where one belongs raises TrafficError naming the row (rows count from 2, the header
    being row 1)."""
    table = _read(path)
    ident = _column(table, ZONE_ID_COLUMNS, path, "zone id")
    lower = {str(c).lower().strip(): c for c in table.columns}
    geographic = "lon" in lower and "lat" in lower
    a, b = (lower["lon"], lower["lat"]) if geographic else (_column(table, ("x",), path, "x (or lon)"),
                                                            _column(table, ("y",), path, "y (or lat)"))
    values = table[[a, b]].apply(pd.to_numeric, errors="coerce").to_numpy(float)
    for row in np.flatnonzero(~np.isfinite(values).all(axis=1) | table[ident].isna().to_numpy()):
        raise TrafficError(f"{path}: row {row + 2}: zone {table[ident].iloc[row]!r} needs an id and numeric "
                           f"{a},{b}")
    if geographic:
        georef = getattr(network, "georef", None)
        if georef is None:
            raise TrafficError(f"{path}: lon/lat zones, but map {network.name!r} has no georeference: give x,y")
        x, y = georef.lonlat_to_xy(values[:, 0], values[:, 1])
        values = np.column_stack([x, y])
    ids = table[ident].str.strip().tolist()
    duplicate = next((i for i, z in enumerate(ids) if z in ids[:i]), None)
    if duplicate is not None:
        raise TrafficError(f"{path}: row {duplicate + 2}: zone {ids[duplicate]!r} is listed twice")
    return dict(zip(ids, values))


def od_trips(cfg, duration_s: float, places: LanePlaces, rng: np.random.Generator):
    """(t, origin nodes, destination nodes, events) from an OD table: each row a Poisson stream of its
    vehicles_per_hour over the episode. An unknown zone, a bad flow or a zone without lane nodes raises
    TrafficError naming the file and row."""
    zones = read_zones(cfg.zones, places.network)
    table = _read(cfg.table)
    cols = {key: _column(table, names, cfg.table, key) for key, names in OD_COLUMNS.items()}
    tree = cKDTree(places.xy)
    members: dict[str, np.ndarray] = {}
    times, origins, destinations = [], [], []
    for row, record in enumerate(table.to_dict("records")):
        where = f"{cfg.table}: row {row + 2}"
        ends = []
        for key in ("origin", "destination"):
            zone = str(record[cols[key]]).strip()
            if zone not in zones:
                raise TrafficError(f"{where}: {key} zone {zone!r} is not in the zone table {cfg.zones} "
                                   f"(zones: {', '.join(sorted(zones)[:10])}{', ...' if len(zones) > 10 else ''})")
            if zone not in members:
                members[zone] = np.asarray(tree.query_ball_point(zones[zone], cfg.zone_radius_m), np.int64)
                if not len(members[zone]):
                    raise TrafficError(f"{cfg.zones}: zone {zone!r} has no lane node within zone_radius_m="
                                       f"{cfg.zone_radius_m:g} m of its centroid on this map")
            ends.append(members[zone])
        flow = pd.to_numeric(pd.Series([record[cols["vehicles_per_hour"]]]), errors="coerce").iloc[0]
        if not (np.isfinite(flow) and flow >= 0):
            raise TrafficError(f"{where}: vehicles_per_hour {record[cols['vehicles_per_hour']]!r} is not a "
                               "number >= 0")
        n = rng.poisson(flow * duration_s / 3600.0)
        times.append(rng.uniform(0.0, duration_s, n))
        origins.append(places.nodes[ends[0][rng.integers(0, len(ends[0]), n)]])
        destinations.append(places.nodes[ends[1][rng.integers(0, len(ends[1]), n)]])
    t = np.concatenate(times) if times else np.zeros(0)
    order = np.argsort(t, kind="stable")
    o = np.concatenate(origins).astype(np.int64) if origins else np.zeros(0, np.int64)
    d = np.concatenate(destinations).astype(np.int64) if destinations else np.zeros(0, np.int64)
    keep = o[order] != d[order]
    events = [f"background traffic: OD table {cfg.table}, {len(table)} rows, {len(zones)} zones, "
              f"{int(keep.sum())} vehicles"]
    return t[order][keep], o[order][keep], d[order][keep], events


# --- room ---------------------------------------------------------------------------------------------------------

def expected_on_map(trips: BackgroundTrips, network, duration_s: float, cruise_speed: float) -> float:
    """Mean number of background vehicles in the network [vehicles]: the flow times a trip's expected duration
    (straight-line length x DETOUR_FACTOR at FREE_FLOW_SHARE of the cruise speed)."""
    if not len(trips) or duration_s <= 0:
        return 0.0
    length = np.hypot(*(network.node_xy[trips.origin] - network.node_xy[trips.destination]).T) * DETOUR_FACTOR
    return len(trips) / duration_s * float(length.mean()) / (FREE_FLOW_SHARE * cruise_speed)


def _flow_field(cfg) -> str:
    """The field that sets the background flow's size, for messages."""
    if cfg.model == "generated":
        return "traffic.generated.trips_per_hour"
    if cfg.model == "sumo":
        return f"traffic.sumo.routes ({', '.join(str(p) for p in cfg.sumo.files)})"
    return f"traffic.od.table ({cfg.od.table})"


def pool_size(cfg, trips: BackgroundTrips, network, duration_s: float, taxis: int, vehicle) -> int:
    """How many background vehicles may be on the map at once (traffic.max_vehicles, or three times the expected
    number, and at least 10). Raises TrafficError, naming the field, when the map has no room for them beside the
    taxis: more than MOVING_SHARE of its lanes' jam capacity (lane length / (body length + min_gap_m))."""
    expected = expected_on_map(trips, network, duration_s, vehicle.v_ref)
    size = cfg.max_vehicles if cfg.max_vehicles is not None else max(10, int(math.ceil(3.0 * expected)))
    lane_m = float(network.total_lane_length_m)
    jam = lane_m / (vehicle.length + cfg.drivers.min_gap_m)
    room = MOVING_SHARE * jam - taxis
    field_name = "traffic.max_vehicles" if cfg.max_vehicles is not None else _flow_field(cfg)
    need = cfg.max_vehicles if cfg.max_vehicles is not None else expected
    if need > room:
        raise TrafficError(f"{field_name}: map {network.name!r} has no room for the background flow: "
                           f"{need:.0f} background vehicles {'allowed' if cfg.max_vehicles else 'expected'} on it "
                           f"at once beside {taxis} taxis, but its {lane_m / 1e3:.1f} lane-km hold "
                           f"{jam:.0f} vehicles at jam density and at most {MOVING_SHARE:.0%} of that can move")
    return int(min(size, max(room, 1)))
