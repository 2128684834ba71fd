"""What a human driver sees and does (traffic/drive.py): a car standing in the exit of its turn but not one waiting in
the oncoming lane beside it, the lane it holds while a car in the lane its route moves into is abreast, and a car it
saw in its way, kept in mind while the two converge."""

import math

import numpy as np
import pytest

from codrive_cli.core.bicycle import step_fleet
from codrive_cli.traffic.drive import NO_LEADER, DriveParams, Drivers, drive_controls, look_ahead, predict

PARAMS = DriveParams(look_ahead_m=50.0, front_m=3.7, rear_m=1.0, half_width=2.4, ray_m=12.0, merge_s=1.5,
                     cos_same=math.cos(math.radians(45.0)), safe_decel=4.0, merge_offset=1.0, wheelbase=2.8,
                     steer_max=0.6, accel_min=-6.0, accel_max=3.0, lookahead_m=4.0, lookahead_s=0.8, delta=4.0,
                     memory_s=3.0)
STEP_M = 0.5


def _rows(xy):
    """Route rows [x, y, s, heading] of a polyline (K, 2) sampled STEP_M apart."""
    seg = np.diff(xy, axis=0)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    heading = np.unwrap(np.arctan2(seg[:, 1], seg[:, 0]))
    return np.column_stack([xy, s, np.append(heading, heading[-1])])


def _right_turn(radius=8.0):
    """East along y = 0 to x = 20, a quarter circle of `radius` to the right, then south along x = 20 + radius."""
    east = np.column_stack([np.arange(0.0, 20.0, STEP_M), np.zeros(40)])
    a = np.arange(0.0, 0.5 * math.pi, STEP_M / radius)
    arc = np.column_stack([20.0 + radius * np.sin(a), -radius + radius * np.cos(a)])
    south = np.column_stack([np.full(60, 20.0 + radius), -radius - np.arange(0.0, 30.0, STEP_M)])
    return _rows(np.vstack([east, arc, south]))


def _lane_change(width=3.5):
    """East along y = 0, over to y = width between x = 30 and 45 (a cosine ramp), then on along y = width."""
    x = np.arange(0.0, 100.0, STEP_M)
    ramp = np.clip((x - 30.0) / 15.0, 0.0, 1.0)
    return _rows(np.column_stack([x, width * 0.5 * (1.0 - np.cos(math.pi * ramp))]))


def _sees(states, rows, k, seen=None, params=PARAMS):
    """look_ahead of vehicle 0 (on `rows`, at route index k) among the others (no routes); seen: the leaders at
    the last step (default none)."""
    n = len(states)
    seen = np.full(n, NO_LEADER, np.int64) if seen is None else seen
    drivers = Drivers(np.full(n, 1.5), np.full(n, 2.0), np.full(n, 2.0), np.full(n, 3.0))
    size = np.zeros(n, np.int64)
    size[0] = len(rows)
    progress = np.zeros(n, np.int64)
    progress[0] = k
    ahead = look_ahead(states, np.ones(n, bool), np.array([0]), progress, np.zeros(n, np.int64),
                       np.zeros(n, np.int64), size, rows, np.full(n, np.inf), drivers, params, seen)
    return ahead, drivers, size


def _mid_turn(rows):
    """The driver halfway round the turn of _right_turn, on its route at 6 m/s, and its route index."""
    k = int(np.argmin(np.abs(rows[:, 3] + 0.25 * math.pi)))
    return np.array([*rows[k, :2], rows[k, 3], 6.0]), k


def test_a_turning_driver_does_not_brake_for_a_car_in_the_opposite_lane_of_its_exit():
    rows = _right_turn()
    driver, k = _mid_turn(rows)
    oncoming = [28.0 + 3.5, -10.0, 0.5 * math.pi, 0.0]   # waiting in the northbound lane beside the exit
    # straight ahead of the driver's body, where a ray along its heading finds it
    rel = np.array(oncoming[:2]) - driver[:2]
    c, s = math.cos(driver[2]), math.sin(driver[2])
    assert PARAMS.front_m < rel @ [c, s] < PARAMS.front_m + PARAMS.ray_m and abs(rel @ [-s, c]) < PARAMS.half_width
    ahead, _, _ = _sees(np.array([driver, oncoming]), rows, k)
    assert ahead.leader[0] == NO_LEADER and ahead.gap[0] == np.inf


def test_a_turning_driver_brakes_for_a_car_standing_in_its_exit_lane():
    rows = _right_turn()
    driver, k = _mid_turn(rows)
    standing = [28.0, -14.0, -0.5 * math.pi, 0.0]   # its rear bumper 1 m behind its rear axle, at y = -13
    ahead, _, _ = _sees(np.array([driver, standing]), rows, k)
    assert ahead.leader[0] == 1
    along_route = rows[np.argmin(np.hypot(rows[:, 0] - 28.0, rows[:, 1] + 13.0)), 2] - rows[k, 2]
    # the bumper gap, to the route's sampling and the body's half width
    assert along_route - PARAMS.front_m - PARAMS.half_width - 1.0 < ahead.gap[0] < along_route - PARAMS.front_m + 1.0


def test_a_driver_abreast_of_a_car_in_its_target_lane_holds_its_lane():
    rows = _lane_change()
    k = 70                                            # x = 35: the route is moving over
    driver = [35.0, 0.0, 0.0, 8.0]
    abreast = [35.5, 3.5, 0.0, 8.0]                   # in the target lane, beside it
    states = np.array([driver, abreast])
    ahead, drivers, size = _sees(states, rows, k)
    assert ahead.leader[0] == 1 and ahead.gap[0] < 0.0   # it lets that car by ...
    zeros = np.zeros(2, np.int64)
    v0 = np.full(2, 10.0)
    steer, accel = drive_controls(states, np.array([0]), ahead, v0, drivers, zeros, zeros, size, rows, PARAMS)[0]
    assert accel < -2.0 and abs(steer) < 1e-9           # ... braking, and heading along its own lane
    alone, _, _ = _sees(states[:1], rows, k)
    free = drive_controls(states[:1], np.array([0]), alone, v0, drivers, zeros[:1], zeros[:1], size[:1], rows, PARAMS)
    assert free[0, 0] > 0.05                            # where, alone, it would steer over
    caps = np.zeros(len(rows))
    predicted, _ = predict(states, np.array([0]), ahead, v0, drivers, zeros, size, rows, 20, 0.1, False, PARAMS,
                           caps, np.array([-1, -1]))
    assert np.all(np.abs(predicted[0, :, 1]) < 1e-9)    # and the planner is told so
    assert np.all(np.diff(predicted[0, :, 0]) >= 0.0) and predicted[0, -1, 3] < 8.0


def test_the_prediction_of_a_lone_driver_is_the_path_it_then_drives_round_a_turn():
    rows = _right_turn()
    states = np.array([[5.0, 0.0, 0.0, 9.0]])
    ahead, drivers, size = _sees(states, rows, 10)
    zeros, v0 = np.zeros(1, np.int64), np.full(1, 9.0)
    horizon, dt = 40, 0.1
    predicted, controls = predict(states, np.array([0]), ahead, v0, drivers, zeros, size, rows, horizon, dt, False,
                                  PARAMS, np.zeros(len(rows)), np.array([-1]))
    driven, progress = [states[0].copy()], 10
    for _ in range(horizon):
        seen, _, _ = _sees(states, rows, progress)
        progress = int(seen.progress[0])
        steer, accel = drive_controls(states, np.array([0]), seen, v0, drivers, zeros, zeros, size, rows, PARAMS)[0]
        states = step_fleet(states, np.array([[steer, accel]]), dt, PARAMS.wheelbase)
        driven.append(states[0].copy())
    driven = np.array(driven)
    assert driven[-1, 2] < -1.0                              # round the corner within the horizon
    np.testing.assert_allclose(predicted[0], driven, atol=1e-6)
    # on the route it would be 0.2 m or more off where it is, inside the bend
    on_route = np.hypot(rows[:, None, 0] - driven[None, :, 0], rows[:, None, 1] - driven[None, :, 1]).min(axis=0)
    assert on_route.max() > 0.2


def _straight_east():
    x = np.arange(0.0, 80.0, STEP_M)
    return _rows(np.column_stack([x, np.zeros_like(x)]))


def test_a_driver_keeps_a_car_it_saw_in_its_way_while_the_two_converge():
    rows = _straight_east()
    driver = [0.0, 0.0, 0.0, 6.0]
    # off the route and off the ray (its front bumper 2.79 m to the right of both), heading up across the route:
    # at the two's velocities their centres come within 1.7 m of each other in 1.4 s
    closing = [14.0, -5.0, 2.5, 3.0]
    states = np.array([driver, closing])
    fresh, drivers, size = _sees(states, rows, 0)
    assert fresh.leader[0] == NO_LEADER                       # not found afresh ...
    kept, _, _ = _sees(states, rows, 0, seen=np.array([1, NO_LEADER]))
    assert kept.leader[0] == 1                                # ... but kept once seen
    front = np.array(closing[:2]) + PARAMS.front_m * np.array([math.cos(2.5), math.sin(2.5)])
    assert kept.gap[0] == pytest.approx(front[0] - PARAMS.front_m) and kept.lead_speed[0] == 0.0
    zeros, v0 = np.zeros(2, np.int64), np.full(2, 10.0)
    accel = drive_controls(states, np.array([0]), kept, v0, drivers, zeros, zeros, size, rows, PARAMS)[0, 1]
    assert accel < -2.0                                       # and braked for
    diverging = [14.0, -5.0, -0.5, 3.0]                       # heading away from the route: forgotten
    away, _, _ = _sees(np.array([driver, diverging]), rows, 0, seen=np.array([1, NO_LEADER]))
    assert away.leader[0] == NO_LEADER and away.gap[0] == np.inf
    off, _, _ = _sees(states, rows, 0, seen=np.array([1, NO_LEADER]), params=PARAMS._replace(memory_s=0.0))
    assert off.leader[0] == NO_LEADER                         # memory_s = 0: none
