"""build_schedule: one entry point per requests.model; the paper's generator keeps the authors' phases."""

import numpy as np
import pytest

from codrive_cli.config.schema import Requests, Timing
from codrive_cli.demand import Schedule, build_schedule


def test_paper_model_spawns_the_authors_phases(geo_town, lane_places):
    cfg = Requests(total=20, per_period=(0, 3), origin_distance=(15.0, 120.0), destination_distance=(10.0, 30.0),
                   seed_point=(150.0, 0.0))
    timing = Timing(duration_s=200.0)
    result = build_schedule(cfg, timing, 5, lane_places, geo_town, np.random.default_rng(3))
    t = np.array([s.t_spawn for s in result.specs])
    assert len(t) == 20 and np.count_nonzero(t == 0.0) == 6            # fleet + 1 at t = 0
    assert np.all(np.mod(t, timing.request_period_s) == 0) and np.all(np.diff(t) >= 0)
    per_phase = np.bincount((t / timing.request_period_s).astype(int))[1:]
    assert per_phase.max() <= 3
    o = np.array([s.origin for s in result.specs])
    d = np.array([s.destination for s in result.specs])
    r_seed = np.hypot(*(o - [150.0, 0.0]).T)
    r_trip = np.hypot(*(d - o).T)
    assert r_seed.min() >= 15.0 and r_seed.max() <= 120.0
    assert r_trip.min() >= 10.0 and r_trip.max() <= 30.0
    assert all(s.reachable and s.party_size == 1 for s in result.specs)
    assert result.skipped == {} and result == build_schedule(cfg, timing, 5, lane_places, geo_town,
                                                             np.random.default_rng(3))


def test_none_model_is_empty(geo_town, lane_places):
    assert build_schedule(Requests(model="none"), Timing(), 3, lane_places, geo_town,
                          np.random.default_rng(0)) == Schedule([])


def test_trips_model_needs_a_table(tmp_path):
    with pytest.raises(ValueError, match="model=trips needs trips"):
        Requests(model="trips")
    with pytest.raises(ValueError, match="trip table not found"):
        Requests(model="trips", trips=str(tmp_path / "missing.parquet"))
    path = tmp_path / "t.csv"
    path.write_text("t,ox,oy,dx,dy\n")
    cfg = Requests(model="trips", trips={"path": str(path), "start": 0, "sample": 0.5})
    assert cfg.trips.path == path and cfg.trips.sample == 0.5
    assert Requests(model="trips", trips=str(path)).trips.path == path
