"""The `independent` planner honours the PlanResult contract."""

import numpy as np
import pytest

from codrive_cli.core.bicycle import rollout, step_state
from codrive_cli.planning import PlanningProblem, make_planner


@pytest.fixture
def planner(vehicle, timing):
    return make_planner("independent", {}, vehicle, timing)


@pytest.fixture
def problem(line):
    refs = np.stack([line(0, 0, 0.0, 10.0), line(50, -20, 1.2, 8.0), line(-5, 7, np.pi, 0.0)])
    refs[2, :, :2] = refs[2, 0, :2]  # parked: reference is its position at v = 0
    states = np.array([[0.0, 1.0, 0.1, 7.0], [50.0, -20.0, 1.2 - 2 * np.pi, 8.0], [-5.0, 7.0, np.pi, 0.0]])
    return PlanningProblem(states, refs, np.array([11, 3, 42]), 0.1)


def test_contract_shapes_bounds_dynamics(planner, problem, vehicle):
    res = planner.plan(problem)
    assert res.controls.shape == (3, 20, 2) and res.states.shape == (3, 21, 4) and res.gains.shape == (3, 20, 2, 4)
    assert np.all(np.abs(res.controls[..., 0]) <= vehicle.steer_max)
    assert np.all((res.controls[..., 1] >= vehicle.accel_min) & (res.controls[..., 1] <= vehicle.accel_max))
    for i in range(3):
        np.testing.assert_array_equal(res.states[i, 0], problem.states[i])
        np.testing.assert_allclose(res.states[i], rollout(problem.states[i], res.controls[i], 0.1, 2.8), atol=1e-12)
    assert res.groups == ((11,), (3,), (42,))
    assert res.stats["cost"] >= 0 and res.stats["solve_time_s"] > 0


def test_parked_vehicle_holds_still(planner, problem):
    res = planner.plan(problem)
    np.testing.assert_array_equal(res.controls[2], 0.0)
    np.testing.assert_array_equal(res.states[2], np.repeat(problem.states[2:3], 21, axis=0))


def test_heading_wrap_does_not_change_the_plan(planner, problem):
    """Vehicle 3 starts at theta - 2 pi of its reference: the plan is the same as for an aligned start."""
    aligned = PlanningProblem(problem.states + np.array([0, 0, 2 * np.pi, 0]) * (np.arange(3) == 1)[:, None],
                              problem.references, problem.vehicle_ids, problem.dt)
    np.testing.assert_allclose(planner.plan(problem).controls, planner.plan(aligned).controls, atol=1e-9)


def test_permuting_vehicles_permutes_plans(planner, problem):
    perm = np.array([2, 0, 1])
    base = planner.plan(problem)
    moved = planner.plan(PlanningProblem(problem.states[perm], problem.references[perm], problem.vehicle_ids[perm], 0.1))
    np.testing.assert_allclose(moved.controls, base.controls[perm], atol=1e-12)
    assert moved.groups == tuple(base.groups[i] for i in perm)


def test_gains_correct_a_perturbed_start(planner, line):
    """Feedback u = controls + K (x - states) from a perturbed start stays close to the re-optimised plan."""
    ref = line(0, 0, 0.0, 10.0)[None]
    state = np.array([[0.0, 1.0, 0.1, 9.5]])  # inputs stay inside their bounds
    base = planner.plan(PlanningProblem(state, ref, np.array([0]), 0.1))
    start = state[0] + np.array([0.05, -0.05, 0.01, 0.05])
    again = planner.plan(PlanningProblem(start[None], ref, np.array([0]), 0.1))
    x = start.copy()
    fb_err = ff_err = 0.0
    for k in range(20):
        u = base.controls[0, k] + base.gains[0, k] @ (x - base.states[0, k])
        fb_err = max(fb_err, np.abs(u - again.controls[0, k]).max())
        ff_err = max(ff_err, np.abs(base.controls[0, k] - again.controls[0, k]).max())
        x = np.array(step_state(*x, *u, 0.1, 2.8))
    assert fb_err < 0.1 * ff_err
