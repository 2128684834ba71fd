"""The `admm` planner: reduction to iLQR, independence of subgraphs, permutation equivariance, parked obstacles."""

import numpy as np
import pytest

from codrive_cli.core.bicycle import rollout
from codrive_cli.planning import PlanningProblem, make_planner
from codrive_cli.planning.admm.collision import make_geometry, nominal_reach, pair_values


class Fixed:
    """An external grouping that returns given id lists."""

    def __init__(self, groups):
        self._groups = groups

    def groups(self, problem):
        return self._groups


def _problem(refs, states=None, ids=None):
    states = refs[:, 0].copy() if states is None else states
    ids = np.arange(len(refs)) if ids is None else ids
    return PlanningProblem(states, refs, ids, 0.1)


def _assert_same(a, b, atol):
    for name in ("controls", "states", "gains"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=atol, err_msg=name)


def test_vehicles_without_neighbours_get_the_plain_ilqr_plan(vehicle, timing, line):
    refs = np.stack([line(0, 0, 0.0, 10.0), line(500, 500, 1.0, 8.0)])
    states = refs[:, 0] + np.array([[0, 0.8, 0.05, -2.0], [0, -0.5, 0, 1.0]])
    problem = _problem(refs, states)
    together = make_planner("admm", {}, vehicle, timing, Fixed([[0, 1]])).plan(problem)
    alone = make_planner("independent", {}, vehicle, timing).plan(problem)
    _assert_same(together, alone, atol=0)
    assert together.groups == ((0, 1),)


def test_vehicle_without_neighbours_inside_a_solved_subgraph_keeps_its_ilqr_plan(vehicle, timing, line):
    """The re-linearisation loop itself, on a head-on pair plus a far vehicle in the same block."""
    from codrive_cli.planning.traffic.starts import solve_group

    refs = np.stack([line(0, 0, 0.0, 10.0), line(30, 0.5, np.pi, 10.0), line(400, 0, 0.3, 9.0)])
    states = refs[:, 0] + np.array([[0, 0, 0, 0], [0, 0, 0, 0], [0, 0.6, 0.0, -1.0]])
    planner = make_planner("admm", {}, vehicle, timing)
    alone = make_planner("independent", {}, vehicle, timing).plan(_problem(refs, states))
    controls, traj, gains = alone.controls.copy(), alone.states.copy(), alone.gains.copy()
    tr = planner.options.tracking
    out = solve_group(states, refs, controls, traj, gains, np.ones(3, bool), nominal_reach(3, planner.geometry),
                      np.array(tr.Q), np.array(tr.R),
                      planner.bounds.umin, planner.bounds.umax, 0.1, 2.8, planner.geometry, planner.params)
    assert out.outer_iterations >= 1 and out.violation <= 1e-3  # the pair was solved, and is clear
    assert np.abs(controls[:2] - alone.controls[:2]).max() > 0.01  # ... by changing its plans
    np.testing.assert_array_equal(controls[2], alone.controls[2])
    np.testing.assert_array_equal(traj[2], alone.states[2])
    np.testing.assert_array_equal(gains[2], alone.gains[2])


def test_inactive_collision_rows_leave_the_ilqr_optimum(vehicle, timing, line):
    """Side by side on adjacent lanes: the rows exist but never bind, so the joint optimum is each one's own. With
    keep_feasible (the default) the component keeps its iLQR plans without a solve; without it the loop runs and
    ends at them, to the ADMM tolerance."""
    refs = np.stack([line(0, 0, 0.0, 10.0), line(0, 3.5, 0.0, 10.0)])
    states = refs[:, 0] + np.array([[0, -0.3, 0.02, -1.0], [0, 0.3, -0.02, -1.5]])
    problem = _problem(refs, states)
    kept = make_planner("admm", {}, vehicle, timing).plan(problem)
    solved = make_planner("admm", {"admm": {"keep_feasible": False}}, vehicle, timing).plan(problem)
    alone = make_planner("independent", {}, vehicle, timing).plan(problem)
    assert kept.groups == solved.groups == ((0, 1),) and kept.stats["components"] == 1
    assert kept.stats["outer_iterations"] == 0 and kept.stats["net_min_row_m"] >= 0.0   # kept: clear as it is
    _assert_same(kept, alone, atol=0)
    assert solved.stats["outer_iterations"] >= 1
    np.testing.assert_allclose(solved.controls, alone.controls, atol=1e-3)  # to the ADMM tolerance


def test_keep_feasible_still_solves_a_violated_component(vehicle, timing, line):
    """Head on in one lane, 30 m apart: the iLQR plans violate the rows, so the loop runs with keep_feasible as
    without it, to the same plans."""
    refs = np.stack([line(0, 0, 0.0, 10.0), line(30, 0.5, np.pi, 10.0)])
    problem = _problem(refs)
    kept = make_planner("admm", {}, vehicle, timing).plan(problem)
    solved = make_planner("admm", {"admm": {"keep_feasible": False}}, vehicle, timing).plan(problem)
    assert kept.stats["outer_iterations"] >= 1 and kept.stats["max_violation_m"] <= 0.02
    _assert_same(kept, solved, atol=0)


@pytest.fixture
def two_conflicts(line):
    """A head-on pair at the origin and a crossing pair 1 km away."""
    return np.stack([line(0, 0, 0.0, 10.0), line(30, 0.5, np.pi, 10.0),
                     line(1000, 1000, 0.0, 10.0), line(1025, 975, np.pi / 2, 10.0)])


@pytest.mark.parametrize("parallel", ["threads", "serial"])
def test_disconnected_groups_jointly_equal_separately(vehicle, timing, two_conflicts, parallel):
    planner = make_planner("admm", {"admm": {"parallel": parallel}}, vehicle, timing)
    joint = planner.plan(_problem(two_conflicts))
    assert joint.groups == ((0, 1), (2, 3))
    for idx in ([0, 1], [2, 3]):
        alone = planner.plan(_problem(two_conflicts[idx], ids=np.array(idx)))
        for name in ("controls", "states", "gains"):
            np.testing.assert_array_equal(getattr(joint, name)[idx], getattr(alone, name))
    assert joint.stats["max_violation_m"] <= 1e-3


def test_threads_and_serial_agree(vehicle, timing, two_conflicts):
    a = make_planner("admm", {"admm": {"parallel": "threads"}}, vehicle, timing).plan(_problem(two_conflicts))
    b = make_planner("admm", {"admm": {"parallel": "serial"}}, vehicle, timing).plan(_problem(two_conflicts))
    _assert_same(a, b, atol=0)


def test_permuting_vehicles_permutes_trajectories_and_nothing_else(vehicle, timing, junction):
    states, refs = junction((25.0, 37.0))
    ids = np.arange(100, 108)
    planner = make_planner("admm", {}, vehicle, timing)
    base = planner.plan(PlanningProblem(states, refs, ids, 0.1))
    assert base.stats["components"] >= 1 and base.stats["admm_iterations"] > 0
    perm = np.array([5, 2, 7, 0, 3, 6, 1, 4])
    moved = planner.plan(PlanningProblem(states[perm], refs[perm], ids[perm], 0.1))
    for name in ("controls", "states", "gains"):
        np.testing.assert_allclose(getattr(moved, name), getattr(base, name)[perm], rtol=0, atol=1e-6)
    assert sorted(map(sorted, moved.groups)) == sorted(map(sorted, base.groups))
    assert moved.stats["cost"] == pytest.approx(base.stats["cost"], rel=1e-9)


def test_parked_vehicle_holds_still_and_is_avoided(vehicle, timing, line):
    refs = np.stack([line(0, 0, 0.0, 10.0), line(30, 0, 0.0, 0.0)])  # the second is parked on the first's path
    refs[1, :, :2] = refs[1, 0, :2]
    res = make_planner("admm", {}, vehicle, timing).plan(_problem(refs))
    np.testing.assert_array_equal(res.controls[1], 0.0)
    np.testing.assert_array_equal(res.states[1], np.repeat(refs[1, :1], 21, axis=0))
    geom = make_geometry((2.68, -0.28), (4.275, 2.375), 1.4, 0.1, 4.0, 5)
    worst, _ = pair_values(res.states[0], res.states[1], geom)
    assert worst >= -1e-3  # every row, braking envelope included
    np.testing.assert_allclose(res.states[0], rollout(refs[0, 0], res.controls[0], 0.1, 2.8), atol=1e-12)
    assert res.states[0, -1, 0] < 30 - 5.9  # stopped (or slowed) behind it: no bumper overlap ahead


def _solve_pair_behind_parked(vehicle, timing, line, gap, stall):
    """A standing vehicle whose reference drives into a car parked `gap` m ahead; solve_group's raw output."""
    from codrive_cli.planning.traffic.starts import solve_group

    refs = np.stack([line(0, 0, 0.0, 5.0), line(gap, 0, 0.0, 0.0)])
    states = refs[:, 0].copy()
    states[0, 3] = 0.0
    planner = make_planner("admm", {"admm": {"stall_iterations": stall}}, vehicle, timing)
    alone = make_planner("independent", {}, vehicle, timing).plan(_problem(refs, states))
    controls, traj, gains = alone.controls.copy(), alone.states.copy(), alone.gains.copy()
    tr = planner.options.tracking
    out = solve_group(states, refs, controls, traj, gains, np.array([True, False]), nominal_reach(2, planner.geometry),
                      np.array(tr.Q), np.array(tr.R),
                      planner.bounds.umin, planner.bounds.umax, 0.1, 2.8, planner.geometry, planner.params)
    return out, traj


def test_a_stalled_violation_stops_the_relinearisation_early(vehicle, timing, line):
    """5.5 m behind a parked car, at rest and unable to reverse, the margin is violated whatever the plan: the
    loop stops once `stall_iterations` iterations bring no progress, at the plan it would have ended with."""
    (full, traj_full), (stalled, traj_stalled) = (_solve_pair_behind_parked(vehicle, timing, line, 5.5, s)
                                                  for s in (0, 3))
    assert full.violation > 0.5 and abs(stalled.violation - full.violation) < 1e-3  # irreducible, the same
    assert stalled.outer_iterations <= 4 < full.outer_iterations
    np.testing.assert_allclose(traj_stalled, traj_full, atol=1e-3)


def test_stall_rule_leaves_a_clearable_pair_alone(vehicle, timing, line):
    (full, traj_full), (stalled, traj_stalled) = (_solve_pair_behind_parked(vehicle, timing, line, 8.0, s)
                                                  for s in (0, 3))
    assert full.violation < 0.02 and full[:2] == stalled[:2]
    np.testing.assert_array_equal(traj_stalled, traj_full)


@pytest.mark.parametrize("group_conflicts", [False, True])
def test_plans_in_conflict_are_solved_together_whatever_the_rule_grouping(vehicle, timing, group_conflicts):
    """Two cars at 10 m/s head on in one lane, 65 m apart: the authors' rule links them only within 60 m (20 m
    each per horizon, plus 20), but their plans end 25 m apart, too close to stop from 10 m/s each. Solved apart,
    the plans keep violating the braking envelope; with group_conflicts they share a subgraph and brake."""
    t = np.arange(21) * 0.1
    refs = np.zeros((2, 21, 4))
    refs[0, :, 0], refs[0, :, 3] = 10.0 * t, 10.0                      # east from x = 0
    refs[1, :, 0], refs[1, :, 2], refs[1, :, 3] = 65.0 - 10.0 * t, np.pi, 10.0   # west from x = 65 m
    planner = make_planner("admm", {"group_conflicts": {"enabled": group_conflicts}}, vehicle, timing)
    plan = planner.plan(PlanningProblem(states=refs[:, 0].copy(), references=refs, vehicle_ids=np.arange(2),
                                        dt=0.1))
    worst = pair_values(plan.states[0], plan.states[1], planner.geometry)[0]
    if group_conflicts:
        assert plan.stats["groups"] == 1 and worst > -0.05
    else:
        assert plan.stats["groups"] == 2 and worst < -5.0
