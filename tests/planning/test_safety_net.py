"""Safety of the plans: the speed floor in every planner, held vehicles as obstacles, the braking safety net."""

from types import SimpleNamespace

import numpy as np
import pytest

from codrive_cli.planning import PlanningProblem, make_planner
from codrive_cli.planning.admm.collision import make_geometry, pair_values
from codrive_cli.planning.cooperative import interaction_blocks
from codrive_cli.planning.grouping import RuleGrouping, UnionOf, merge_groups, with_rule_net
from codrive_cli.planning.traffic.safety import max_displacement

CLEARANCE = make_geometry((2.68, -0.28), (4.275, 2.375), 1.4, 0.0)  # margin 0: the model's shapes touch at 0


class Fixed:
    """An external (VLM-like) grouping that returns given id lists."""

    def __init__(self, groups):
        self._groups = groups

    def groups(self, problem):
        return self._groups


def _backwards(line):
    """Two vehicles 9 m apart on a lane at 1 m/s whose references lie 4 m behind them and stand still there."""
    refs = np.stack([line(-4.0, 0, 0.0, 0.0), line(5.0, 0, 0.0, 0.0)])
    states = np.array([[0.0, 0, 0, 1.0], [9.0, 0, 0, 1.0]])
    return PlanningProblem(states, refs, np.array([3, 7]), 0.1)


@pytest.mark.parametrize("name", ["independent", "admm", "centralized"])
def test_no_planner_reverses_at_the_default_speed_floor(name, vehicle, timing, line):
    if name == "centralized":
        pytest.importorskip("casadi")
    problem = _backwards(line)
    plan = make_planner(name, {}, vehicle, timing).plan(problem)
    assert plan.states[:, :, 3].min() >= -1e-6
    assert plan.states[:, -1, 0] == pytest.approx(problem.states[:, 0], abs=0.2)  # it stops where it is instead
    floor = SimpleNamespace(**{**vars(vehicle), "v_min": -3.0})
    reversing = make_planner(name, {}, floor, timing).plan(problem)  # the same case does reverse where allowed
    assert reversing.states[:, :, 3].min() < -1.0
    assert reversing.states[:, :, 3].min() >= -3.0 - 1e-6


def _closing(line):
    """A fast car 18 m behind a slow one on the same lane: their own plans collide within the horizon."""
    refs = np.stack([line(0, 0, 0.0, 10.0), line(18, 0, 0.0, 2.0)])
    return PlanningProblem(refs[:, 0].copy(), refs, np.array([11, 12]), 0.1)


def test_safety_net_brakes_the_vehicle_of_a_violated_pair_and_clears_it(vehicle, timing, line):
    problem = _closing(line)
    # in no component: its rows are never planned
    uncoupled = {"admm": {"interaction_distance": 0.5}, "collision": {"brake_samples": 0}}
    bare = make_planner("admm", {**uncoupled, "safety_net": {"enabled": False}}, vehicle, timing).plan(problem)
    assert pair_values(bare.states[0], bare.states[1], CLEARANCE)[0] < -1.0  # without the net: a collision
    plan = make_planner("admm", uncoupled, vehicle, timing).plan(problem)
    assert plan.traffic.safety_fallbacks == (11,)  # the follower brakes; braking the leader would not help
    assert "violated" in plan.traffic.safety_fallback_reason
    assert pair_values(plan.states[0], plan.states[1], CLEARANCE)[0] > 0.0
    assert np.all(plan.gains[0] == 0.0) and plan.states[0, :, 3].min() >= 0.0
    np.testing.assert_array_equal(plan.states[1], bare.states[1])  # the leader keeps its plan


def test_safety_net_stays_quiet_when_the_cooperative_plan_is_clear(vehicle, timing, line):
    plan = make_planner("admm", {}, vehicle, timing).plan(_closing(line))
    assert plan.traffic.safety_fallbacks == () and plan.traffic.safety_fallback_reason == ""
    assert pair_values(plan.states[0], plan.states[1], CLEARANCE)[0] > 0.0


def test_standing_blocked_vehicle_holds_still_and_is_an_obstacle(vehicle, timing, line):
    """A queue: a parked leader, a standing follower whose route goes on through it, a third car arriving."""
    refs = np.stack([line(30, 0, 0.0, 0.0), line(23, 0, 0.0, 5.0), line(0, 0, 0.0, 8.0)])
    states = refs[:, 0].copy()
    states[1, 3] = 0.0
    plan = make_planner("admm", {}, vehicle, timing).plan(PlanningProblem(states, refs, np.arange(3), 0.1))
    assert plan.stats["held"] == 2                                   # the parked leader and the follower
    assert np.abs(plan.states[1, :, :2] - states[1, :2]).max() < 1e-9  # the follower holds still
    for i, j in ((0, 1), (1, 2), (0, 2)):
        assert pair_values(plan.states[i], plan.states[j], CLEARANCE)[0] > 0.0
    assert plan.states[2, -1, 3] < 8.0 and plan.traffic.safety_fallbacks == ()  # the third car slowed by itself


def test_obstacles_join_every_nearby_component_without_merging_them():
    moving = np.array([True, False, True])
    near = np.array([[0, 1], [1, 2]])  # 0 and 2 are both close to the obstacle 1, not to each other
    blocks = interaction_blocks([[0, 1, 2]], near, moving)
    assert sorted(b.tolist() for b in blocks) == [[0, 1], [2, 1]]


def test_external_groupings_are_unioned_with_the_rule_unless_the_net_is_off(timing, line):
    refs = np.stack([line(0, 0, 0.0, 10.0), line(30, 0.5, np.pi, 10.0)])  # head-on, 30 m apart
    problem = PlanningProblem(refs[:, 0].copy(), refs, np.array([1, 2]), 0.1)
    apart = Fixed([[1], [2]])
    netted = with_rule_net(apart, timing)
    assert isinstance(netted, UnionOf)
    assert merge_groups(problem.vehicle_ids, netted.groups(problem)) == [[0, 1]]
    assert merge_groups(problem.vehicle_ids, with_rule_net(apart, timing, False).groups(problem)) == [[0], [1]]
    assert isinstance(with_rule_net(None, timing), RuleGrouping)


@pytest.mark.parametrize("leader_index", [0, 1])
def test_of_two_standing_queued_vehicles_the_follower_holds_whatever_their_indices(leader_index, vehicle, timing,
                                                                                  line):
    """Both stand 6 m apart and both want to go on: the leader must be free to drive off (holding it for its
    follower would hold the whole queue for ever), the follower holds still this cycle."""
    leader, follower = line(6.0, 0, 0.0, 4.0), line(0.0, 0, 0.0, 4.0)
    refs = np.stack([leader, follower] if leader_index == 0 else [follower, leader])
    states = refs[:, 0].copy()
    states[:, 3] = 0.0
    plan = make_planner("admm", {}, vehicle, timing).plan(PlanningProblem(states, refs, np.arange(2), 0.1))
    moved = np.hypot(*(plan.states[:, -1, :2] - plan.states[:, 0, :2]).T)
    assert moved[leader_index] > 1.0
    assert moved[1 - leader_index] < 1e-9


def test_the_net_brakes_a_follower_into_a_braked_vehicle_even_while_a_worse_pair_remains():
    """A brakes for a standing car X already in its ellipse (a pair braking cannot clear); B, standing behind A,
    planned to follow it off. Braking A puts B's plan into A: B must brake too, although the A-X pair stays the
    worst row near them either way."""
    from codrive_cli.planning.admm.collision import geometry_for
    from codrive_cli.planning.options import Collision
    from codrive_cli.planning.traffic.safety import pair_min_rows, safety_net

    dt, H = 0.1, 20
    k = np.arange(H + 1) * dt

    def plan(x0, y0, v0, a, v_top):
        v = np.minimum(v0 + a * k, v_top)
        x = x0 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)])
        return np.column_stack([x, np.full(H + 1, y0), np.zeros(H + 1), v])

    traj = np.stack([plan(15.0, 2.2, 0.0, 0.0, 0.0),     # X stands
                     plan(12.0, 0.0, 3.0, 0.0, 3.0),     # A drives on past X
                     plan(5.0, 0.0, 0.0, 3.0, 3.0)])     # B sets off behind A
    controls, gains = np.zeros((3, H, 2)), np.zeros((3, H, 2, 4))
    controls[2, :, 1] = np.where(traj[2, 1:, 3] < 3.0, 3.0, 0.0)
    geom = geometry_for(Collision(), 2.8)
    fixed = np.array([True, False, False])
    net = safety_net(traj, controls, gains, fixed, geom, 30.0, 0.05, np.array([-0.6, -5.0]), np.array([0.6, 3.0]),
                     dt, 2.8)
    assert sorted(net["fallback"].tolist()) == [1, 2]
    assert pair_min_rows(traj, np.array([[1, 2]]), geom)[0] > -0.05       # B no longer drives into A
    assert pair_min_rows(traj, np.array([[0, 1]]), geom)[0] < -0.05       # (A-X: already violated at the start)


def test_a_vehicle_whose_braking_would_put_its_follower_into_it_brakes_with_the_follower():
    """A drives at 2 m/s into a standing car C; F follows A, slowing from 6 to 2 m/s. Braking A alone would put F's
    plan into A (worse than the A-C pair), so braking A alone was refused and A drove into C. Now A and F brake."""
    from codrive_cli.planning.admm.collision import geometry_for
    from codrive_cli.planning.options import Collision
    from codrive_cli.planning.traffic.safety import pair_min_rows, safety_net

    dt, H = 0.1, 20
    k = np.arange(H + 1) * dt

    def plan(x0, v0, a, v_end):
        v = np.clip(v0 + a * k, min(v0, v_end), max(v0, v_end))
        x = x0 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)])
        return np.column_stack([x, np.zeros(H + 1), np.zeros(H + 1), v])

    traj = np.stack([plan(19.0, 0.0, 0.0, 0.0), plan(10.0, 2.0, 0.0, 2.0), plan(-1.0, 6.0, -2.0, 2.0)])
    controls, gains = np.zeros((3, H, 2)), np.zeros((3, H, 2, 4))
    controls[2, :, 1] = np.where(traj[2, 1:, 3] > 2.0, -2.0, 0.0)
    geom = geometry_for(Collision(), 2.8)
    pairs = np.array([[0, 1], [1, 2]])
    before = pair_min_rows(traj, pairs, geom)
    assert before[0] < -2.0 and before[1] > 0.0                          # A into C; F clear of A as planned
    net = safety_net(traj, controls, gains, np.array([True, False, False]), geom, 30.0, 0.05,
                     np.array([-0.6, -5.0]), np.array([0.6, 3.0]), dt, 2.8)
    assert sorted(net["fallback"].tolist()) == [1, 2]
    assert pair_min_rows(traj, pairs, geom).min() > 0.0


def test_the_net_brakes_down_a_chain_to_a_vehicle_that_could_no_longer_stop_short():
    """A drives into a standing car X; B follows A 9 m behind at the same 3 m/s; C comes up behind at 8 m/s, clear
    of B's plan as long as B drives on. Braking A puts B into A (step rows), so B brakes too; then C's plan stays
    clear of the braked B for the horizon but ends 9 m short of it at 8 m/s, where it needs 8 m to stop: C must
    brake as well (the envelope), or the next cycle can no longer save it (Helsinki, 1,000 taxis)."""
    from codrive_cli.planning.admm.collision import geometry_for
    from codrive_cli.planning.options import Collision
    from codrive_cli.planning.traffic.safety import pair_min_rows, safety_net

    dt, H = 0.1, 20
    k = np.arange(H + 1) * dt

    def plan(x0, v):
        return np.column_stack([x0 + v * k, np.zeros(H + 1), np.zeros(H + 1), np.full(H + 1, v)])

    traj = np.stack([plan(40.0, 0.0), plan(30.0, 3.0), plan(21.0, 3.0), plan(-3.1, 8.0)])   # X, A, B, C
    steps = geometry_for(Collision(brake_samples=0), 2.8)      # the net's step rows
    stops = geometry_for(Collision(brake_normal="closest"), 2.8)
    pairs = np.array([[0, 1], [1, 2], [2, 3]])
    assert pair_min_rows(traj, pairs, steps)[0] < -0.05             # A into X
    assert (pair_min_rows(traj, pairs, stops)[1:] > 0.0).all()     # B, C can stop short as planned

    def net(stop_geom):
        t = traj.copy()
        out = safety_net(t, np.zeros((4, H, 2)), np.zeros((4, H, 2, 4)), np.array([True, False, False, False]),
                         steps, 30.0, 0.05, np.array([-0.6, -5.0]), np.array([0.6, 3.0]), dt, 2.8,
                         stop_geom=stop_geom)
        return sorted(out["fallback"].tolist()), pair_min_rows(t, pairs, stops)

    braked, rows = net(stops)
    assert braked == [1, 2, 3]
    assert rows.min() > 0.0
    braked, rows = net(None)                                        # step rows alone: C drives on into B's back
    assert braked == [1, 2]
    assert rows[2] < -1.0


@pytest.mark.parametrize("seed", range(4))
def test_max_displacement_equals_numpy(seed):
    rng = np.random.default_rng(seed)
    traj = rng.normal(size=(int(rng.integers(1, 300)), int(rng.integers(1, 40)), 4)) * 10.0 ** rng.uniform(-3, 4)
    standing = rng.random(len(traj)) < 0.3
    traj[standing, :, :2] = traj[standing, :1, :2]
    traj[:, :, 0] += rng.uniform(-5e3, 5e3, len(traj))[:, None]   # far from the origin: rounding in the differences
    numpy_form = np.sqrt(((traj[:, :, :2] - traj[:, :1, :2]) ** 2).sum(axis=2)).max()
    assert max_displacement(traj) == numpy_form
    assert max_displacement(np.repeat(traj[:, :1], 5, axis=1)) == 0.0   # everyone standing
    traj[len(traj) // 2, -1, 1] = np.nan
    assert np.isnan(max_displacement(traj))
