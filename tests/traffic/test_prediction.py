"""The planner's prediction of a human driver (traffic/drive.predict): IDM along its route, at the desired speed of
the route's speed caps where it is predicted to be."""

import math

import numpy as np

from codrive_cli.traffic.drive import NO_LEADER, Ahead, DriveParams, Drivers, predict

PARAMS = DriveParams(look_ahead_m=60.0, front_m=3.7, rear_m=1.0, half_width=2.4, ray_m=12.0, merge_s=0.0,
                     cos_same=math.cos(math.radians(45.0)), safe_decel=4.0, merge_offset=1.2, wheelbase=2.8,
                     steer_max=0.6, accel_min=-6.0, accel_max=3.0, lookahead_m=4.0, lookahead_s=0.8, delta=4.0,
                     memory_s=3.0)
H, DT = 30, 0.1


def _predicted(caps):
    """(H+1, 4) prediction of a driver at 10 m/s on a free straight road east, whose caps (None: only its present
    desired speed, 10 m/s) are given per metre of route."""
    x = np.arange(0.0, 80.0, 1.0)
    rows = np.column_stack([x, np.zeros_like(x), x, np.zeros_like(x)])
    states = np.array([[0.0, 0.0, 0.0, 10.0]])
    drivers = Drivers(np.full(1, 1.5), np.full(1, 2.5), np.full(1, 2.0), np.full(1, 2.0))
    ahead = Ahead(np.zeros(1), np.zeros(1, np.int64), np.full(1, np.inf), np.zeros(1), np.full(1, NO_LEADER),
                  np.full(1, np.inf))
    flat = np.zeros(len(x)) if caps is None else caps
    states_out, _ = predict(states, np.array([0]), ahead, np.array([10.0]), drivers, np.array([0]),
                            np.array([len(x)]), rows, H, DT, False, PARAMS, flat, np.array([-1 if caps is None else 0]))
    return states_out[0]


def test_caps_equal_to_the_present_desired_speed_change_nothing():
    np.testing.assert_array_equal(_predicted(np.full(80, 10.0)), _predicted(None))


def test_a_driver_is_predicted_to_slow_where_the_caps_fall():
    caps = np.where(np.arange(80.0) < 12.0, 10.0, 4.0)      # a turn 12 m ahead, taken at 4 m/s
    slowing, cruising = _predicted(caps), _predicted(None)
    assert np.all(cruising[:, 3] >= 10.0 - 1e-9)
    on_the_drop = slowing[:, 0] >= 12.0
    assert np.all(slowing[~on_the_drop, 3] == 10.0)           # at its desired speed until the caps fall ...
    assert np.all(np.diff(slowing[on_the_drop, 3]) <= 0.0)    # ... then braking towards the cap
    assert slowing[-1, 3] < 7.0 and slowing[-1, 0] < cruising[-1, 0] - 3.0
