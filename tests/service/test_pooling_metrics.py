"""Pooled-service metrics on hand-made request tables with known values."""

import numpy as np
import pandas as pd
import pytest

from codrive_cli.service.metrics import (OccupancyMeter, batch_time_metrics, detour_metrics, occupancy_metrics,
                                         pooling_metrics, served_within_metrics, shared_ride_share)


def table(rows):
    return pd.DataFrame(rows, columns=["vehicle", "t_spawn", "t_pickup", "t_arrival", "party_size"])


def test_shared_rides_overlap_on_the_same_vehicle_only():
    req = table([[0, 0, 10, 50, 1],      # overlaps the next one on vehicle 0
                 [0, 0, 20, 60, 1],
                 [0, 0, 60, 80, 1],      # starts when the previous ends: not shared
                 [1, 0, 30, 40, 1],      # alone on vehicle 1
                 [-1, 0, np.nan, np.nan, 1]])  # never picked: not counted
    assert shared_ride_share(req) == pytest.approx(2 / 4)


def test_occupancy_is_time_weighted():
    meter = OccupancyMeter(capacity=2)
    meter.update([0, 1, 2], dt=1.0)
    meter.update([2, 2, 2], dt=2.0)
    np.testing.assert_allclose(meter.seconds, [1, 1, 7])
    m = occupancy_metrics(meter.seconds)
    assert m["occupancy_mean"] == pytest.approx((1 + 14) / 9)
    assert m["occupancy_share_2"] == pytest.approx(7 / 9)


def test_detour_wait_and_per_passenger_figures():
    d = detour_metrics(np.array([10.0, 20.0, np.nan]), np.array([10.0, 10.0, 5.0]))
    assert d["detour_ratio_mean"] == pytest.approx(1.5)
    assert d["detour_ratio_p95"] == pytest.approx(1.95)
    req = table([[0, 0, 30, 50, 2], [0, 10, 80, 100, 1], [-1, 0, np.nan, np.nan, 1]])
    assert served_within_metrics(req, 40.0)["served_within_max_wait_share"] == pytest.approx(1 / 3)
    m = pooling_metrics(req, np.array([20.0, 10.0, np.nan]), np.array([5.0, 5.0, 0.0]), vkt_km=6.0, empty_km=1.5,
                        batch_ms=[10.0, 30.0], max_wait_s=100.0)
    assert m["vkm_per_passenger"] == pytest.approx(2.0)   # 6 km for 3 delivered passengers
    assert m["empty_km_share_incl_rebalancing"] == pytest.approx(0.25)
    assert m["detour_ratio_mean"] == pytest.approx(1.5)   # 20/20 and 20/10
    assert m["served_within_max_wait_share"] == pytest.approx(2 / 3)
    assert batch_time_metrics([])["batch_mean_compute_ms"] is None
    assert m["batch_max_compute_ms"] == 30.0


def test_served_share_judges_only_requests_whose_deadline_passed_or_that_were_picked_up():
    req = table([[0, 0, 30, 50, 1],               # picked up in time
                 [0, 0, 90, 120, 1],              # picked up late
                 [-1, 100, np.nan, np.nan, 1],    # deadline 160 passed by the end (200): missed
                 [-1, 170, np.nan, np.nan, 1],    # deadline 230 after the end: undecided, left out
                 [1, 190, 195, np.nan, 1]])       # young but already picked up in time: judged
    m = served_within_metrics(req, 60.0, t_end=200.0)
    assert m["requests_judged"] == 4
    assert m["max_wait_missed"] == 2
    assert m["served_within_max_wait_share"] == pytest.approx(2 / 4)
    # without an end every unpicked request counts as missed
    assert served_within_metrics(req, 60.0)["served_within_max_wait_share"] == pytest.approx(2 / 5)
