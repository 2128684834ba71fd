"""Trip-table replay (`requests.model: trips`, and the older `model: csv`): rows -> requests at stopping places.

Pipeline: read the detected columns -> parse (a bad row is counted and dropped, never a crash) -> time window ->
to the map frame (geographic points through the network's georeference) -> snap both ends to stopping places
within snap_radius_m, routable by construction -> sample -> scale -> drop what spawns after the episode.
Skip reasons: missing_value, unparseable, reversed_time, unknown_zone, off_map, no_stop_nearby,
unroutable, same_stop.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from codrive_cli.demand.columns import detect, header, read_columns, read_zone_centroids
from codrive_cli.demand.errors import TripTableError
from codrive_cli.demand.options import TripTable
from codrive_cli.demand.schedule import Schedule, Skips, specs_from_arrays
from codrive_cli.demand.snapping import SnapIndex


def _numbers(col: pd.Series) -> tuple[np.ndarray, np.ndarray]:
    """(values (n,) float, NaN where unparseable or missing; missing (n,) bool: empty in the file)."""
    missing = col.isna().to_numpy()
    values = pd.to_numeric(col, errors="coerce").to_numpy(dtype=float, na_value=np.nan)
    return values, missing


def _times(col: pd.Series) -> tuple[np.ndarray, np.ndarray, bool]:
    """Times as float: seconds, or datetimes as epoch seconds. Returns (values, missing, is_datetime)."""
    missing = col.isna().to_numpy()
    if pd.api.types.is_datetime64_any_dtype(col):
        stamps = col.dt.tz_convert(None) if getattr(col.dt, "tz", None) is not None else col
        return _epoch(stamps), missing, True
    if pd.api.types.is_numeric_dtype(col):
        return col.to_numpy(dtype=float, na_value=np.nan), missing, False
    numbers = pd.to_numeric(col, errors="coerce")
    if 2 * numbers.notna().sum() < (~missing).sum():   # mostly not numbers: datetimes
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)   # "could not infer format": parsed one by one
            stamps = pd.to_datetime(col, errors="coerce")
        return _epoch(stamps), missing, True
    return numbers.to_numpy(dtype=float, na_value=np.nan), missing, False


def _epoch(stamps: pd.Series) -> np.ndarray:
    """Datetimes -> seconds since 1970 as float (NaN for NaT), whatever the unit."""
    ns = stamps.astype("datetime64[ns]").to_numpy().astype("int64").astype(float)
    ns[stamps.isna().to_numpy()] = np.nan
    return ns / 1e9


def _bound(value, is_datetime: bool, name: str, path: Path) -> float | None:
    """A window bound in the table's time kind, as float seconds."""
    if value is None:
        return None
    if is_datetime:
        if not isinstance(value, str):
            raise TripTableError(path, f"{name}={value!r} is seconds but the table's times are datetimes: give a "
                                       "datetime such as '2015-01-15 08:00'")
        try:
            return pd.Timestamp(value).tz_localize(None).value / 1e9
        except (ValueError, TypeError) as exc:
            raise TripTableError(path, f"{name}={value!r} is not a datetime: {exc}") from None
    if isinstance(value, str):
        raise TripTableError(path, f"{name}={value!r} is a datetime but the table's times are seconds")
    return float(value)


def _zone_points(cfg: TripTable, zone_ids: dict[str, np.ndarray], network, path: Path):
    """Zone ids -> centroid points in the map frame [m]; unknown ids are counted."""
    if cfg.zones is None:
        raise TripTableError(path, "zone-based table (PULocationID/DOLocationID) needs requests.trips.zones: "
                                   "a zone-centroid table")
    ids, (a, b), geographic = read_zone_centroids(cfg.zones.path)
    if geographic:
        a, b = _to_map(network, a.to_numpy(float), b.to_numpy(float), cfg.zones.path)
    lookup = pd.DataFrame({"x": np.asarray(a, float), "y": np.asarray(b, float)}, index=ids.to_numpy())
    lookup = lookup[~lookup.index.isna()]
    lookup = lookup[~lookup.index.duplicated()]
    out = []
    for end in ("o_zone", "d_zone"):
        found = lookup.reindex(zone_ids[end])
        out.append(found.to_numpy(float))
    unknown = np.isnan(out[0]).any(axis=1) | np.isnan(out[1]).any(axis=1)
    return out[0], out[1], unknown


def _to_map(network, lon: np.ndarray, lat: np.ndarray, path: Path) -> tuple[np.ndarray, np.ndarray]:
    georef = getattr(network, "georef", None)
    if georef is None:
        raise TripTableError(path, f"has geographic (lon/lat) columns, but map {network.name!r} has no "
                                   "georeference: use an OSM import (`codrive map import`, or map: osm:...) or "
                                   "projected columns t,ox,oy,dx,dy")
    with np.errstate(all="ignore"):
        x, y = georef.lonlat_to_xy(lon, lat)
    return np.asarray(x, float), np.asarray(y, float)


def _parse(cfg: TripTable, path: Path, network, skips: Skips):
    """Rows -> (t [s epoch or table seconds], origin (n, 2), dest (n, 2), party (n,), is_datetime) of valid rows."""
    layout = detect(path, header(path), cfg.columns)
    cols = layout.columns
    table = read_columns(path, sorted(set(cols.values())))
    n = len(table)
    t, t_missing, is_datetime = _times(table[cols["t"]])
    missing, bad = t_missing.copy(), np.isnan(t) & ~t_missing
    ends = {}
    for role in ("o_lon", "o_lat", "d_lon", "d_lat", "ox", "oy", "dx", "dy", "o_zone", "d_zone"):
        if role in cols:
            ends[role], miss = _numbers(table[cols[role]])
            missing |= miss
            bad |= np.isnan(ends[role]) & ~miss
    keep = skips.drop("missing_value", missing)
    keep &= skips.drop("unparseable", keep & bad)
    if "t_end" in cols:
        t_end, _, end_is_datetime = _times(table[cols["t_end"]])
        if end_is_datetime == is_datetime:
            keep &= skips.drop("reversed_time", keep & (t_end < t))
    party = np.ones(n, np.int64)
    if "party" in cols:
        count, _ = _numbers(table[cols["party"]])
        party = np.where(np.isfinite(count) & (count >= 1), np.round(count), 1).astype(np.int64)  # TLC has 0s
    if layout.kind == "geographic":
        ox, oy = _to_map(network, ends["o_lon"], ends["o_lat"], path)
        dx, dy = _to_map(network, ends["d_lon"], ends["d_lat"], path)
        origin, dest = np.column_stack((ox, oy)), np.column_stack((dx, dy))
    elif layout.kind == "projected":
        origin = np.column_stack((ends["ox"], ends["oy"]))
        dest = np.column_stack((ends["dx"], ends["dy"]))
    else:
        origin, dest, unknown = _zone_points(cfg, ends, network, path)
        keep &= skips.drop("unknown_zone", keep & unknown)
    return layout, n, t[keep], origin[keep], dest[keep], party[keep], is_datetime


def trips_schedule(cfg: TripTable, timing, places, network, rng: np.random.Generator) -> Schedule:
    """Requests replayed from a trip table (see the module docstring); bad rows are counted in Schedule.skipped."""
    path = Path(cfg.path)
    skips = Skips()
    layout, n_rows, t, origin, dest, party, is_datetime = _parse(cfg, path, network, skips)
    events = [f"trip table {path.name}: {layout.label} schema, {n_rows} rows"]
    start = _bound(cfg.start, is_datetime, "start", path)
    end = _bound(cfg.end, is_datetime, "end", path)
    if start is None:
        start = float(t.min()) if is_datetime and t.size else 0.0
    window = (t >= start) & (t < end if end is not None else True)
    if (~window).any():
        events.append(f"{int((~window).sum())} trips outside the time window")
    t, origin, dest, party = t[window], origin[window], dest[window], party[window]
    t_sim = (t - start) * cfg.time_scale

    index = SnapIndex.build(places, network)
    keep, o, d = index.snap_trips(origin, dest, cfg.snap_radius_m, skips)
    t_sim, o, d, party = t_sim[keep], o[keep], d[keep], party[keep]

    if cfg.sample < 1.0:
        chosen = rng.random(len(t_sim)) < cfg.sample
        t_sim, o, d, party = t_sim[chosen], o[chosen], d[chosen], party[chosen]
    if cfg.scale != 1.0:
        whole, frac = math.floor(cfg.scale), cfg.scale - math.floor(cfg.scale)
        copies = whole + (rng.random(len(t_sim)) < frac)
        rows = np.repeat(np.arange(len(t_sim)), copies)
        first = np.r_[True, rows[1:] != rows[:-1]] if rows.size else np.zeros(0, bool)
        jitter = np.where(first, 0.0, rng.uniform(0.0, cfg.scale_jitter_s, rows.size))
        t_sim, o, d, party = t_sim[rows] + jitter, o[rows], d[rows], party[rows]
        events.append(f"demand scaled x{cfg.scale:g}: {len(t_sim)} trips")
    late = t_sim > timing.duration_s
    if late.any():
        events.append(f"{int(late.sum())} trips spawn after duration_s={timing.duration_s:g} and are left out")
    t_sim, o, d, party = t_sim[~late], o[~late], d[~late], party[~late]
    return _finish(t_sim, o, d, party, places, skips, events)


def _finish(t_sim, o, d, party, places, skips: Skips, events: list[str]) -> Schedule:
    skipped = skips.as_dict()
    if skipped:
        events.append("skipped rows: " + ", ".join(f"{reason} {count}" for reason, count in skipped.items()))
    events.append(f"{len(t_sim)} requests scheduled")
    specs = specs_from_arrays(t_sim, places.xy[o], places.xy[d], party)
    return Schedule(specs, skipped, [{"t": 0.0, "event": text} for text in events])


def csv_schedule(path, timing, places, network) -> Schedule:
    """The older `model: csv`: a trip table in any detected schema, snapped to the nearest stopping place
    however far; rows with missing or bad values are counted and skipped."""
    cfg = TripTable(path=Path(path), snap_radius_m=math.inf)
    return trips_schedule(cfg, timing, places, network, np.random.default_rng(0))


def check_csv(path):
    """Strict check of a hand-written `model: csv` file at scenario load, returning path when it is good.

    Raises ValueError naming the first bad row (spreadsheet numbering: the header is row 1) and the reason.
    Missing files are left to the schema. Trip tables (`model: trips`) are not checked this way: their bad rows
    are counted and skipped.
    """
    if path is None or not Path(path).is_file():
        return path
    try:
        _check_rows(Path(path))
    except TripTableError as exc:
        raise ValueError(f"{exc.reason} (in {exc.path})") from None
    return path


def _check_rows(path: Path) -> None:
    layout = detect(path, header(path), {})
    cols = layout.columns
    try:
        table = pd.read_csv(path, usecols=sorted(set(cols.values())), dtype=str)
    except Exception as exc:  # noqa: BLE001 - a malformed line is named by pandas ("line 3")
        raise TripTableError(path, f"cannot read: {exc}") from None
    required = [cols[r] for r in ("t", "o_lon", "o_lat", "d_lon", "d_lat", "ox", "oy", "dx", "dy") if r in cols]
    missing = table[required].isna().to_numpy()
    numeric = np.column_stack([pd.to_numeric(table[c], errors="coerce").notna().to_numpy() for c in required])
    numeric[:, 0] = ~np.isnan(_times(table[cols["t"]])[0])  # seconds or datetimes
    bad = np.flatnonzero(missing.any(axis=1) | ~numeric.all(axis=1))
    if bad.size:
        i = int(bad[0])
        empty = [c for c, m in zip(required, missing[i]) if m]
        wrong = [c for c, ok, m in zip(required, numeric[i], missing[i]) if not ok and not m]
        reason = (f"{', '.join(empty)} missing or NaN" if empty else f"{', '.join(wrong)} not a number")
        more = f" ({bad.size} bad rows in all)" if bad.size > 1 else ""
        raise TripTableError(path, f"row {i + 2}: {reason}{more}")
