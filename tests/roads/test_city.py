"""builtin:city (a generated district for 1,000 vehicles) and the fleet-capacity helper."""

import math

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components

from codrive_cli.roads import load_network
from codrive_cli.roads.capacity import FleetDoesNotFit, check_fleet_fits, stopping_capacity

VEHICLE_LENGTH_M, VEHICLE_WIDTH_M, KERB_CLEARANCE_M = 4.7, 1.8, 0.4  # the scenario defaults


@pytest.fixture(scope="module")
def city():
    return load_network("builtin:city")


def test_city_is_large_connected_and_has_multi_lane_arterials(city):
    assert city.total_lane_length_m >= 100_000
    assert connected_components(city.graph, directed=True, connection="strong")[0] == 1
    road = city.spawn_nodes()
    lanes_right = city.lanes_to_right(road)
    share = np.mean(lanes_right == 1)  # inner lanes of the 2-lane arterials
    assert 0.15 < share < 0.5 and lanes_right.max() == 1
    x0, y0, x1, y1 = city.bounds
    assert x1 - x0 == pytest.approx(1800 + 2 * 1.75, abs=0.1) and y1 - y0 == pytest.approx(x1 - x0, abs=1)


def test_city_kerb_holds_a_thousand_vehicles(city):
    clearance = 0.5 * VEHICLE_WIDTH_M + KERB_CLEARANCE_M
    kerb = city.kerb_points(city.kerb_nodes(), clearance)
    assert check_fleet_fits(1000, kerb, 2 * VEHICLE_LENGTH_M, city.name) == 1000


def test_capacity_matches_brute_force_greedy():
    rng = np.random.default_rng(4)
    xy = rng.uniform(0, 60, (400, 2))
    kept = []
    for p in xy:
        if all(math.dist(p, q) >= 5.0 for q in kept):
            kept.append(p)
    assert stopping_capacity(xy, 5.0) == len(kept)
    assert stopping_capacity(xy, 5.0, limit=10) == 10
    line = np.column_stack((np.arange(100.0), np.zeros(100)))  # 1 m apart, keep every third
    assert stopping_capacity(line, 2.5) == 34


def test_a_fleet_that_does_not_fit_names_fleet_size_and_the_capacity():
    town = load_network("builtin:default")
    kerb = town.kerb_points(town.kerb_nodes(), 1.3)
    capacity = stopping_capacity(kerb, 9.4)
    expected = rf"fleet.size=5000 does not fit map 'builtin:default': it holds {capacity} "
    with pytest.raises(FleetDoesNotFit, match=expected):
        check_fleet_fits(5000, kerb, 9.4, town.name)
    assert check_fleet_fits(capacity, kerb, 9.4, town.name) == capacity


@pytest.mark.parametrize("spec,junctions", [("builtin:city-4", 4), ("builtin:city-7", 7)])
def test_city_n_is_the_district_with_n_junctions_a_side(spec, junctions):
    net = load_network(spec)
    x0, y0, x1, y1 = net.bounds
    assert net.name == spec
    assert x1 - x0 == pytest.approx(200 * (junctions - 1) + 2 * 1.75, abs=0.1)
    assert connected_components(net.graph, directed=True, connection="strong")[0] == 1
    assert np.any(net.lanes_to_right(net.spawn_nodes()) == 1)  # it has its arterials


def test_city_n_grows_with_n_and_city_10_is_the_district(city):
    assert load_network("builtin:city-10").total_lane_length_m == pytest.approx(city.total_lane_length_m)
    assert load_network("builtin:city-7").total_lane_length_m < city.total_lane_length_m


@pytest.mark.parametrize("spec", ["builtin:city-3", "builtin:city-25", "builtin:city-x"])
def test_city_n_out_of_range_is_a_map_error_naming_the_sizes(spec):
    from codrive_cli.roads.network import MapError

    with pytest.raises(MapError, match=r"city-N \(N in 4\.\.24\)"):
        load_network(spec)
