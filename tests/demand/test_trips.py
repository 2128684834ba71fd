"""Trip tables: schemas people have, placed on known lanes, bad rows counted and skipped, options."""

import numpy as np
import pandas as pd
import pytest

from codrive_cli.demand.options import TripTable
from codrive_cli.demand import Schedule, TripTableError, build_schedule
from codrive_cli.demand.columns import detect
from codrive_cli.demand.trips import trips_schedule


def schedule(path, places, network, timing, seed=0, **options) -> Schedule:
    return trips_schedule(TripTable(path=path, **options), timing, places, network, np.random.default_rng(seed))


def beside(network, places, i: int, side_m: float = 0.4) -> np.ndarray:
    """A point side_m to the right of place i's lane node (inside its lane)."""
    node = places.nodes[i]
    h = network.node_heading[node]
    return network.node_xy[node] + side_m * np.array([np.sin(h), -np.cos(h)])


def lonlat(network, xy: np.ndarray) -> tuple[float, float]:
    lon, lat = network.georef.xy_to_lonlat(xy[0], xy[1])
    return float(lon), float(lat)


@pytest.fixture
def known(geo_town, lane_places):
    """Four stopping places far apart, as (place index, point beside it)."""
    order = np.argsort(lane_places.xy[:, 0] + 0.37 * lane_places.xy[:, 1])
    picks = order[[10, len(order) // 3, 2 * len(order) // 3, len(order) - 10]]
    return [(int(i), beside(geo_town, lane_places, int(i))) for i in picks]


def tlc_row(network, t_pick: str, t_drop: str, o_xy, d_xy, passengers) -> dict:
    (olon, olat), (dlon, dlat) = lonlat(network, o_xy), lonlat(network, d_xy)
    return {"VendorID": 2, "tpep_pickup_datetime": t_pick, "tpep_dropoff_datetime": t_drop,
            "passenger_count": passengers, "trip_distance": 1.2, "pickup_longitude": olon, "pickup_latitude": olat,
            "RateCodeID": 1, "dropoff_longitude": dlon, "dropoff_latitude": dlat, "fare_amount": 7.5}


def test_tlc_yellow_trips_spawn_at_their_lanes_at_their_times(tmp_path, geo_town, lane_places, timing, known):
    (a, pa), (b, pb), (c, pc), (d, pd_) = known
    far = pb + np.array([2000.0, 0.0])  # 2 km east of a 300 m town
    rows = [
        tlc_row(geo_town, "2015-01-15 08:00:00", "2015-01-15 08:07:00", pa, pb, 1),
        tlc_row(geo_town, "2015-01-15 08:00:30", "2015-01-15 08:09:00", pc, pd_, 2),
        tlc_row(geo_town, "2015-01-15 08:01:35", "2015-01-15 08:05:00", pd_, pa, 0),  # TLC's 0 passengers: 1
        tlc_row(geo_town, "2015-01-15 08:02:00", "2015-01-15 08:06:00", pa, far, 1),   # off the map
        tlc_row(geo_town, "2015-01-15 08:02:10", "2015-01-15 08:01:00", pb, pc, 1),   # drops off before pickup
        tlc_row(geo_town, "yesterday", "2015-01-15 08:09:00", pb, pc, 1),              # cannot be parsed
        {**tlc_row(geo_town, "2015-01-15 08:03:00", "2015-01-15 08:09:00", pb, pc, 1), "pickup_latitude": None},
    ]
    path = tmp_path / "yellow_tripdata_2015-01.csv"
    pd.DataFrame(rows).to_csv(path, index=False)

    result = schedule(path, lane_places, geo_town, timing)

    xy = lane_places.xy
    assert [s.t_spawn for s in result.specs] == pytest.approx([0.0, 30.0, 95.0])
    assert [s.origin for s in result.specs] == [tuple(xy[a]), tuple(xy[c]), tuple(xy[d])]
    assert [s.destination for s in result.specs] == [tuple(xy[b]), tuple(xy[d]), tuple(xy[a])]
    assert [s.party_size for s in result.specs] == [1, 2, 1]
    assert result.skipped == {"missing_value": 1, "unparseable": 1, "reversed_time": 1, "off_map": 1}
    text = " ".join(e["event"] for e in result.events)
    assert "TLC yellow" in text and "off_map 1" in text and "3 requests scheduled" in text

    shifted = schedule(path, lane_places, geo_town, timing, start="2015-01-15 07:59:00", time_scale=0.5)
    assert [s.t_spawn for s in shifted.specs] == pytest.approx([30.0, 45.0, 77.5])


def test_a_wider_snap_radius_takes_the_far_row(tmp_path, geo_town, lane_places, timing, known):
    (a, pa), (b, pb), _, _ = known
    near_off = np.array([pb[0], -100.0])  # south of the town's southern road
    gap = np.hypot(*(geo_town.node_xy - near_off).T).min()
    path = tmp_path / "t.csv"
    pd.DataFrame([tlc_row(geo_town, "2015-01-15 08:00:00", "2015-01-15 08:07:00", pa, near_off, 1)]).to_csv(
        path, index=False)
    assert schedule(path, lane_places, geo_town, timing, snap_radius_m=gap - 1).skipped == {"off_map": 1}
    taken = schedule(path, lane_places, geo_town, timing, snap_radius_m=gap + 30)
    assert len(taken.specs) == 1 and taken.skipped == {}


def test_projected_table_window_sample_and_scale(tmp_path, geo_town, lane_places, timing):
    rng = np.random.default_rng(5)
    n = 2000
    o, d = rng.choice(len(lane_places.xy), (2, n))
    keep = o != d
    table = pd.DataFrame({"t": np.sort(rng.uniform(0, 1000, n))[keep], "ox": lane_places.xy[o[keep], 0],
                          "oy": lane_places.xy[o[keep], 1], "dx": lane_places.xy[d[keep], 0],
                          "dy": lane_places.xy[d[keep], 1]})
    path = tmp_path / "trips.csv"
    table.to_csv(path, index=False)
    in_window = table[(table.t >= 100) & (table.t < 600)]

    plain = schedule(path, lane_places, geo_town, timing, start=100, end=600, time_scale=2.0)
    assert [s.t_spawn for s in plain.specs] == pytest.approx(list((in_window.t - 100) * 2.0))
    assert plain.skipped == {}

    tripled = schedule(path, lane_places, geo_town, timing, start=100, end=600, scale=3, scale_jitter_s=10)
    assert len(tripled.specs) == 3 * len(in_window)
    t = np.array([s.t_spawn for s in tripled.specs])
    assert np.all(np.diff(t) >= 0) and t.max() <= in_window.t.max() - 100 + 10

    half = schedule(path, lane_places, geo_town, timing, sample=0.5)
    m = len(table)
    assert abs(len(half.specs) - m / 2) < 4 * np.sqrt(m / 4)  # binomial, 4 sigma
    assert half == schedule(path, lane_places, geo_town, timing, sample=0.5)  # seeded
    assert half != schedule(path, lane_places, geo_town, timing, seed=1, sample=0.5)


def test_zone_table_in_parquet_uses_the_centroids(tmp_path, geo_town, lane_places, timing, known):
    (a, pa), (b, pb), (c, pc), _ = known
    zones = tmp_path / "taxi_zones.csv"
    pd.DataFrame({"LocationID": [4, 7, 9], "x": [pa[0], pb[0], pc[0]], "y": [pa[1], pb[1], pc[1]]}).to_csv(
        zones, index=False)
    stamps = pd.to_datetime(["2019-03-01 17:00:00", "2019-03-01 17:00:20", "2019-03-01 17:01:00"])
    trips = pd.DataFrame({"lpep_pickup_datetime": stamps, "lpep_dropoff_datetime": stamps + pd.Timedelta("5min"),
                          "PULocationID": [4, 9, 264], "DOLocationID": [7, 4, 4], "passenger_count": [1.0, 3.0, 1.0]})
    path = tmp_path / "green_tripdata_2019-03.parquet"
    trips.to_parquet(path)

    result = schedule(path, lane_places, geo_town, timing, zones=str(zones))

    assert [s.t_spawn for s in result.specs] == [0.0, 20.0]
    assert [s.origin for s in result.specs] == [tuple(lane_places.xy[a]), tuple(lane_places.xy[c])]
    assert [s.party_size for s in result.specs] == [1, 3]
    assert result.skipped == {"unknown_zone": 1}
    with pytest.raises(ValueError, match="zone-centroid"):   # at scenario load
        TripTable(path=path)
    with pytest.raises(TripTableError, match="zone-centroid"):   # and if it gets past
        trips_schedule(TripTable.model_construct(path=path), timing, lane_places, geo_town, np.random.default_rng(0))


def test_geographic_table_on_a_map_without_georeference_is_an_error(tmp_path, lane_places, timing):
    from codrive_cli.roads.default_town import build_grid_town
    from codrive_cli.sim.requests import StoppingPlaces

    plain = build_grid_town(3, 3, step=1.0)
    places = StoppingPlaces(plain, lane_places.nodes, lane_places.xy, None)
    path = tmp_path / "geo.csv"
    pd.DataFrame({"t": [0.0], "o_lon": [24.9], "o_lat": [60.2], "d_lon": [24.91], "d_lat": [60.2]}).to_csv(path)
    with pytest.raises(TripTableError, match="no georeference") as info:
        schedule(path, places, plain, timing)
    assert "geo.csv" in str(info.value)


@pytest.mark.parametrize("content, reason", [
    (b"", "cannot read"),
    (b"\x00\x01\x02PAR1 garbage", "no usable columns"),
    (b"when,where\n1,2\n", "no usable columns"),
], ids=["empty", "binary", "no-columns"])
def test_unreadable_tables_name_the_file_and_reason(tmp_path, geo_town, lane_places, timing, content, reason):
    path = tmp_path / "bad.csv"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=reason):   # at scenario load, from the header alone
        TripTable(path=path)
    with pytest.raises(TripTableError, match=reason) as info:   # and if the file changes after loading
        trips_schedule(TripTable.model_construct(path=path), timing, lane_places, geo_town, np.random.default_rng(0))
    assert "bad.csv" in str(info.value)
    pq = tmp_path / "bad.parquet"
    pq.write_bytes(b"not parquet")
    with pytest.raises(ValueError, match="cannot read"):
        TripTable(path=pq)


def test_short_rows_nan_and_bad_numbers_are_counted_not_fatal(tmp_path, geo_town, lane_places, timing, known):
    (a, pa), (b, pb), _, _ = known
    good = f"{pa[0]},{pa[1]},{pb[0]},{pb[1]}"
    path = tmp_path / "dirty.csv"
    path.write_text("t,ox,oy,dx,dy\n"
                    f"0,{good}\n"
                    f"5,{good},\n"                # a trailing comma, as in some TLC files: read
                    f"6,{pa[0]},{pa[1]}\n"         # short row
                    f"7,{pa[0]},nan,{pb[0]},{pb[1]}\n"
                    f"8,{pa[0]},abc,{pb[0]},{pb[1]}\n"
                    f"9,{good}\n")
    result = schedule(path, lane_places, geo_town, timing)
    assert [s.t_spawn for s in result.specs] == [0.0, 5.0, 9.0]
    assert result.skipped == {"missing_value": 2, "unparseable": 1}


def test_csv_model_goes_through_build_schedule(tmp_path, geo_town, lane_places, timing, known):
    from codrive_cli.config.schema import Requests

    (a, pa), (b, pb), _, _ = known
    path = tmp_path / "requests.csv"
    pd.DataFrame({"t": [3.0, 1.0], "ox": [pa[0], pb[0]], "oy": [pa[1], pb[1]], "dx": [pb[0], pa[0]],
                  "dy": [pb[1], pa[1]]}).to_csv(path, index=False)
    result = build_schedule(Requests(model="csv", csv=path), timing, 3, lane_places, geo_town,
                            np.random.default_rng(0))
    assert [(s.t_spawn, s.origin) for s in result.specs] == [(1.0, tuple(lane_places.xy[b])),
                                                              (3.0, tuple(lane_places.xy[a]))]
    path.write_text("t,ox,oy,dx,dy\n0,1,2,3,4\n1,1,2\n")
    with pytest.raises(ValueError, match="row 3: dx, dy missing"):
        Requests(model="csv", csv=path)


@pytest.mark.parametrize("names, kind, label", [
    (["VendorID", "tpep_pickup_datetime", "tpep_dropoff_datetime", "passenger_count", "pickup_longitude",
      "pickup_latitude", "dropoff_longitude", "dropoff_latitude"], "geographic", "TLC yellow geographic"),
    (["lpep_pickup_datetime", "Lpep_dropoff_datetime", "Pickup_longitude", "Pickup_latitude", "Dropoff_longitude",
      "Dropoff_latitude", "Passenger_count"], "geographic", "TLC green geographic"),
    (["tpep_pickup_datetime", "PULocationID", "DOLocationID"], "zones", "TLC yellow zones"),
    (["t", "o_lon", "o_lat", "d_lon", "d_lat"], "geographic", "generic geographic"),
    (["t", "ox", "oy", "dx", "dy"], "projected", "generic projected"),
])
def test_schemas_are_detected(tmp_path, names, kind, label):
    layout = detect(tmp_path / "x.csv", names, {})
    assert (layout.kind, layout.label) == (kind, label)
    assert set(layout.columns.values()) <= set(names)


def test_tlc_yellow_on_the_helsinki_import_spawns_at_the_kerb_of_known_lanes(tmp_path, helsinki, timing):
    from codrive_cli.config.schema import Fleet, VehicleParams
    from codrive_cli.sim.requests import StoppingPlaces

    places = StoppingPlaces.for_fleet(helsinki, Fleet(wait_at="kerb"), VehicleParams())
    rng = np.random.default_rng(0)
    picks = rng.choice(len(places.nodes), 6, replace=False)
    points = [beside(helsinki, places, int(i), side_m=0.5) for i in picks]   # on each place's lane
    pickups = ["2015-01-15 08:00:00", "2015-01-15 08:00:10", "2015-01-15 08:04:30"]
    rows = [tlc_row(helsinki, t, "2015-01-15 08:30:00", points[2 * k], points[2 * k + 1], k + 1)
            for k, t in enumerate(pickups)]
    path = tmp_path / "yellow.parquet"
    frame = pd.DataFrame(rows)
    frame["tpep_pickup_datetime"] = pd.to_datetime(frame["tpep_pickup_datetime"])
    frame.to_parquet(path)

    result = schedule(path, places, helsinki, timing, snap_radius_m=10.0)

    assert [s.t_spawn for s in result.specs] == [0.0, 10.0, 270.0]
    assert [s.origin for s in result.specs] == [tuple(places.xy[i]) for i in picks[0::2]]
    assert [s.destination for s in result.specs] == [tuple(places.xy[i]) for i in picks[1::2]]
    assert [s.party_size for s in result.specs] == [1, 2, 3] and result.skipped == {}
    lon, lat = helsinki.georef.xy_to_lonlat(*places.xy[picks[0]])
    assert 24.9 < lon < 25.0 and 60.15 < lat < 60.18   # central Helsinki


def test_columns_can_be_named_when_detection_misses(tmp_path, geo_town, lane_places, timing, known):
    (a, pa), (b, pb), _, _ = known
    path = tmp_path / "odd.csv"
    pd.DataFrame({"pickup_time": [4.0], "from_x": [pa[0]], "from_y": [pa[1]], "to_x": [pb[0]],
                  "to_y": [pb[1]]}).to_csv(path, index=False)
    with pytest.raises(ValueError, match="no usable columns"):
        TripTable(path=path)
    names = {"t": "pickup_time", "ox": "from_x", "oy": "from_y", "dx": "to_x", "dy": "to_y"}
    result = schedule(path, lane_places, geo_town, timing, columns=names)
    assert [(s.t_spawn, s.origin) for s in result.specs] == [(4.0, tuple(lane_places.xy[a]))]
    with pytest.raises(ValueError, match="'nope' given for 't'"):
        TripTable(path=path, columns={**names, "t": "nope"})
