"""A cooperative vehicle's last resort against a human driver (traffic/emergency.conflict_brakes): it brakes where
going on along its plan would meet the driver (on its present controls, or on a path predicted for it) before it
could stop and braking now would not, and only there."""

import math

import numpy as np

from codrive_cli.core.bicycle import rollout
from codrive_cli.core.boxes import box_corners, box_gap
from codrive_cli.traffic.emergency import ConflictParams, conflict_brakes

P = ConflictParams(length=4.7, width=1.8, offset=1.4, wheelbase=2.8, accel_min=-6.0, dt=0.1, margin=0.1,
                   longest_s=2.0)


def _brakes(taxi, driver, taxi_controls=(0.0, 0.0), driver_controls=(0.0, 0.0), planned_accel=None):
    """Whether the taxi brakes for the driver; its plan: 2 s on its controls (or at planned_accel [m/s^2])."""
    states = np.array([taxi, driver], float)
    controls = np.array([taxi_controls, driver_controls], float)
    plan = np.zeros((2, 21, 4))
    plan_controls = np.tile(controls[0], (20, 1))
    if planned_accel is not None:
        plan_controls[:, 1] = planned_accel
    plan[0] = rollout(states[0], plan_controls, P.dt, P.wheelbase)
    plan[0, :, 3] = np.maximum(plan[0, :, 3], 0.0)
    for k in range(1, 21):   # (at rest, it stays there)
        if plan[0, k - 1, 3] == 0.0:
            plan[0, k] = plan[0, k - 1]
    return bool(conflict_brakes(states, controls, plan, np.array([[0, 1]]), np.zeros((1, 1, 4)), np.full(2, -1), P)[0])


def _gap(a, b):
    ca, cb = np.empty((4, 2)), np.empty((4, 2))
    box_corners(*a[:3], P.length, P.width, P.offset, ca)
    box_corners(*b[:3], P.length, P.width, P.offset, cb)
    return box_gap(ca, cb)


def _rolled(state, accel, seconds):
    """Straight on at accel [m/s^2], not below rest, for `seconds`."""
    x, y, th, v = state
    for _ in range(int(round(seconds / P.dt))):
        a = max(accel, -v / P.dt)
        x, y, v = x + (v + 0.5 * a * P.dt) * P.dt * math.cos(th), y + (v + 0.5 * a * P.dt) * P.dt * math.sin(th), \
            v + a * P.dt
    return np.array([x, y, th, v])


def test_it_brakes_for_a_driver_crossing_ahead_where_braking_stops_it_short():
    taxi = [0.0, 0.0, 0.0, 8.0]
    # the driver crosses northwards 12 m ahead: both going on, the taxi's nose meets its side within 1.2 s
    driver = [12.0, -8.0, 0.5 * math.pi, 8.0]
    assert _gap(_rolled(taxi, 0.0, 1.0), _rolled(driver, 0.0, 1.0)) < P.margin
    assert _brakes(taxi, driver)
    # (stopping takes the taxi 8 / 6 s and 5.3 m: its nose stops 2 m short of the driver's path)
    for seconds in np.arange(0.1, 1.5, 0.1):
        assert _gap(_rolled(taxi, P.accel_min, seconds), _rolled(driver, 0.0, seconds)) > P.margin
    # nine metres ahead, its nose would stop on the driver's path: braking cannot help, and it does not brake
    assert not _brakes(taxi, [9.0, -8.0, 0.5 * math.pi, 8.0])


def test_it_does_not_brake_where_its_plan_already_stops_it_short():
    taxi, driver = [0.0, 0.0, 0.0, 8.0], [12.0, -8.0, 0.5 * math.pi, 8.0]
    assert not _brakes(taxi, driver, planned_accel=-5.0)     # 6.4 m to rest: its nose stops short of the path
    assert _brakes(taxi, driver, planned_accel=-1.0)


def test_it_does_not_brake_where_braking_cannot_keep_them_apart():
    taxi = [0.0, 0.0, 0.0, 8.0]
    # the driver comes at the taxi's flank from 4 m away: stopped or not, it is hit
    driver = [1.5, -5.5, 0.5 * math.pi, 6.0]
    assert _gap(_rolled(taxi, P.accel_min, 0.3), _rolled(driver, 0.0, 0.3)) < P.margin
    assert not _brakes(taxi, driver)


def test_it_does_not_brake_for_a_driver_beside_it_in_the_next_lane_or_one_that_turns_away():
    taxi = [0.0, 0.0, 0.0, 8.0]
    assert not _brakes(taxi, [2.0, 3.5, 0.0, 10.0])                 # overtaking it in the next lane
    assert not _brakes(taxi, [20.0, 3.5, math.pi, 10.0])            # oncoming in the next lane
    # the driver ahead-right turns off to the right (its steering held), clear of the taxi's path
    assert not _brakes(taxi, [8.0, -3.5, 0.0, 4.0], driver_controls=(-0.5, 0.0))
    # but held straight on at that speed, 3.5 m over: no conflict either; 1 m over, one (the taxi is faster)
    assert not _brakes(taxi, [8.0, -3.5, 0.0, 4.0])
    assert _brakes(taxi, [8.0, -1.0, 0.0, 4.0])


def test_it_looks_only_as_far_as_it_needs_to_stop():
    taxi = [0.0, 0.0, 0.0, 3.0]                                      # stops in 0.5 s, 0.75 m
    far = [12.0, -8.0, 0.5 * math.pi, 8.0]                           # they would meet in about a second
    assert not _brakes(taxi, far)                                    # braking later still keeps it short
    assert _brakes(taxi, [6.0, -3.0, 0.5 * math.pi, 8.0])           # a driver about to cut across its nose


def test_a_driver_on_a_predicted_path_is_followed_along_it_not_along_its_steering():
    taxi, driver = [0.0, 0.0, 0.0, 8.0], [6.0, 3.5, 0.0, 6.0]        # in the next lane, just ahead
    steering_over = (-0.15, 0.0)                                     # held, it curls into the taxi's lane
    assert _brakes(taxi, driver, driver_controls=steering_over)
    states = np.array([taxi, driver])
    controls = np.array([(0.0, 0.0), steering_over])
    plan = np.zeros((2, 21, 4))
    plan[0] = rollout(states[0], np.zeros((20, 2)), P.dt, P.wheelbase)
    straight_on = rollout(states[1], np.zeros((20, 2)), P.dt, P.wheelbase)[None]   # as predicted: on in its lane
    brake = conflict_brakes(states, controls, plan, np.array([[0, 1]]), straight_on, np.array([-1, 0]), P)
    assert not brake[0]
