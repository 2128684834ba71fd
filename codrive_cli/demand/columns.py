"""Trip-table schemas: which columns hold the pickup time, the two ends and the party size, and reading them.

Detected (case-insensitive), in this order of preference for the ends:
- geographic: NYC TLC yellow / green (`tpep_`/`lpep_pickup_datetime`, `pickup_longitude`, `pickup_latitude`,
  `dropoff_longitude`, `dropoff_latitude`, `passenger_count`; 2009-style `start_lon` ...), or generic
  `t, o_lon, o_lat, d_lon, d_lat`;
- projected, in the map's frame [m]: `t, ox, oy, dx, dy`;
- zone-based: `PULocationID`, `DOLocationID` (TLC from mid-2016, FHV), with a zone-centroid table.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from codrive_cli.demand.errors import TripTableError

# role -> accepted column names (lower case), most specific first
CANDIDATES: dict[str, tuple[str, ...]] = {
    "t": ("tpep_pickup_datetime", "lpep_pickup_datetime", "pickup_datetime", "trip_pickup_datetime",
          "t", "t_spawn", "time"),
    "t_end": ("tpep_dropoff_datetime", "lpep_dropoff_datetime", "dropoff_datetime", "trip_dropoff_datetime",
              "t_end", "t_dropoff"),
    "o_lon": ("pickup_longitude", "start_lon", "o_lon"),
    "o_lat": ("pickup_latitude", "start_lat", "o_lat"),
    "d_lon": ("dropoff_longitude", "end_lon", "d_lon"),
    "d_lat": ("dropoff_latitude", "end_lat", "d_lat"),
    "ox": ("ox",), "oy": ("oy",), "dx": ("dx",), "dy": ("dy",),
    "o_zone": ("pulocationid",), "d_zone": ("dolocationid",),
    "party": ("passenger_count",),
}
ENDS = {"geographic": ("o_lon", "o_lat", "d_lon", "d_lat"), "projected": ("ox", "oy", "dx", "dy"),
        "zones": ("o_zone", "d_zone")}
EXPECTED = ("TLC yellow/green (tpep_/lpep_pickup_datetime, pickup_/dropoff_longitude/latitude), "
            "zone-based (pickup time, PULocationID, DOLocationID), t,o_lon,o_lat,d_lon,d_lat, or t,ox,oy,dx,dy")


@dataclass(frozen=True)
class Layout:
    """The detected columns: kind (geographic / projected / zones), role -> column name, a schema label."""

    kind: str
    columns: dict[str, str]
    label: str


def _is_parquet(path: Path) -> bool:
    return path.suffix.lower() in (".parquet", ".pq")


def header(path: Path) -> list[str]:
    """Column names of a CSV or Parquet file; TripTableError when it cannot be read."""
    try:
        if _is_parquet(path):
            import pyarrow.parquet as pq

            return list(pq.read_schema(path).names)
        return list(pd.read_csv(path, nrows=0).columns)
    except Exception as exc:  # noqa: BLE001 - any failure to read is a bad input file
        raise TripTableError(path, f"cannot read: {exc}") from None


def detect(path: Path, names: list[str], overrides: dict[str, str]) -> Layout:
    """Which columns fill which role; TripTableError when no pickup time or no complete pair of ends is found."""
    lower = {name.lower().strip(): name for name in names}
    found = {role: next((lower[c] for c in cands if c in lower), None) for role, cands in CANDIDATES.items()}
    for role, name in overrides.items():
        if name not in names:
            raise TripTableError(path, f"column {name!r} given for {role!r} is not in the file (columns: {names})")
        found[role] = name
    kind = next((k for k, roles in ENDS.items() if all(found[r] for r in roles)), None)
    if found["t"] is None or kind is None:
        raise TripTableError(path, f"no usable columns (found {names}); expected {EXPECTED}")
    roles = ("t", "t_end", "party") + ENDS[kind]
    columns = {r: found[r] for r in roles if found[r] is not None}
    time_name = columns["t"].lower()
    label = {"tpep": "TLC yellow", "lpep": "TLC green"}.get(time_name[:4], "generic")
    return Layout(kind, columns, f"{label} {kind}")


def read_columns(path: Path, names: list[str]) -> pd.DataFrame:
    """The named columns of a trip table. CSV values come back as strings, parsed later, so that a bad value is
    a counted row rather than a failed read; a short row reads as missing values, fields past the header's are
    ignored (some TLC files end rows with extra commas)."""
    try:
        if _is_parquet(path):
            return pd.read_parquet(path, columns=names)
        return pd.read_csv(path, usecols=names, dtype=str)
    except Exception as exc:  # noqa: BLE001 - any failure to read is a bad input file
        raise TripTableError(path, f"cannot read: {exc}") from None


def read_zone_centroids(path: Path) -> tuple[pd.Series | None, tuple[pd.Series, pd.Series], bool]:
    """A zone table: id column, then (lon, lat) or (x, y). Returns (ids, (a, b), geographic)."""
    names = header(path)
    lower = {n.lower().strip(): n for n in names}
    ident = next((lower[c] for c in ("locationid", "zone_id", "zone", "id") if c in lower), None)
    pairs = (("lon", "lat", True), ("longitude", "latitude", True), ("x", "y", False))
    pair = next(((lower[a], lower[b], geo) for a, b, geo in pairs if a in lower and b in lower), None)
    if ident is None or pair is None:
        raise TripTableError(path, f"zone table needs an id (LocationID, zone_id, zone or id) and lon,lat or x,y "
                                   f"columns; found {names}")
    table = read_columns(path, [ident, pair[0], pair[1]])
    a = pd.to_numeric(table[pair[0]], errors="coerce")
    b = pd.to_numeric(table[pair[1]], errors="coerce")
    ids = pd.to_numeric(table[ident], errors="coerce")
    return ids, (a, b), pair[2]
