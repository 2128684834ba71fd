"""Locked vehicles back off to let another through (planning/traffic/backoff.py, options `backoff`)."""

from __future__ import annotations

import numpy as np
import pytest

from codrive_cli.core.bicycle import step_fleet
from codrive_cli.metrics.boxes import pair_geometry
from codrive_cli.planning import PlanningProblem, make_planner
from codrive_cli.planning.traffic.backoff import (BackoffParams, backing_vehicles, cycle_reach_m, queue_behind,
                                                  reverse_plan)

BOX = (4.7, 1.8, 1.4)  # length, width, centre ahead of the rear axle [m] (the conftest vehicle)
H, DT, WHEELBASE = 20, 0.1, 2.8


@pytest.mark.parametrize("distance", [0.3, 0.6, 0.85])
def test_a_reverse_plan_goes_straight_back_rest_to_rest_within_its_limits(distance):
    speed, accel = 1.0, 1.0
    assert distance <= cycle_reach_m(speed, accel, H * DT)
    states, controls = reverse_plan(np.array([5.0, 2.0, 0.3, 0.0]), distance, speed, accel, DT, H, WHEELBASE)
    back = np.hypot(states[-1, 0] - 5.0, states[-1, 1] - 2.0)
    assert back == pytest.approx(distance, abs=0.05)
    assert np.allclose(states[:, 2], 0.3) and (controls[:, 0] == 0.0).all()          # straight
    ahead = (states[-1, 0] - 5.0) * np.cos(0.3) + (states[-1, 1] - 2.0) * np.sin(0.3)
    assert ahead < 0.0                                                                 # backwards
    assert states[:, 3].min() >= -speed - 1e-9 and np.abs(controls[:, 1]).max() <= accel + 1e-9
    assert abs(states[-1, 3]) < 1e-9                                                   # stands at the end


def test_cycle_reach_is_the_trapezoid_and_the_triangle_less_a_margin():
    assert cycle_reach_m(1.0, 1.0, 2.0) == pytest.approx(0.9 * 1.0 * (2.0 - 1.0))     # 1 s up, 1 s down
    assert cycle_reach_m(5.0, 1.0, 2.0) == pytest.approx(0.9 * 1.0 * 2.0 ** 2 / 4.0)  # never at top speed


def _arc_then_straight(x, y, heading, radius, n=400, ds=0.1):
    """(n, 3) [x, y, theta] path: a left quarter circle of radius [m] from the pose, then straight on."""
    cx, cy = x - radius * np.sin(heading), y + radius * np.cos(heading)
    quarter = radius * np.pi / 2
    out = []
    for s in np.arange(n) * ds:
        a = heading + min(s, quarter) / radius
        px, py = cx + radius * np.sin(a), cy - radius * np.cos(a)
        e = max(s - quarter, 0.0)
        out.append([px + e * np.cos(a), py + e * np.sin(a), a])
    return np.array(out), ds


def _follow(path, ds, state, top_speed, accel=2.0):
    """(H+1, 4) reference along path from its point nearest to state, speeding up from the state's speed."""
    i = int(np.argmin(np.hypot(*(path[:, :2] - state[:2]).T)))
    out, s, v = np.empty((H + 1, 4)), i * ds, max(state[3], 0.0)
    for k in range(H + 1):
        out[k] = [*path[min(int(round(s / ds)), len(path) - 1)], v]
        s, v = s + v * DT, min(top_speed, v + accel * DT)
    return out


# Vehicle 0 drives east along y = 0; vehicle 1 faces it 1.4 m nose to nose, 0.2 m to the side, and turns left
# (south) across vehicle 0's nose. Each body is in the other's way, so neither can creep.
STRAIGHT = _arc_then_straight(0.0, 0.0, 0.0, 1e6)
TURN = _arc_then_straight(8.9, 0.2, np.pi, 5.0)
START = np.array([[0.0, 0.0, 0.0, 0.0], [8.9, 0.2, np.pi, 0.0]])


def _refs(states, paths):
    return np.stack([_follow(*path, state, 3.0) for path, state in zip(paths, states)])


def _drive(planner, cycles, start=START, paths=(STRAIGHT, TURN)):
    """Closed loop as the plan stage runs it: stood_s, creeping, the distance reversed per lock and the time since
    the last back-off carried from cycle to cycle; the planned reverse speeds let through by the step."""
    n, states = len(start), start.copy()
    still, creeping = np.zeros(n), np.zeros(n, dtype=bool)
    reversed_m, backed_at = np.zeros(n), np.full(n, -np.inf)
    log, backed = [states.copy()], []
    for c in range(cycles):
        t = c * H * DT
        still[np.abs(states[:, 3]) >= 0.5] = t
        reversed_m[states[:, 3] >= 0.5] = 0.0
        plan = planner.plan(PlanningProblem(states.copy(), _refs(states, paths), np.arange(n), DT, t, stood_s=t - still,
                                            creeping=creeping, reversed_m=reversed_m.copy(),
                                            since_backoff_s=t - backed_at))
        creeping = np.isin(np.arange(n), plan.traffic.creeping)
        backing = np.array(plan.traffic.backing, dtype=np.int64)
        reversed_m[backing] += plan.traffic.backing_m
        backed_at[backing] = t
        backed += plan.traffic.backing
        floor = np.zeros(n)
        floor[backing] = plan.states[backing, :, 3].min(axis=1) - 0.1
        for k in range(H):
            err = states - plan.states[:, k]
            err[:, 2] = (err[:, 2] + np.pi) % (2 * np.pi) - np.pi
            states = step_fleet(states, plan.controls[:, k] + np.einsum("nij,nj->ni", plan.gains[:, k], err), DT,
                                WHEELBASE, floor)
            log.append(states.copy())
    return np.array(log), backed


def test_two_vehicles_locked_nose_to_nose_stay_locked_with_creep_alone(vehicle, timing):
    options = {"creep": {"after_s": 4.0}, "tracking": {"R": (0.5, 0.1)}}
    log, backed = _drive(make_planner("admm", options, vehicle, timing), 12)
    assert np.abs(log[-1, :, :2] - START[:, :2]).max() < 0.1 and not backed
    assert log[:, :, 3].min() >= 0.0


def test_one_of_two_locked_vehicles_backs_off_the_other_passes_and_both_go_on(vehicle, timing):
    options = {"creep": {"after_s": 4.0}, "backoff": {"after_s": 6.0, "distance_m": 5.0}, "tracking": {"R": (0.5, 0.1)}}
    log, backed = _drive(make_planner("admm", options, vehicle, timing), 14)
    assert set(backed) == {0}                                      # the first in index order with room behind
    assert -5.0 - 1e-6 <= log[:, 0, 0].min() < -1.0               # it reversed, no further than backoff.distance_m
    assert log[:, 0, 3].min() >= -1.0 - 1e-6                       # no faster than backoff.speed
    assert log[:, 1, 3].min() >= 0.0                               # the other never reverses
    assert log[-1, 1, 1] < -10.0 and log[-1, 0, 0] > 10.0          # through the turn, and on past the spot
    assert min(pair_geometry(s, *BOX).min_gap for s in log) >= 0.5 - 1e-6


# Vehicle 0's queue: two cars standing behind it, 0.7 and 1.9 m apart (rear axles 4.7 m + the gap apart); and
# one 0.3 m behind vehicle 1, bound for the same turn.
QUEUE = np.array([[-5.4, 0.0, 0.0, 0.0], [-12.0, 0.0, 0.0, 0.0]])
BEHIND_TURN = np.array([[8.9 + 5.0, 0.2, np.pi, 0.0]])
INTO_TURN = (np.concatenate([np.column_stack([8.9 + 5.0 - 0.1 * np.arange(50), np.full(50, 0.2), np.full(50, np.pi)]),
                             TURN[0]]), TURN[1])


@pytest.mark.parametrize("queue", [1, 3])
def test_a_locked_vehicle_backs_off_with_the_queue_close_behind_it(vehicle, timing, queue):
    """Vehicle 0's way back runs into the car 0.7 m behind it, and vehicle 1's into the one 0.3 m behind it. Alone
    (backoff.queue 1) neither can back off and the pair stays locked; with its queue (3) the cars behind vehicle 0
    go back with it, the turn gets through, and all go on."""
    options = {"creep": {"after_s": 4.0}, "backoff": {"after_s": 6.0, "distance_m": 5.0, "queue": queue},
               "tracking": {"R": (0.5, 0.1)}}
    start = np.concatenate([START, QUEUE, BEHIND_TURN])
    log, backed = _drive(make_planner("admm", options, vehicle, timing), 18, start,
                         (STRAIGHT, TURN, STRAIGHT, STRAIGHT, INTO_TURN))
    assert min(pair_geometry(s, *BOX).min_gap for s in log) >= 0.3 - 1e-6      # as close as any two stood
    if queue == 1:
        assert not backed and np.abs(log[-1, :, :2] - start[:, :2]).max() < 0.1
        return
    assert {0, 2} <= set(backed) and not {1, 4} & set(backed)
    assert log[:, 1, 3].min() >= 0.0                               # the turn never reverses
    assert log[-1, 1, 1] < -10.0 and log[-1, 0, 0] > 5.0           # through the turn, and the queue goes on


def _locked_pair():
    """Tracking plans of the nose-to-nose pair: 0 stands, 1's plan drives into 0's body."""
    traj = np.zeros((2, H + 1, 4))
    traj[0] = START[0]
    traj[1] = START[1]
    traj[1, :, 0] = np.linspace(8.9, 5.5, H + 1)
    traj[1, :, 1] = np.linspace(0.2, -1.0, H + 1)
    traj[1, :, 2] = np.linspace(np.pi, np.pi + 0.5, H + 1)
    traj[1, 1:, 3] = 1.5
    return traj


def _params(room):
    return BackoffParams(room_m=np.asarray(room, float), speed=1.0, accel=1.0, clearance=0.5, brake_decel=4.0, dt=DT,
                         wheelbase=WHEELBASE)


def test_backing_off_needs_eligibility_room_behind_and_a_partner_it_frees():
    traj = _locked_pair()
    near, violated = np.array([[0, 1]]), np.array([True])
    busy = np.zeros(2, dtype=bool)
    eligible = np.array([True, False])
    back = backing_vehicles(traj, near, violated, eligible, busy, 0.5, BOX, _params([5.0, 5.0]))
    assert back.vehicles.tolist() == [0] and back.waiting.tolist() == [False, True]
    assert 0.0 < back.distance[0] <= cycle_reach_m(1.0, 1.0, H * DT) + 1e-9
    assert (back.states[0, :, 3] <= 1e-12).all()
    assert not len(backing_vehicles(traj, near, violated, np.zeros(2, bool), busy, 0.5, BOX,
                                    _params([5.0, 5.0])).vehicles)                     # not stood long enough
    assert not len(backing_vehicles(traj, near, violated, eligible, busy, 0.5, BOX, _params([0.2, 5.0])).vehicles)
    assert not len(backing_vehicles(traj, near, violated, eligible, np.array([False, True]), 0.5, BOX,
                                    _params([5.0, 5.0])).vehicles)                     # its partner creeps
    behind = np.concatenate([traj, np.tile([-6.0, 0.0, 0.0, 0.0], (1, H + 1, 1))])      # a car 0.6 m behind it
    near3 = np.array([[0, 1], [0, 2]])
    assert not len(backing_vehicles(behind, near3, np.array([True, False]), np.array([True, False, False]),
                                    np.zeros(3, bool), 0.5, BOX, _params([5.0, 5.0, 5.0])).vehicles)


def test_the_queue_behind_goes_back_with_it_each_car_no_further_than_the_gap_ahead_allows():
    traj = _locked_pair()
    behind = np.concatenate([QUEUE, [[-25.0, 0.0, 0.0, 0.0]]])          # 0.7, 1.9 and 8.3 m gaps
    traj5 = np.concatenate([traj, np.repeat(behind[:, None], H + 1, axis=1)])
    near = np.array([[0, 1], [0, 2], [2, 3], [3, 4]])
    violated = np.array([True, False, False, False])
    eligible = np.array([True, False, False, False, False])

    def back_with(queue=3, trails=np.ones(5, bool), traj=traj5):
        params = _params(np.full(5, 5.0))._replace(queue=queue, trails=trails)
        return backing_vehicles(traj, near, violated, eligible, np.zeros(5, bool), 0.5, BOX, params)

    back = back_with()
    order = back.vehicles.tolist()
    assert order[:2] == [0, 2] and 1 not in order and 4 not in order
    assert (np.diff(back.distance) <= 1e-9).all() and back.distance[1] > 0.0   # no car further back than the one ahead
    for a, b in zip(back.states, back.states[1:]):
        gaps = [pair_geometry(np.stack([x, y]), *BOX).min_gap for x, y in zip(a, b)]
        assert min(gaps) >= min(0.5, gaps[0]) - 1e-6                 # each gap closes to 0.5 m at most
    assert back.waiting[1] and not back.waiting[order].any()
    assert not len(back_with(queue=1).vehicles)                       # alone it has no room
    assert not len(back_with(trails=np.array([True, True, False, True, True])).vehicles)   # car 2 may not trail
    turned = traj5.copy()
    turned[2, :, 2] = 0.5                                             # car 2 stands across, not in line
    assert not len(back_with(traj=turned).vehicles)


@pytest.mark.parametrize("turn,in_line", [(0.0, True), (-0.5, True), (0.6, True), (-1.0, False), (1.0, False)])
def test_the_car_behind_one_standing_tilted_or_round_a_turn_backs_off_with_it_but_not_one_across(turn, in_line):
    """Vehicle 0 stands tilted 0.3 rad in its lane and must go 1 m back. The car 0.6 m behind it, with vehicle 0's
    rear axle 5.4 m straight ahead of its own, is in line whether it stands straight in the lane (1.6 m off vehicle
    0's axis) or turned by 0.5-0.6 rad (a queue round a turn), and backs off with it (alone it has no room); turned
    by 1 rad it stands across and nobody backs off."""
    heading = 0.3 + turn
    follower = [-5.4 * np.cos(heading), -5.4 * np.sin(heading), heading, 0.0]
    traj = np.repeat(np.array([[0.0, 0.0, 0.3, 0.0], follower])[:, None], H + 1, axis=1)
    params = _params([5.0, 5.0])._replace(queue=2, trails=np.ones(2, bool))
    queue = queue_behind(traj, np.array([[0, 1]]), 0, 1.0, np.ones(2, bool), BOX, params)
    if not in_line:
        assert queue is None
        return
    assert [q for q, _ in queue] == [0, 1] and 0.0 < queue[1][1] <= 1.0 + 1e-9
    assert queue_behind(traj, np.array([[0, 1]]), 0, 1.0, np.ones(2, bool), BOX, params._replace(queue=1)) is None


def test_a_vehicle_standing_close_beside_another_may_still_back_away_along_it():
    """Knots brake to rest a few decimetres apart. A car standing 0.3 m beside vehicle 0, parallel to it, is no
    closer all the way back: vehicle 0 backs off all the same (it did not while the way back had to keep 0.5 m
    to everyone, and a three-car knot in a junction box stood for the rest of an hour)."""
    traj, gap = _locked_pair(), 0.3
    beside = np.tile([0.0, -(1.8 + gap), 0.0, 0.0], (1, H + 1, 1))
    traj3 = np.concatenate([traj, beside])
    near3, violated3 = np.array([[0, 1], [0, 2]]), np.array([True, False])
    back = backing_vehicles(traj3, near3, violated3, np.array([True, False, False]), np.zeros(3, bool), 0.5, BOX,
                            _params([5.0, 5.0, 5.0]))
    assert back.vehicles.tolist() == [0] and back.distance[0] > 0.0
    gaps = [pair_geometry(np.stack([s, beside[0, 0]]), *BOX).min_gap for s in back.states[0]]
    assert min(gaps) >= gap - 1e-6                                  # never closer than it stood
    behind = np.concatenate([traj, np.tile([-4.7 - 0.3, 0.0, 0.0, 0.0], (1, H + 1, 1))])   # 0.3 m behind it
    assert not len(backing_vehicles(behind, near3, violated3, np.array([True, False, False]), np.zeros(3, bool),
                                    0.5, BOX, _params([5.0, 5.0, 5.0])).vehicles)      # backing would close it


@pytest.mark.parametrize("since_s,stands", [(2.0, True), (5.9, True), (6.1, False), (np.inf, False)])
def test_a_vehicle_that_backed_off_stands_for_the_yield_before_driving_on(vehicle, timing, since_s, stands):
    """The partner goes first: within backoff.yield_s of its back-off the vehicle neither drives on nor creeps,
    though its road ahead is clear."""
    options = {"creep": {"after_s": 4.0}, "backoff": {"after_s": 6.0, "yield_s": 6.0}}
    planner = make_planner("admm", options, vehicle, timing)
    states = np.array([[0.0, 0.0, 0.0, 0.0], [-40.0, 3.5, 0.0, 0.0]])
    refs = np.stack([_follow(*STRAIGHT, states[0], 3.0), _follow(*STRAIGHT, states[1], 3.0)])
    refs[1, :, 1] = 3.5
    plan = planner.plan(PlanningProblem(states, refs, np.arange(2), DT, 100.0, stood_s=np.array([since_s, 0.0]),
                                        creeping=np.zeros(2, dtype=bool), reversed_m=np.array([2.0, 0.0]),
                                        since_backoff_s=np.array([since_s, np.inf])))
    assert (np.abs(plan.states[0, -1, 0]) < 1e-6) == stands
    assert plan.states[1, -1, 0] > -40.0 + 1.0        # the other vehicle drives
