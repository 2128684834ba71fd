"""The demand's options models, composed by the scenario schema: `requests.trips` (trip tables) and
`requests.generated`.

A trip table's times are seconds (numeric columns) or datetimes (TLC tables); `start`/`end` take the same
kind. Simulated time t_sim = (t - start) * time_scale. Geographic columns (lon/lat) need a map with a
georeference (an OSM import); projected columns (ox, oy, dx, dy) are in the map's own frame [m].
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

# Column roles a trip table can fill (see columns.py for the names detected per schema).
COLUMN_ROLES = ("t", "t_end", "o_lon", "o_lat", "d_lon", "d_lat", "ox", "oy", "dx", "dy", "o_zone", "d_zone",
                "party")


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


def _or_path_string(core_schema, handler) -> dict:
    """JSON Schema of a model that a bare path string also gives (`trips: t.csv` for `trips: {path: t.csv}`)."""
    return {"anyOf": [{"type": "string", "format": "path", "description": "shorthand for {path: ...}"},
                      handler.resolve_ref_schema(handler(core_schema))]}


class ZoneCentroids(_Frozen):
    """A zone table for zone-based trip tables (TLC PULocationID/DOLocationID): one row per zone.

    Columns: an id (`LocationID`, `zone`, `zone_id` or `id`) and either `lon, lat` (or `longitude, latitude`)
    or `x, y` [m] in the map's frame.
    """

    path: Path = Field(description="CSV zone table")

    @classmethod
    def __get_pydantic_json_schema__(cls, core_schema, handler):
        return _or_path_string(core_schema, handler)   # TripTable takes `zones: PATH`

    @field_validator("path")
    @classmethod
    def _exists(cls, value: Path) -> Path:
        if not value.is_file():
            raise ValueError(f"zone centroid file not found: {value}")
        return value


class TripTable(_Frozen):
    """Replay of a trip table (CSV or Parquet). A bare path is shorthand for `{path: PATH}`."""

    path: Path = Field(description="CSV or Parquet trip table")
    start: float | str | None = Field(None, description="window start: seconds [s], or a datetime for TLC tables; "
                                                        "default the earliest pickup (datetimes) or 0 (seconds)")
    end: float | str | None = Field(None, description="window end (exclusive), same kind as start [s]; default none")
    time_scale: float = Field(1.0, gt=0, description="t_sim = (t - start) * time_scale [-]; 0.1 plays 10x faster")
    sample: float = Field(1.0, gt=0, le=1, description="keep each trip with this probability [-] (seeded)")
    scale: float = Field(1.0, gt=0, le=100, description="demand x k [-]: each trip copied floor(k) times, plus once "
                                                        "more with probability frac(k) (seeded)")
    scale_jitter_s: float = Field(60.0, ge=0, description="copies made by `scale` spawn up to this much later [s]")
    snap_radius_m: float = Field(50.0, gt=0, description="points farther than this from any driving lane are off "
                                                         "the map [m]")
    zones: ZoneCentroids | None = Field(None, description="zone centroids, required for zone-based tables")
    columns: dict[str, str] = Field(default_factory=dict, description="role -> column name, overriding detection; "
                                                                      f"roles: {', '.join(COLUMN_ROLES)}")

    @classmethod
    def __get_pydantic_json_schema__(cls, core_schema, handler):
        return _or_path_string(core_schema, handler)

    @model_validator(mode="before")
    @classmethod
    def _path_shorthand(cls, value):
        if isinstance(value, (str, Path)):
            return {"path": value}
        if isinstance(value, dict) and isinstance(value.get("zones"), (str, Path)):
            return {**value, "zones": {"path": value["zones"]}}
        return value

    @field_validator("path")
    @classmethod
    def _exists(cls, value: Path) -> Path:
        if not value.is_file():
            raise ValueError(f"trip table not found: {value}")
        return value

    @field_validator("columns")
    @classmethod
    def _known_roles(cls, value: dict[str, str]) -> dict[str, str]:
        unknown = sorted(set(value) - set(COLUMN_ROLES))
        if unknown:
            raise ValueError(f"unknown column roles {unknown}; known: {', '.join(COLUMN_ROLES)}")
        return value

    @model_validator(mode="after")
    def _window_kinds(self) -> "TripTable":
        if self.start is not None and self.end is not None and type(self.start) is not type(self.end):
            if not (isinstance(self.start, (int, float)) and isinstance(self.end, (int, float))):
                raise ValueError("start and end must both be seconds or both be datetimes")
        return self

    @model_validator(mode="after")
    def _usable_columns(self) -> "TripTable":
        """Reads only the header, so an unusable table fails at load, before any work."""
        from codrive_cli.demand.columns import detect, header
        from codrive_cli.demand.errors import TripTableError

        try:
            layout = detect(self.path, header(self.path), self.columns)
        except TripTableError as exc:
            raise ValueError(exc.reason) from None
        if layout.kind == "zones" and self.zones is None:
            raise ValueError("a zone-based table (PULocationID/DOLocationID) needs zones: a zone-centroid table")
        return self


# Relative trips per hour of a weekday, hours 0..23 (a typical two-peak urban taxi curve, morning and evening).
WEEKDAY_PROFILE = (0.45, 0.30, 0.22, 0.18, 0.20, 0.35, 0.70, 1.15, 1.40, 1.20, 1.05, 1.05,
                   1.10, 1.10, 1.15, 1.25, 1.40, 1.60, 1.65, 1.50, 1.30, 1.15, 0.95, 0.70)


class Hotspot(_Frozen):
    """A place that attracts trips: a Gaussian bump of attraction."""

    xy: tuple[float, float] = Field(description="centre [m], map frame")
    weight: float = Field(1.0, gt=0, description="relative attraction [-]")
    sigma_m: float = Field(400.0, gt=0, description="Gaussian radius [m]")


class GeneratedDemand(_Frozen):
    """City demand for maps without trip data: a Poisson process over time, a gravity model over cells.

    Rate(t) = trips_per_hour * w[hour of day at t], w the profile normalised to mean 1. Origins: cells drawn by
    their road mass (stopping places in the cell) times their hotspot attraction; destinations: cells drawn by
    mass x attraction x the trip-length density g(r) / r, so with uniform attraction the trip lengths follow the
    log-normal `trip_length_m` (median) and `trip_length_sigma`. Trips stay inside the largest strongly
    connected part of the road graph, so every trip is routable.
    """

    trips_per_hour: float = Field(600.0, gt=0, description="mean trips per hour over the day, whole map "
                                                            "[trips/h]")
    profile: Literal["weekday", "flat"] | tuple[float, ...] = Field(
        "weekday", description="relative trips per hour of day: a name or 24 weights (normalised to mean 1)")
    start_hour: float = Field(8.0, ge=0, lt=24, description="clock hour at t = 0 [h]")
    cell_m: float | None = Field(None, gt=0, description="gravity-model cell size [m]; default the map's "
                                                         "extent / 15, within 25..500 m")
    trip_length_m: float | None = Field(None, gt=0, description="median Euclidean trip length [m]; default "
                                                                "0.35 x the map's extent, at most 3 km")
    trip_length_sigma: float = Field(0.6, gt=0, description="log-normal shape of trip lengths [-]")
    min_trip_m: float | None = Field(None, ge=0, description="shorter trips are not generated [m]; default "
                                                             "0.1 x the map's extent, at most 300 m")
    hotspots: int | tuple[Hotspot, ...] = Field(
        6, description="number of random hotspots (placed by hotspot_seed) or explicit hotspots")
    hotspot_share: float = Field(0.6, ge=0, le=1, description="share of attraction from hotspots [-]")
    hotspot_sigma_m: float = Field(400.0, gt=0, description="radius of random hotspots [m]")
    hotspot_seed: int = Field(0, ge=0, description="places random hotspots: the city's layout, fixed across seeds")
    party_sizes: tuple[float, ...] = Field((1.0,), description="probabilities of party size 1, 2, ...")

    @field_validator("profile")
    @classmethod
    def _profile(cls, value):
        if isinstance(value, tuple):
            if len(value) != 24 or min(value) < 0 or sum(value) <= 0:
                raise ValueError("a profile is 24 non-negative weights, hours 0..23, not all zero")
        return value

    @field_validator("hotspots")
    @classmethod
    def _hotspots(cls, value):
        if isinstance(value, int) and value < 0:
            raise ValueError("hotspot count must be >= 0")
        return value

    @field_validator("party_sizes")
    @classmethod
    def _party(cls, value):
        if not value or min(value) < 0 or abs(sum(value) - 1.0) > 1e-6:
            raise ValueError("party_sizes are probabilities of sizes 1, 2, ... and sum to 1")
        return value

    def fit_to(self, extent_m: float) -> "GeneratedDemand":
        """The lengths left unset, chosen for a map whose stopping places span extent_m [m] (bbox diagonal)."""
        fitted = {"cell_m": min(max(extent_m / 15.0, 25.0), 500.0), "trip_length_m": min(0.35 * extent_m, 3000.0),
                  "min_trip_m": min(0.1 * extent_m, 300.0)}
        return self.model_copy(update={k: v for k, v in fitted.items() if getattr(self, k) is None})

    def weights(self) -> tuple[float, ...]:
        """The 24 hourly weights, mean 1."""
        raw = {"flat": (1.0,) * 24, "weekday": WEEKDAY_PROFILE}.get(self.profile, self.profile)
        mean = sum(raw) / 24.0
        return tuple(w / mean for w in raw)
