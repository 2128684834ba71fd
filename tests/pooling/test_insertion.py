"""Cheapest insertion across a fleet: known best vehicle and position, order of arrival matters."""

import numpy as np
import pytest

from codrive_cli.pooling.insertion import insert_riders
from codrive_cli.service.feasibility import evaluate_schedule
from codrive_cli.service.model import (DROPOFF, PICKUP, FleetSchedules, Riders, ServiceConstraints, Stop,
                                       VehicleState, encode)
from codrive_cli.service.travel import euclidean_times

# locations on a line, 1 m/s: 0: x=0, 1: x=10, 2: x=50, 3: x=12, 4: x=40, 5: x=100, 6: x=95
XS = np.array([0, 10, 50, 12, 40, 100, 95], float)
T = euclidean_times(np.column_stack([XS, 0 * XS]), np.column_stack([XS, 0 * XS]), 1.0)


def test_new_rider_joins_the_vehicle_already_going_its_way():
    c = ServiceConstraints(capacity=4, max_wait_s=120, max_detour_ratio=1.5, max_delay_s=60)
    # rider 0 assigned to vehicle 0 (at x=0): 10 -> 50; new rider 1: 12 -> 40, on the way; vehicle 1 idle at x=100
    riders = Riders.build([1, 3], [2, 4], [0, 0], T, c)
    vehicles = [VehicleState(0, 0.0, 0), VehicleState(5, 0.0, 0)]
    fleet = FleetSchedules.build(vehicles, [encode([(0, PICKUP), (0, DROPOFF)]), []], 0)
    result = insert_riders(fleet, riders, np.array([1]), T, c)
    assert result.vehicle.tolist() == [0]
    assert result.schedules.schedule(0) == (Stop(0, PICKUP), Stop(1, PICKUP), Stop(1, DROPOFF), Stop(0, DROPOFF))
    # no extra delay for rider 0 (drop-off still at t=50); rider 1 waits 12 s and rides 28 s direct: added 12 s
    assert result.added_delay_s[0] == pytest.approx(12.0)
    alone = evaluate_schedule([(1, PICKUP), (1, DROPOFF)], vehicles[1], riders, T, c)
    assert alone.delay_s > result.added_delay_s[0]  # vehicle 1 would cost 88 s of waiting
    assert fleet.length.tolist() == [2, 0]  # input untouched


def fleet_vehicle(fleet, v):
    return VehicleState(int(fleet.location[v]), float(fleet.t_ready[v]), int(fleet.load[v]))


def test_riders_go_in_order_and_each_sees_the_previous_insertions():
    c = ServiceConstraints(capacity=1, max_wait_s=60, max_detour_ratio=1.0, max_delay_s=0)
    # two riders at x=95 -> 100; one idle vehicle at x=100 and one at x=0 (too far for max_wait 60)
    riders = Riders.build([6, 6], [5, 5], [0, 0], T, c)
    fleet = FleetSchedules.build([VehicleState(5, 0.0, 0), VehicleState(0, 0.0, 0)], [[], []], 0)
    result = insert_riders(fleet, riders, np.array([0, 1]), T, c)
    # rider 0 takes vehicle 0 (5 s away); rider 1 rides on vehicle 0 too, one after the other (capacity 1);
    # both orders cost the same total delay and the tie goes to the earliest insertion position
    assert result.vehicle.tolist() == [0, 0]
    assert result.schedules.schedule(0) == (Stop(1, PICKUP), Stop(1, DROPOFF), Stop(0, PICKUP), Stop(0, DROPOFF))
    assert evaluate_schedule(result.schedules.stops[0, :4], fleet_vehicle(fleet, 0), riders, T, c).feasible
    closed = insert_riders(fleet, riders, np.array([0, 1]), T, c, open_to_new=np.array([True, False]))
    assert closed.vehicle.tolist() == [0, 0]
    none_open = insert_riders(fleet, riders, np.array([0]), T, c, open_to_new=np.array([False, False]))
    assert none_open.vehicle.tolist() == [-1]
