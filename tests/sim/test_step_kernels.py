"""The per-step stages' fast paths against the plain forms they replace: the feedback law's kernel against numpy,
the trajectory buffer against rows appended one step at a time, the fleet's references and occupancy against the
per-vehicle loop, the odometers, the stops reached and the step's means against numpy."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from codrive_cli.config import validate
from codrive_cli.io.stream import TableStream
from codrive_cli.planning.admm.dynamics import steer_limits
from codrive_cli.sim.feedback import AccelBox, feedback_controls
from codrive_cli.sim.fleet_kernels import at_stops, drive_odometers
from codrive_cli.sim.outputs import TRAJECTORY_COLUMNS, TrajectoryBuffer, _mean
from codrive_cli.sim.reference import sample_reference
from codrive_cli.sim.world import build_world
from support import tiny_scenario


def _numpy_feedback(states, plan_states, plan_controls, gains, steer, box):
    """The feedback law as numpy writes it (the reference)."""
    error = states - plan_states
    error[:, 2] = (error[:, 2] + np.pi) % (2 * np.pi) - np.pi
    u = plan_controls + np.einsum("nij,nj->ni", gains, error)
    u[:, 0] = np.clip(u[:, 0], -steer, steer)
    u[:, 1] = np.clip(u[:, 1], box.accel_min, box.accel_max)
    return u


@pytest.mark.parametrize("seed", range(6))
def test_feedback_kernel_is_bit_identical_to_numpy(seed):
    rng = np.random.default_rng(seed)
    n, H = int(rng.integers(50, 400)), 12
    plan_states = rng.normal(size=(n, H + 1, 4)) * [50.0, 50.0, 4.0, 5.0]
    plan_controls = rng.normal(size=(n, H, 2)) * [0.3, 2.0]
    gains = rng.normal(size=(n, H, 2, 4)) * 10.0 ** rng.uniform(-3, 2, (n, H, 2, 4))
    gains[rng.random(gains.shape) < 0.1] = 0.0
    j = int(rng.integers(0, H))
    states = plan_states[:, j] + rng.normal(size=(n, 4)) * 10.0 ** rng.uniform(-6, 1, (n, 4))
    states[:, 2] += rng.integers(-3, 4, n) * 2 * np.pi   # headings wound several turns
    states[rng.random(n) < 0.2, 3] = 0.0                 # standing: the widest steering bound
    on_plan = rng.random(n) < 0.2                        # exactly on the plan: every product a signed zero
    states[on_plan] = plan_states[on_plan, j]
    plan_controls[rng.random((n, H, 2)) < 0.2] = -0.0
    steer = steer_limits(states[:, 3], 0.6, 4.0, 2.8)
    box = AccelBox(-6.0, 3.0)
    fast = feedback_controls(states, plan_states, plan_controls, gains, j, steer, box)
    slow = _numpy_feedback(states.copy(), plan_states[:, j], plan_controls[:, j], gains[:, j], steer, box)
    assert np.array_equal(fast.view(np.int64), slow.view(np.int64))   # the sign of zero too
    assert np.any(fast[:, 1] == -6.0) and np.any(fast[:, 1] == 3.0) and np.any(np.abs(fast[:, 0]) == steer)


def test_trajectory_buffer_writes_the_rows_of_each_step_in_order(tmp_path):
    rng = np.random.default_rng(0)
    buffered = TableStream(tmp_path / "a.parquet", TRAJECTORY_COLUMNS, rows_per_part=25)
    direct = TableStream(tmp_path / "b.parquet", TRAJECTORY_COLUMNS, rows_per_part=25)
    buffer = TrajectoryBuffer(buffered)
    for k in range(40):
        rows = np.arange(8) if k % 3 == 0 else np.array([1, 5])
        states, controls = rng.normal(size=(len(rows), 4)), rng.normal(size=(len(rows), 2))
        buffer.append(0.1 * k, rows, states, controls)
        direct.append(t=np.full(len(rows), 0.1 * k), vehicle=rows, x=states[:, 0], y=states[:, 1],
                      theta=states[:, 2], v=states[:, 3], delta=controls[:, 0], a=controls[:, 1])
    buffer.hand_over()
    a, b = pd.read_parquet(buffered.close()), pd.read_parquet(direct.close())
    assert len(a) == 14 * 8 + 26 * 2
    pd.testing.assert_frame_equal(a, b)


def _loop_references(fleet, t, horizon, dt, stop_s):
    """The references as the per-vehicle loop built them (hold in place, else along the route)."""
    refs = np.empty((len(fleet), horizon + 1, 4))
    progress = fleet.progress.copy()
    for i in range(len(fleet)):
        route, state = fleet.routes[i], fleet.states[i]
        if route is None or t < fleet.start_at[i] - 1e-9:
            refs[i, :, :3], refs[i, :, 3] = state[:3], 0.0
            continue
        idx = route.locate(state[:2], int(progress[i]))
        progress[i] = idx
        refs[i] = sample_reference(route.xy, route.heading, route.s, fleet.caps[i], float(route.s[idx]),
                                   float(state[3]), horizon, dt, 0.7 * fleet.vehicle.accel_max, float(state[2]),
                                   float(stop_s[i]), fleet.vehicle.decel_comfort)
    return refs, progress


def test_fleet_references_equal_the_per_vehicle_loop():
    world = build_world(validate(tiny_scenario(fleet={"size": 6})))
    fleet, net = world.fleet, world.network
    rng = np.random.default_rng(2)
    for vid in (0, 2, 3, 5, 0, 2, 1, 5):   # routes replaced, one dropped: four routed, two stand without a route
        target = world.places.xy[rng.integers(len(world.places.xy))]
        route = net.route(fleet.states[vid, :2], target, float(fleet.states[vid, 2]))
        assert route is not None
        fleet.set_route(vid, route)
    fleet.set_route(1, None)
    fleet.start_at[3] = 50.0   # routed but not started yet: holds
    fleet.states[:, 3] = rng.uniform(0, 8, len(fleet))
    stop_s = np.array([np.inf, np.inf, 12.0, np.inf, np.inf, 3.0])
    for t in (10.0, 12.0):
        expected, progress = _loop_references(fleet, t, 20, 0.1, stop_s)
        refs = fleet.references(t, 20, 0.1, stop_s)
        assert np.array_equal(refs, expected)
        assert np.array_equal(fleet.progress, progress)
        fleet.states[:, :2] = expected[:, 15, :2]   # on along the routes: progress moves
    assert np.all(refs[[1, 3, 4], :, 3] == 0.0) and np.any(refs[[0, 2, 5], 1:, 3] > 0.0)
    assert np.any(fleet.progress > 0)


def test_occupancy_follows_boarding_and_alighting():
    world = build_world(validate(tiny_scenario(fleet={"size": 4})))
    fleet = world.fleet
    fleet.board(1, 7)
    fleet.board(1, 8)
    fleet.board(3, 9)
    fleet.alight(1, 7)
    fleet.alight(3, 9)
    assert fleet.onboard == [[], [8], [], []]
    assert fleet.occupied().tolist() == [bool(o) for o in fleet.onboard] == [False, True, False, False]


def test_seats_taken_equal_the_per_vehicle_sums():
    from codrive_cli.sim.rebalancing_stage import seats_taken
    world = build_world(validate(tiny_scenario(fleet={"size": 6})))
    fleet = world.fleet
    rng = np.random.default_rng(3)
    party = rng.integers(1, 4, 40)
    assert seats_taken(fleet, party).tolist() == [0] * 6
    for rid in range(12):
        fleet.board(int(rng.integers(0, 6)), rid)
    fleet.alight(fleet.ids[fleet.n_onboard > 0][0], fleet.onboard[fleet.ids[fleet.n_onboard > 0][0]][0])
    expected = [int(party[o].sum()) if o else 0 for o in fleet.onboard]
    seats = seats_taken(fleet, party)
    assert seats.dtype == np.int64 and seats.tolist() == expected and 0 in expected

def _fleet(rng: np.random.Generator, n: int, scale: float) -> tuple[np.ndarray, np.ndarray]:
    previous = np.column_stack((rng.normal(0, 300, (n, 2)), rng.uniform(-np.pi, np.pi, n), rng.normal(5, 4, n)))
    states = previous.copy()
    states[:, :2] += rng.normal(0, scale, (n, 2))
    states[::5, :2] = previous[::5, :2]   # some stand still
    return previous, states


@pytest.mark.parametrize("scale", [1e-4, 0.3, 1.4, 40.0])
def test_odometers_add_what_numpy_adds(scale):
    rng = np.random.default_rng(7)
    previous, states = _fleet(rng, 257, scale)
    n_onboard = rng.integers(0, 3, 257)
    odometer, empty = rng.uniform(0, 1e4, 257), rng.uniform(0, 1e4, 257)
    moved = np.hypot(*(states[:, :2] - previous[:, :2]).T)
    want_odometer, want_empty = odometer + moved, empty + np.where(n_onboard > 0, 0.0, moved)
    drive_odometers(previous, states, n_onboard, odometer, empty)
    assert np.array_equal(odometer, want_odometer)
    assert np.array_equal(empty, want_empty)
    assert np.all(empty[n_onboard > 0] == want_empty[n_onboard > 0])


@pytest.mark.parametrize("serve_speed", [None, 0.5, 3.0])
def test_at_stops_is_the_vectorised_test(serve_speed):
    rng = np.random.default_rng(11)
    n = 300
    states = np.column_stack((rng.uniform(0, 50, (n, 2)), rng.uniform(-3, 3, n), rng.normal(0, 2, n)))
    target = states[:, :2] + rng.normal(0, 4, (n, 2))
    target[::3] = np.nan                       # no stop
    target[::7] = states[::7, :2]              # exactly there
    radius = 5.0
    want = np.hypot(*(states[:, :2] - target).T) <= radius
    if serve_speed is not None:
        want &= np.abs(states[:, 3]) <= serve_speed
    got = at_stops(states, target, radius, math.nan if serve_speed is None else serve_speed)
    assert got.dtype == np.int64
    assert np.array_equal(got, np.flatnonzero(want))
    assert 0 < len(got) < n


def test_no_vehicle_at_a_stop():
    states = np.zeros((4, 4))
    assert at_stops(states, np.full((4, 2), np.nan), 5.0, math.nan).size == 0


def test_the_steps_mean_is_numpys():
    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 8, 9, 127, 128, 129, 1000):
        values = rng.normal(3, 5, (n, 4)) * 1e3
        for column in (values[:, 3], np.ascontiguousarray(values[:, 0])):   # a strided column, as the fleet's speeds
            assert _mean(column) == float(np.mean(column))
