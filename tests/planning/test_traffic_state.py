"""The traffic mechanisms' state across cycles (planning.traffic.state): how long each vehicle has stood, who crept
or backed off in the last cycle, how far each has reversed in its present lock and when it last did."""

import numpy as np

from codrive_cli.core.states import STANDING_SPEED
from codrive_cli.planning.base import TrafficReport
from codrive_cli.planning.traffic.state import TrafficState

IDS = np.array([0, 1, 2])


def _states(*speeds):
    return np.array([[0.0, 0.0, 0.0, v] for v in speeds])


def test_standing_time_counts_from_the_last_time_a_vehicle_moved():
    traffic = TrafficState.new(3)
    traffic.observe(0.0, _states(5.0, 0.0, -1.0))
    traffic.observe(4.0, _states(0.0, 0.0, 0.0))
    inputs = traffic.inputs(6.0)
    assert inputs["stood_s"].tolist() == [6.0, 6.0, 6.0]   # moving at 0 s, standing since
    traffic.observe(8.0, _states(0.0, STANDING_SPEED, -STANDING_SPEED))   # reversing counts as moving
    assert traffic.inputs(10.0)["stood_s"].tolist() == [10.0, 2.0, 2.0]
    assert np.isinf(traffic.inputs(10.0)["since_backoff_s"]).all()       # nobody ever backed off


def test_a_back_off_adds_up_over_cycles_of_one_lock_and_counts_afresh_once_the_vehicle_drives_on():
    traffic = TrafficState.new(3)
    first = traffic.update(2.0, IDS, TrafficReport(creeping=(2,), backing=(1,), backing_m=(1.5,)))
    assert first.creeping.tolist() == [2] and first.backing.tolist() == [1]
    again = traffic.update(4.0, IDS, TrafficReport(backing=(1,), backing_m=(1.0,)))
    assert again.backing.size == 0 and again.creeping.size == 0       # still backing: no new start
    assert traffic.backing.tolist() == [False, True, False] and not traffic.creeping.any()
    inputs = traffic.inputs(5.0)
    assert inputs["reversed_m"][1] == 2.5 and inputs["since_backoff_s"][1] == 1.0
    inputs["reversed_m"][1] = 0.0                                     # the problem gets a copy
    assert traffic.reversed_m[1] == 2.5
    traffic.observe(6.0, _states(0.0, -0.8, 0.0))                     # reversing: the lock goes on
    assert traffic.reversed_m[1] == 2.5
    traffic.observe(8.0, _states(0.0, 0.8, 0.0))                      # forward: a new lock starts from 0
    assert traffic.reversed_m[1] == 0.0 and traffic.backed_at[1] == 4.0
