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


def _reference_stop_lines(fleet, cfg, vehicle, t):
    """The rule as first written, in numpy and Python loops over a k-d tree: what the kernel must reproduce."""
    from scipy.spatial import cKDTree

    from codrive_cli.sim.following import LANE_HALF_WIDTH_M, SAME_WAY_RAD, SAMPLE_M

    n = len(fleet)
    stop = np.full(n, np.inf)
    states = fleet.states
    front_m = 0.5 * (vehicle.length + vehicle.wheelbase)
    rear_m = vehicle.length - front_m
    owners, s_at, xy_at, heading_at = [], [], [], []
    for i in range(n):
        route = fleet.routes[i]
        if route is None or len(route.xy) < 2 or t < fleet.start_at[i] - 1e-9:
            continue
        s_now = route.s[route.locate(states[i, :2], int(fleet.progress[i]))]
        s = np.arange(s_now + 0.5, min(s_now + cfg.look_ahead_m, route.length) + 1e-9, SAMPLE_M)
        if not len(s):
            continue
        owners.append(np.full(len(s), i))
        s_at.append(s)
        xy_at.append(np.column_stack((np.interp(s, route.s, route.xy[:, 0]), np.interp(s, route.s, route.xy[:, 1]))))
        heading_at.append(np.interp(s, route.s, route.heading))
    if not owners:
        return stop
    owner, s_at = np.concatenate(owners), np.concatenate(s_at)
    xy_at, heading_at = np.concatenate(xy_at), np.concatenate(heading_at)
    hits = cKDTree(states[:, :2]).query_ball_point(xy_at, LANE_HALF_WIDTH_M)
    a = vehicle.decel_comfort
    for p in np.argsort(owner * 1e6 + s_at, kind="stable"):
        i = owner[p]
        if np.isfinite(stop[i]):
            continue
        for j in hits[p]:
            if j == i or abs((states[j, 2] - heading_at[p] + np.pi) % (2 * np.pi) - np.pi) > SAME_WAY_RAD:
                continue
            v_lead, v_own = max(states[j, 3], 0.0), max(states[i, 3], 0.0)
            along = (states[j, 0] - xy_at[p, 0]) * np.cos(heading_at[p]) + (states[j, 1] - xy_at[p, 1]) * np.sin(
                heading_at[p])
            stop[i] = (s_at[p] + along - rear_m - front_m - cfg.gap_m + v_lead * v_lead / (2.0 * a)
                       - cfg.headway_s * v_own)
            break
    return stop


@pytest.mark.parametrize("seed", range(6))
def test_the_kernel_gives_the_reference_stop_lines_to_the_bit_on_random_traffic(seed):
    # Vehicles crowd a few curved routes (some short, one of a single point), beside them, across them and on
    # them both ways, some not started yet. Every other call the fleet gets new routes, in between it moves on
    # along them (the packed windows of its routes, kept short here, move with it).
    from codrive_cli.sim.following import routes_ahead_m
    from codrive_cli.sim.route_pack import RoutePack

    rng = np.random.default_rng(seed)
    n = 80
    routes = []
    for _ in range(6):
        length = rng.uniform(3.0, 300.0)
        u = np.linspace(0.0, 1.0, 12)
        bend = rng.uniform(-0.02, 0.02)
        points = np.column_stack((length * u, bend * (length * u) ** 2)) + rng.uniform(0.0, 20.0, 2)
        routes.append(make_route(points, step_m=rng.uniform(0.5, 1.5)))
    routes.append(make_route(np.array([[5.0, 5.0]])))
    packed, leaders = RoutePack(n, routes_ahead_m(Following(look_ahead_m=60.0)), spare_m=5.0), 0
    for call in range(6):
        if call % 2 == 0:
            fleet_routes = [routes[k] if k < len(routes) else None for k in rng.integers(0, len(routes) + 2, n)]
            at = [routes[rng.integers(0, len(routes) - 1)] for _ in range(n)]
            at = [(route, rng.integers(0, len(route.s))) for route in at]
            progress = np.array([0 if r is None else rng.integers(0, len(r.s)) for r in fleet_routes])
        else:
            at = [(route, min(k + rng.integers(0, 30), len(route.s) - 1)) for route, k in at]
            progress = np.array([0 if r is None else min(p + rng.integers(0, 30), len(r.s) - 1)
                                 for r, p in zip(fleet_routes, progress)])
        states = np.zeros((n, 4))
        for i, (route, k) in enumerate(at):
            states[i, :2] = route.xy[k] + rng.normal(0.0, 0.8, 2)
            states[i, 2] = route.heading[k] + rng.choice([0.0, 0.0, np.pi, np.pi / 2]) + rng.normal(0.0, 0.5)
            states[i, 3] = rng.uniform(-1.0, 12.0)
        fleet = _Fleet(states, fleet_routes)
        fleet.progress = progress
        fleet.start_at = rng.choice([0.0, 5.0], n)
        cfg = Following(mode="leader", gap_m=rng.uniform(0.5, 3.0), headway_s=rng.uniform(0.0, 1.5),
                        look_ahead_m=rng.uniform(5.0, 60.0))
        expected = _reference_stop_lines(fleet, cfg, VEHICLE, 2.0)
        np.testing.assert_array_equal(leader_stop_lines(fleet, cfg, VEHICLE, 2.0, packed), expected)
        np.testing.assert_array_equal(leader_stop_lines(fleet, cfg, VEHICLE, 2.0), expected)
        leaders += np.isfinite(expected).sum()
    assert leaders >= 30


@pytest.mark.parametrize("seed", range(4))
def test_the_kernel_gives_the_reference_stop_lines_on_sparse_traffic(seed):
    # Vehicles far apart, each with a few others ahead on its route, near and beyond its look-ahead, some drivers
    # metres off their routes: the coarse grid skips only those with nobody within reach.
    rng = np.random.default_rng(seed)
    states, fleet_routes, progress = [], [], []
    for _ in range(25):
        corner = rng.uniform(0.0, 3000.0, 2)
        turn = rng.uniform(-1.0, 1.0)
        route = make_route(corner + np.array([[0.0, 0.0], [150.0, 0.0], [150.0 + 100.0 * np.cos(turn),
                                                                        100.0 * np.sin(turn)]]), step_m=1.0)
        k = int(rng.integers(0, len(route.s) // 2))
        for ahead in [0.0, *rng.uniform(0.0, 80.0, int(rng.integers(0, 3)))]:
            j = min(int(np.searchsorted(route.s, route.s[k] + ahead)), len(route.s) - 1)
            states.append([*(route.xy[j] + rng.normal(0.0, 3.0 if ahead == 0.0 else 0.5, 2)),
                           route.heading[j] + rng.normal(0.0, 0.3), rng.uniform(0.0, 12.0)])
            fleet_routes.append(route if ahead == 0.0 or rng.random() < 0.5 else None)
            progress.append(k if ahead == 0.0 else 0)
    fleet = _Fleet(np.array(states), fleet_routes)
    fleet.progress = np.array(progress, np.int64)
    cfg = Following(mode="leader", look_ahead_m=float(rng.uniform(20.0, 60.0)))
    expected = _reference_stop_lines(fleet, cfg, VEHICLE, 2.0)
    np.testing.assert_array_equal(leader_stop_lines(fleet, cfg, VEHICLE, 2.0), expected)
    assert 0 < np.isfinite(expected).sum() < sum(r is not None for r in fleet_routes)
