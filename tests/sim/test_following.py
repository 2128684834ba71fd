"""Leader-aware references (sim/following.py): the stop line behind the vehicle ahead on the route, and a closed
loop in which a follower stops behind a standing car in its lane instead of swerving round it."""

import numpy as np
import pandas as pd
import pytest

from codrive_cli.config import validate
from codrive_cli.config.schema import Following, VehicleParams
from codrive_cli.roads.routing import make_route
from codrive_cli.sim.episode import run_episode
from codrive_cli.sim.following import leader_stop_lines
from support import tiny_scenario

VEHICLE = VehicleParams()
FRONT = 0.5 * (VEHICLE.length + VEHICLE.wheelbase)
REAR = VEHICLE.length - FRONT


class _Fleet:
    def __init__(self, states, routes):
        self.states = np.asarray(states, float)
        self.routes = routes
        self.progress = np.zeros(len(states), dtype=np.int64)
        self.start_at = np.zeros(len(states))

    def __len__(self):
        return len(self.states)


def _lines(states, cfg=Following(mode="leader")):
    route = make_route(np.array([[0.0, 0.0], [200.0, 0.0]]), step_m=1.0)
    return leader_stop_lines(_Fleet(states, [route] + [None] * (len(states) - 1)), cfg, VEHICLE, 0.0)


def test_the_stop_line_lies_a_gap_behind_a_standing_leader_and_further_on_for_a_moving_one():
    cfg = Following(mode="leader", gap_m=2.0, headway_s=1.0)
    (stop, _) = _lines([[10.0, 0.0, 0.0, 0.0], [30.0, 0.3, 0.05, 0.0]], cfg)
    assert stop == pytest.approx(30.0 - REAR - FRONT - 2.0, abs=1e-6)
    (stop, _) = _lines([[10.0, 0.0, 0.0, 5.0], [30.0, 0.3, 0.05, 4.0]], cfg)   # both moving
    assert stop == pytest.approx(30.0 - REAR - FRONT - 2.0 + 16.0 / (2 * VEHICLE.decel_comfort) - 5.0, abs=1e-6)


@pytest.mark.parametrize("other", [[30.0, 0.0, np.pi / 2, 5.0],      # crossing the route
                                   [30.0, 0.0, np.pi, 8.0],          # oncoming
                                   [30.0, -3.05, 0.0, 0.0],          # parked at the kerb beside the lane
                                   [5.0, 0.0, 0.0, 0.0],             # behind
                                   [60.0, 0.0, 0.0, 0.0]])           # beyond the look-ahead
def test_crossing_oncoming_parked_behind_or_far_vehicles_are_no_leader(other):
    assert np.isinf(_lines([[10.0, 0.0, 0.0, 5.0], other])[0])


def test_a_follower_stops_behind_a_standing_car_in_its_lane_without_leaving_it(tmp_path):
    sc = tiny_scenario(
        fleet={"size": 2, "scripted": [{"path": [[0, 0], [200, 0]], "start_speed": 8.0},
                                        {"path": [[60, 0], [200, 0]], "start_speed": 0.0, "start_delay_s": 100.0}]},
        requests={"model": "none"}, timing={"duration_s": 16.0}, planner={"name": "admm"},
        following={"mode": "leader"})
    result = run_episode(validate(sc), out_dir=tmp_path)
    assert result.summary["collisions"] == 0
    traj = pd.read_parquet(result.run_dir / "trajectories.parquet")
    follower = traj[traj["vehicle"] == 0]
    end = follower.iloc[-1]
    assert abs(end["v"]) < 0.2
    bumper_gap = 60.0 - REAR - (end["x"] + FRONT)
    assert 1.0 < bumper_gap < 4.0
    assert follower["y"].abs().max() < 0.3     # it stayed in its lane
