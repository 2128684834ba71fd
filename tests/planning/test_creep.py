"""Locked vehicles creep past standing ones at body clearance (planning/traffic/creep.py, options `creep`)."""

from __future__ import annotations

import numpy as np

from codrive_cli.core.bicycle import step_fleet
from codrive_cli.metrics.boxes import pair_geometry
from codrive_cli.planning import PlanningProblem, make_planner
from codrive_cli.planning.traffic.creep import braking_poses, creeping_vehicles, keeps_clear, plan_clearance

BOX = (4.7, 1.8, 1.4)  # length, width, centre ahead of the rear axle [m] (the conftest vehicle)


def _controls(traj):
    return np.zeros((traj.shape[0], traj.shape[1] - 1, 2))


def _standing(x, y, heading=0.0, H=20):
    return np.tile([x, y, heading, 0.0], (H + 1, 1))


def test_plan_clearance_of_a_plan_passing_beside_a_standing_car_is_the_lateral_gap(line):
    plan = line(-10.0, 0.0, 0.0, 10.0)                 # 0 -> 20 m along y = 0, past a car at x = 5
    for offset in (2.5, 3.0, 4.0):
        gap = plan_clearance(plan, np.array([5.0, offset, 0.0, 0.0]), *BOX, 0.0)
        assert np.isclose(gap, offset - BOX[1])         # side by side: centre offset less one width


def test_plan_clearance_counts_the_braking_distance_past_the_plan_end():
    plan = _standing(0.0, 0.0)
    plan[:, 3] = 4.0                                    # ends at 4 m/s: 2 m to brake at 4 m/s^2
    ahead = np.array([10.0, 0.0, 0.0, 0.0])
    nose_to_tail = 10.0 - BOX[0]
    assert np.isclose(plan_clearance(plan, ahead, *BOX, 0.0), nose_to_tail)
    assert np.isclose(plan_clearance(plan, ahead, *BOX, 4.0), nose_to_tail - 2.0)


def test_keeps_clear_asks_for_the_clearance_or_no_closer_than_the_vehicle_stands():
    """Driving on beside a car it stands 0.3 m from (body to body) keeps clear; steering towards it, or passing a
    car it stands far from at 0.4 m, does not; from touching, only the full clearance will do."""
    ahead = _standing(0.0, 0.0)
    ahead[:, 0] = np.linspace(0.0, 4.0, 21)                      # straight on, 4 m
    beside = np.array([0.0, BOX[1] + 0.3, 0.0, 0.0])             # bodies 0.3 m apart
    assert keeps_clear(ahead, beside, BOX, 0.5, 0.0)
    towards = ahead.copy()
    towards[:, 1] = np.linspace(0.0, 0.2, 21)                    # drifts 0.2 m towards it
    assert not keeps_clear(towards, beside, BOX, 0.5, 0.0)
    far = np.array([2.0, BOX[1] + 0.4, 0.0, 0.0])
    passing = ahead.copy()
    passing[:, 1] = np.linspace(-2.0, 0.0, 21)                   # from 2.4 m away to 0.4 m beside it
    assert plan_clearance(passing[:1], far, *BOX, 0.0) > 0.5
    assert not keeps_clear(passing, far, BOX, 0.5, 0.0)
    assert keeps_clear(passing, far, BOX, 0.4 - 1e-3, 0.0)
    touching = np.array([0.0, BOX[1], 0.0, 0.0])
    assert not keeps_clear(ahead, touching, BOX, 0.5, 0.0)


def _passing(line):
    """Vehicle 0 stands and would drive past vehicle 1, standing 2.9 m to its left: bodies 1.1 m apart."""
    return np.stack([line(0.0, 0.0, 0.0, 3.0), _standing(6.0, 2.9)])


def test_a_blocked_standing_vehicle_creeps_only_when_eligible_and_clear(line):
    traj = _passing(line)
    traj[0, 0, 3] = 0.0
    near, violated = np.array([[0, 1]]), np.array([True])
    args = (0.5, BOX, 0.5, 4.0)
    creep = creeping_vehicles(traj, _controls(traj), near, violated, np.array([True, False]), *args)
    assert creep.moving.tolist() == [True, False] and creep.waiting.tolist() == [False, True]
    assert not creeping_vehicles(traj, _controls(traj), near, violated, np.array([False, False]),
                                 *args).moving.any()                                    # not stood long
    assert not creeping_vehicles(traj, _controls(traj), near, violated, np.array([True, False]), 0.5, BOX, 1.5,
                                 4.0).moving.any()
    moving = traj.copy()
    moving[1, :, 3] = 2.0                               # its partner moves: left to the cooperative solve
    assert not creeping_vehicles(moving, _controls(moving), near, violated, np.array([True, False]), *args).moving.any()
    into = traj.copy()
    into[1] = _standing(6.0, 0.0)                       # its plan runs into the car ahead
    assert not creeping_vehicles(into, _controls(into), near, violated, np.array([True, False]), *args).moving.any()
    both = creeping_vehicles(traj, _controls(traj), near, violated, np.array([True, True]), *args)
    assert both.moving.tolist() == [True, False]        # partners never creep together


def test_no_creep_into_a_standing_car_whose_own_plan_drives_off(line):
    """Vehicle 2 stands in the way but plans to leave: it may yet be held still, so its pose is what counts."""
    traj = np.concatenate([_passing(line), line(8.5, 0.0, 0.0, 10.0)[None]])
    traj[:, 0, 3] = 0.0
    near, violated = np.array([[0, 1], [0, 2]]), np.array([True, False])
    eligible = np.array([True, False, False])
    assert not creeping_vehicles(traj, _controls(traj), near, violated, eligible, 0.5, BOX, 0.5, 4.0).moving.any()
    traj[2] = _standing(30.0, 0.0)                      # further on, out of the way
    assert creeping_vehicles(traj, _controls(traj), near, violated, eligible, 0.5, BOX, 0.5,
                             4.0).moving.tolist() == [True, False, False]


def _drive(planner, states, refs_of, cycles, dt=0.1, H=20):
    """Closed loop: plan, apply each plan's controls with its gains for H steps; returns the states at each step."""
    still_since = np.zeros(len(states))
    creeping = np.zeros(len(states), dtype=bool)
    log = [states.copy()]
    for c in range(cycles):
        t = c * H * dt
        still_since[np.abs(states[:, 3]) >= 0.5] = t
        plan = planner.plan(PlanningProblem(states.copy(), refs_of(states), np.arange(len(states)), dt, t,
                                            stood_s=t - still_since, creeping=creeping))
        creeping = np.isin(np.arange(len(states)), plan.traffic.creeping)
        for k in range(H):
            err = states - plan.states[:, k]
            err[:, 2] = (err[:, 2] + np.pi) % (2 * np.pi) - np.pi
            u = plan.controls[:, k] + np.einsum("nij,nj->ni", plan.gains[:, k], err)
            states = step_fleet(states, u, dt, 2.8, 0.0)
            log.append(states.copy())
    return np.array(log)


def test_a_vehicle_locked_beside_a_standing_car_creeps_past_it_and_never_touches_it(vehicle, timing, line):
    """Without creep the ellipse holds vehicle 0 behind the standing car for ever; with it, 0 edges past."""
    def refs_of(states):
        ahead = line(states[0, 0], 0.0, 0.0, 3.0)
        return np.stack([ahead, _standing(6.0, 2.9)])

    start = np.array([[0.0, 0.0, 0.0, 0.0], [6.0, 2.9, 0.0, 0.0]])
    locked = _drive(make_planner("admm", {}, vehicle, timing), start, refs_of, 6)
    assert locked[-1, 0, 0] < 1.0
    freed = _drive(make_planner("admm", {"creep": {"after_s": 4.0}}, vehicle, timing), start, refs_of, 6)
    assert freed[-1, 0, 0] > 15.0                        # past the car by the end
    assert freed[:, 0, 0].min() >= -1e-9 and (np.diff(freed[:, 0, 0]) >= -1e-9).all()   # forward only
    gaps = [pair_geometry(s, *BOX).min_gap for s in freed]
    assert min(gaps) >= 0.5 - 1e-6


def test_pursuit_follows_a_curved_path_from_rest_where_the_tracking_plan_barely_turns(vehicle, timing):
    from codrive_cli.planning.traffic.creep import CREEP_LOOKAHEAD_M, pursuit_plan
    from codrive_cli.planning.admm.ilqr import solve_tracking

    radius, H, dt = 8.0, 20, 0.1
    s = np.minimum(np.arange(H + 1) * dt, 1.0) * np.arange(H + 1) * dt * 2.0 + 0.5   # a ramp to 2 m/s from rest
    angle = s / radius
    ref = np.column_stack([radius * np.sin(angle), radius * (1 - np.cos(angle)), angle,
                           np.minimum(np.arange(H + 1) * dt * 2.0, 2.0)])
    state = np.array([0.0, 0.0, 0.0, 0.0])
    states, controls = pursuit_plan(state, ref, 2.0, 1.0, dt, 2.8, 0.6, CREEP_LOOKAHEAD_M)
    off_path = np.abs(np.hypot(states[:, 0], states[:, 1] - radius) - radius)
    assert off_path.max() < 0.15 and states[-1, 2] > 0.15                   # on the circle, turning with it
    assert states[:, 3].max() <= 2.0 + 1e-9 and states[:, 3].min() >= 0.0
    assert np.abs(controls[:, 0]).max() <= 0.6
    tracked = solve_tracking(state[None], ref[None], (1.0, 1.0, 0.0, 0.1), (10.0, 0.1), np.array([-0.6, -5.0]),
                             np.array([0.6, 3.0]), dt, 2.8).states[0]
    assert tracked[-1, 2] < 0.5 * states[-1, 2]                           # the paper's steering weight


def test_two_standing_neighbours_never_creep_in_the_same_cycle(line):
    """0 and 1 stand side by side, each locked by a standing car ahead of it, and their own plans converge: judged
    against each other's poses both would pass, so only the first in index order creeps."""
    H = 20
    traj = np.stack([line(0.0, 0.0, 0.0, 2.0), line(0.0, 3.6, 0.0, 2.0), _standing(6.0, -2.9), _standing(6.0, 6.5)])
    traj[:, 0, 3] = 0.0
    traj[0, :, 1] = np.linspace(0.0, 0.9, H + 1)            # 0 drifts towards 1, 1 towards 0
    traj[1, :, 1] = np.linspace(3.6, 2.7, H + 1)
    near = np.array([[0, 1], [0, 2], [1, 3]])
    violated = np.array([False, True, True])
    eligible = np.array([True, True, False, False])
    creep = creeping_vehicles(traj, _controls(traj), near, violated, eligible, 0.5, BOX, 0.5, 4.0)
    assert creep.moving.tolist() == [True, False, False, False]
    apart = np.array([[0, 2], [1, 3]])                      # far enough apart not to be neighbours: both creep
    creep = creeping_vehicles(traj, _controls(traj), apart, np.array([True, True]), eligible, 0.5, BOX, 0.5, 4.0)
    assert creep.moving.tolist() == [True, True, False, False]


def test_no_creep_towards_where_a_vehicle_coming_the_other_way_would_brake_to_rest(line):
    """Vehicle 2 drives towards the locked vehicle 0 at 6 m/s; braking now at 4 m/s^2 it stands 4.5 m on. A
    creeping car is a fixed obstacle that others can only brake for (Helsinki, 1,000 taxis: one braked to rest
    0.4 m ahead of a creeping car at 2 m/s), so 0 creeps only if its plan keeps clear of every such stop."""
    near, violated = np.array([[0, 1], [0, 2]]), np.array([True, False])
    eligible = np.array([True, False, False])
    for start_x, creeps in ((16.0, False), (40.0, True)):
        traj = np.concatenate([_passing(line), line(start_x, 0.0, np.pi, 6.0)[None]])
        traj[:2, 0, 3] = 0.0
        stop = braking_poses(traj[2, 0], 4.0)[-1]
        assert stop[0] == start_x - 4.5 and stop[3] == 0.0
        ahead = plan_clearance(traj[0], stop, *BOX, 4.0)
        assert (ahead >= 0.5) is creeps                  # the creep plan, braked to rest, against that stop
        creep = creeping_vehicles(traj, _controls(traj), near, violated, eligible, 0.5, BOX, 0.5, 4.0)
        assert creep.moving.tolist() == [creeps, False, False]
