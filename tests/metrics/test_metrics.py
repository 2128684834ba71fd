"""Every metric on a hand-made request log and hand-placed vehicles."""

import math

import numpy as np
import pandas as pd
import pytest

from codrive_cli.core.boxes import box_gap
from codrive_cli.metrics.boxes import pair_geometry
from codrive_cli.metrics.episode import distance_penalty_slots, request_summary

NAN = float("nan")


@pytest.fixture
def log():
    # 5 requests: two completed, one on board, one waiting, one unreachable.
    return pd.DataFrame({
        "t_spawn":   [0.0, 0.0, 10.0, 20.0, 30.0],
        "t_pickup":  [20.0, 40.0, 50.0, NAN, NAN],
        "t_arrival": [60.0, 100.0, NAN, NAN, NAN],
        "state": ["arrived", "arrived", "onboard", "waiting", "unreachable"],
    })


def test_paper_metrics(log):
    m = request_summary(log)
    assert m["response_rate"] == pytest.approx(3 / 5)
    assert m["completion_rate"] == pytest.approx(2 / 5)
    assert m["T_atr"] == pytest.approx((20 + 40 + 40) / 3)
    assert m["T_atc"] == pytest.approx((60 + 100) / 2)
    assert m["n_unreachable"] == 1


def test_wait_quantiles_and_ride_time(log):
    m = request_summary(log)
    waits = np.array([20.0, 40.0, 40.0])
    assert m["wait_p50"] == pytest.approx(40.0)
    assert m["wait_p90"] == pytest.approx(np.quantile(waits, 0.9))
    assert m["ride_time_mean"] == pytest.approx((40 + 60) / 2)


def test_metrics_of_an_empty_episode_are_nan_not_errors():
    empty = pd.DataFrame({"t_spawn": [], "t_pickup": [], "t_arrival": [], "state": []})
    m = request_summary(empty)
    assert math.isnan(m["response_rate"]) and math.isnan(m["T_atr"])


def test_distance_penalty_per_slot():
    t = np.arange(0, 60, 0.1)
    d = np.full(t.shape, 50.0)
    d[(t >= 25) & (t < 26)] = 4.0     # slot 1 comes within 4 m: d/d_max = 0.4
    d[t >= 40] = 0.0                  # slot 2 collides: clipped to a tiny positive value -> DP = 1
    slots = distance_penalty_slots(t, d, slot_s=20.0, d_max=10.0)
    assert list(slots["slot"]) == [0, 1, 2]
    assert slots["DP"].tolist() == pytest.approx([math.exp(-1.0), math.exp(-0.4), 1.0], abs=1e-9)
    assert slots["d_min"].tolist() == pytest.approx([50.0, 4.0, 0.0])


def test_box_gap_of_axis_aligned_boxes():
    # Box centres 10 m apart along x, 4.7 m long: 5.3 m of clear road between them.
    states = np.array([[0.0, 0.0, 0.0, 0.0], [10.0, 0.0, 0.0, 0.0]])
    geo = pair_geometry(states, 4.7, 1.8, 1.4)
    assert geo.min_gap == pytest.approx(5.3)
    assert geo.min_center_distance == pytest.approx(10.0)
    assert geo.overlaps.shape == (0, 2)


def test_rotated_box_gap_and_overlap():
    # A box rotated by 90 deg whose near side lies 0.35 m past the first box's front bumper.
    states = np.array([[0.0, 0.0, 0.0, 0.0], [5.0, -1.4, math.pi / 2, 0.0]])
    assert pair_geometry(states, 4.7, 1.8, 1.4).min_gap == pytest.approx(5.0 - 0.9 - (1.4 + 2.35))
    states[1, 0] = 4.0  # now the boxes interpenetrate
    geo = pair_geometry(states, 4.7, 1.8, 1.4)
    assert geo.min_gap == 0.0 and geo.overlaps.tolist() == [[0, 1]]


def test_diagonal_boxes_gap_is_corner_to_corner():
    unit = np.array([[0.5, 0.5], [0.5, -0.5], [-0.5, -0.5], [-0.5, 0.5]])
    assert box_gap(unit, unit + [3.0, 4.0]) == pytest.approx(math.hypot(2.0, 3.0))


def test_fewer_than_two_vehicles_have_no_pairs():
    geo = pair_geometry(np.zeros((1, 4)), 4.7, 1.8, 1.4)
    assert geo.min_gap == math.inf and geo.min_center_distance == math.inf
