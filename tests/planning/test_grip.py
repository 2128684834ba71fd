"""The grip limit (vehicle.lateral_grip): steering bounded at speed so that the lateral acceleration
v^2 tan(delta) / b stays within the tyres' grip, in every planner and in the plant."""

import numpy as np
import pytest

from codrive_cli.core.bicycle import rollout
from codrive_cli.planning import make_planner
from codrive_cli.planning.admm.collision import geometry_for
from codrive_cli.planning.admm.dynamics import steer_limit, steer_limits
from codrive_cli.planning.admm.ilqr import solve_tracking
from codrive_cli.planning.base import PlanningProblem
from codrive_cli.planning.centralized import solve_ocp

Q = np.array([1.0, 1.0, 0.0, 0.1])
R = np.array([10.0, 0.1])
UMIN = np.array([-0.6, -5.0])
UMAX = np.array([0.6, 3.0])
B = 2.8


def lateral_accel(states: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """(..., H) |v_k^2 tan(delta_k) / b| [m/s^2] of plans states (..., H+1, 4), controls (..., H, 2)."""
    return np.abs(states[..., :-1, 3] ** 2 * np.tan(controls[..., 0]) / B)


def test_steer_limit_puts_the_lateral_acceleration_at_the_grip():
    speeds = np.array([0.0, 1.0, 3.0, 5.0, 8.0, 10.0, 15.0, -4.0])
    limits = steer_limits(speeds, 0.6, 4.0, B)
    np.testing.assert_allclose(limits, [steer_limit(v, 0.6, 4.0, B) for v in speeds])
    slow = speeds ** 2 * np.tan(0.6) / B <= 4.0
    np.testing.assert_array_equal(limits[slow], 0.6)                 # walking pace: the steering box
    np.testing.assert_allclose(speeds[~slow] ** 2 * np.tan(limits[~slow]) / B, 4.0)
    assert steer_limit(10.0, 0.6, np.inf, B) == 0.6
    np.testing.assert_array_equal(steer_limits(speeds, 0.6, None, B), 0.6)


def test_ilqr_plans_within_the_grip_and_at_the_bounded_optimum(line, vehicle, timing):
    state, ref = np.array([0.0, 0.0, 0.0, 10.0]), line(0.0, 3.5, 0.0, 10.0)   # 3.5 m right of its lane
    free = solve_tracking(state[None], ref[None], Q, R, UMIN, UMAX, 0.1, B, max_iter=100, tol=1e-12)
    assert lateral_accel(free.states, free.controls).max() > 8.0      # the steering box alone: over 0.8 g
    held = solve_tracking(state[None], ref[None], Q, R, UMIN, UMAX, 0.1, B, max_iter=100, tol=1e-12, grip=4.0)
    assert lateral_accel(held.states, held.controls).max() <= 4.0 + 1e-9
    np.testing.assert_allclose(held.states[0], rollout(state, held.controls[0], 0.1, B), atol=1e-12)
    # the same problem by IPOPT, with the grip as a nonlinear constraint: iLQR is no worse than its tolerance
    geom = geometry_for(make_planner("admm", {}, vehicle, timing).options.collision, B)
    controls, states, _, ok = solve_ocp(state[None], ref[None], held.controls.copy(), held.states.copy(),
                                        np.array([True]), Q, R, UMIN, UMAX, 0.1, B, geom, grip=4.0)
    assert ok and lateral_accel(states, controls).max() <= 4.0 + 1e-6
    reference = float(((states[0, 1:] - ref[1:]) ** 2 @ Q).sum() + (controls[0] ** 2 @ R).sum())
    assert held.cost[0] <= reference * 1.01
    assert held.cost[0] > free.cost[0]                                # the bound costs tracking


@pytest.mark.parametrize("grip", [None, 4.0])
def test_cooperative_plans_keep_the_grip(grip, line, vehicle, timing):
    """A car at 10 m/s meets a car standing half in its lane 25 m ahead: the cooperative plan swerves round it."""
    if grip is not None:
        vehicle = type(vehicle)(**{**vars(vehicle), "lateral_grip": grip})
    planner = make_planner("admm", {}, vehicle, timing)
    refs = np.stack([line(0.0, 0.0, 0.0, 10.0), line(25.0, 1.2, 0.0, 0.0)])
    states = refs[:, 0].copy()
    plan = planner.plan(PlanningProblem(states=states, references=refs, vehicle_ids=np.arange(2), dt=0.1))
    lateral = lateral_accel(plan.states[0], plan.controls[0]).max()
    if grip is None:
        assert lateral > 4.0                       # without the limit the swerve is harder than the grip allows
    else:
        assert lateral <= grip + 1e-9
    assert plan.stats["max_violation_m"] < 0.05
