"""Generated city demand: seeded, follows its time-of-day profile, routable, attracted by hotspots."""

import numpy as np
import pytest

from codrive_cli.demand.options import GeneratedDemand
from codrive_cli.config.schema import Timing
from codrive_cli.demand.generated import generated_schedule


SMALL_TOWN = {"cell_m": 30.0, "min_trip_m": 30.0, "trip_length_m": 120.0}  # the 300 m fixture town


def generate(places, network, duration_s=3600.0, seed=0, **options):
    return generated_schedule(GeneratedDemand(**{**SMALL_TOWN, **options}), Timing(duration_s=duration_s), places, network,
                              np.random.default_rng(seed))


def test_same_seed_same_demand_other_seed_other_demand(geo_town, lane_places):
    a = generate(lane_places, geo_town, duration_s=600.0, trips_per_hour=600)
    assert a == generate(lane_places, geo_town, duration_s=600.0, trips_per_hour=600)
    assert a.specs != generate(lane_places, geo_town, duration_s=600.0, seed=1, trips_per_hour=600).specs
    times = [s.t_spawn for s in a.specs]
    assert times == sorted(times) and 0 <= times[0] and times[-1] <= 600.0


def test_counts_per_clock_hour_follow_the_profile(geo_town, lane_places):
    profile = tuple(float(h % 5 + 1) for h in range(24))   # weights 1..5, mean 72 / 24 = 3
    rate = 900.0
    start_hour, hours = 6.5, 6
    result = generate(lane_places, geo_town, duration_s=hours * 3600.0, trips_per_hour=rate, profile=profile,
                      start_hour=start_hour, cell_m=60.0, min_trip_m=50.0, trip_length_m=150.0)
    clock = start_hour + np.array([s.t_spawn for s in result.specs]) / 3600.0
    # the run covers 06:30-12:30: half of hour 6, hours 7..11, half of hour 12
    for hour, share in [(6, 0.5), (7, 1), (8, 1), (9, 1), (10, 1), (11, 1), (12, 0.5)]:
        expected = rate * profile[hour] / 3.0 * share
        count = np.count_nonzero(np.floor(clock) == hour)
        assert abs(count - expected) < 4 * np.sqrt(expected), (hour, count, expected)  # Poisson, 4 sigma


def test_every_trip_is_routable_and_goes_somewhere(geo_town, lane_places):
    result = generate(lane_places, geo_town, duration_s=300.0, trips_per_hour=2000, cell_m=50.0,
                      min_trip_m=40.0, trip_length_m=120.0)
    assert len(result.specs) > 50
    node_of = {tuple(xy): node for xy, node in zip(lane_places.xy, lane_places.nodes)}
    for spec in result.specs[:25]:   # brute force: an A* search per trip
        o, d = node_of[spec.origin], node_of[spec.destination]
        assert o != d and geo_town.shortest_path(o, d) is not None
    lengths = np.array([np.hypot(*np.subtract(s.origin, s.destination)) for s in result.specs])
    assert lengths.min() > 0


def test_trip_lengths_follow_the_length_distribution(geo_town, lane_places):
    # uniform attraction, a median well inside the 300 m town: the lengths' median comes out near the target
    # (cells of 20 m blur each length by about a cell)
    result = generate(lane_places, geo_town, duration_s=3600.0, trips_per_hour=4000, hotspots=0, cell_m=20.0,
                      min_trip_m=0.0, trip_length_m=80.0, trip_length_sigma=0.4, profile="flat")
    lengths = np.array([np.hypot(*np.subtract(s.origin, s.destination)) for s in result.specs])
    assert np.median(lengths) == pytest.approx(80.0, rel=0.15)
    longer = generate(lane_places, geo_town, duration_s=3600.0, trips_per_hour=4000, hotspots=0, cell_m=20.0,
                      min_trip_m=0.0, trip_length_m=160.0, trip_length_sigma=0.4, profile="flat")
    assert np.median([np.hypot(*np.subtract(s.origin, s.destination)) for s in longer.specs]) > 1.5 * 80.0


def test_a_hotspot_draws_trips_to_it(geo_town, lane_places):
    centre, sigma = np.array([75.0, 0.0]), 25.0   # on the southern road, between two junctions
    near = np.hypot(*(lane_places.xy - centre).T) < 2 * sigma
    result = generate(lane_places, geo_town, duration_s=1800.0, trips_per_hour=2000, cell_m=30.0, min_trip_m=30.0,
                      trip_length_m=150.0, hotspots=[{"xy": centre.tolist(), "sigma_m": sigma}], hotspot_share=1.0)
    origins = np.array([s.origin for s in result.specs])
    share = np.mean(np.hypot(*(origins - centre).T) < 2 * sigma)
    assert near.mean() < 0.1 and share > 4 * near.mean()


def test_party_sizes_follow_their_probabilities(geo_town, lane_places):
    result = generate(lane_places, geo_town, duration_s=1800.0, trips_per_hour=3000, party_sizes=(0.5, 0.3, 0.2))
    party = np.array([s.party_size for s in result.specs])
    n = len(party)
    for size, p in [(1, 0.5), (2, 0.3), (3, 0.2)]:
        assert abs(np.mean(party == size) - p) < 4 * np.sqrt(p * (1 - p) / n)


@pytest.mark.parametrize("bad", [{"profile": (1.0,) * 23}, {"party_sizes": (0.5, 0.4)}, {"hotspots": -1}])
def test_bad_settings_are_rejected(bad):
    with pytest.raises(ValueError):
        GeneratedDemand(**bad)


def test_defaults_fit_the_map(geo_town, lane_places):
    result = generated_schedule(GeneratedDemand(), Timing(duration_s=600.0), lane_places, geo_town,
                                np.random.default_rng(0))
    extent = np.hypot(*np.ptp(lane_places.xy, axis=0))   # about 460 m: cells 31 m, median 160 m, min 46 m
    fitted = GeneratedDemand().fit_to(extent)
    assert fitted.cell_m == pytest.approx(extent / 15) and fitted.trip_length_m == pytest.approx(0.35 * extent)
    assert GeneratedDemand(cell_m=80.0).fit_to(extent).cell_m == 80.0   # given values stay
    lengths = np.array([np.hypot(*np.subtract(s.origin, s.destination)) for s in result.specs])
    assert len(lengths) > 50 and lengths.min() >= fitted.min_trip_m - 2 * fitted.cell_m
