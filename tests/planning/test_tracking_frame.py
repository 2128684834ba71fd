"""The path frame of the tracking cost: position weights along and across the reference heading."""

import itertools

import numpy as np
import pytest
from scipy.optimize import minimize

from codrive_cli.core.bicycle import rollout
from codrive_cli.planning import PlanningProblem, make_planner
from codrive_cli.planning.admm.collision import make_geometry
from codrive_cli.planning.admm.ilqr import solve_tracking, tracking_cost
from codrive_cli.planning.admm.sqp import linearized_ocp, lq_objective

Q = np.array([1.0, 10.0, 0.0, 0.1])  # along, across, theta, v
R = np.array([10.0, 0.1])
UMIN, UMAX = np.array([-0.6, -5.0]), np.array([0.6, 3.0])


@pytest.mark.parametrize("heading", [0.0, 0.7, np.pi / 2, -2.5])
def test_offsets_along_and_across_the_heading_cost_their_own_weights(line, heading):
    ref = line(5.0, -3.0, heading, 10.0)
    along, across = np.array([np.cos(heading), np.sin(heading)]), np.array([-np.sin(heading), np.cos(heading)])
    none = np.zeros((20, 2))
    for direction, weight in ((along, Q[0]), (across, Q[1])):
        states = ref.copy()
        states[:, :2] += 0.3 * direction
        assert tracking_cost(states, none, ref, Q, R, True) == pytest.approx(20 * weight * 0.09, rel=1e-12)
    states = ref.copy()
    states[:, :2] += 0.3 * across
    world = 20 * 0.09 * (Q[0] * across[0] ** 2 + Q[1] * across[1] ** 2)
    assert tracking_cost(states, none, ref, Q, R, False) == pytest.approx(world, rel=1e-12)


def test_ilqr_reaches_the_bounded_optimum_of_the_path_frame_cost(line):
    """Off an oblique reference, laterally and slow: iLQR against L-BFGS-B on the same path-frame cost."""
    ref = line(0.0, 0.0, 0.9, 10.0)
    state = np.array([0.8, -1.0, 0.7, 8.0])

    def cost(flat):
        u = flat.reshape(20, 2)
        return tracking_cost(rollout(state, u, 0.1, 2.8), u, ref, Q, R, True)

    bounds = list(itertools.chain.from_iterable([(UMIN[0], UMAX[0]), (UMIN[1], UMAX[1])] for _ in range(20)))
    best = minimize(cost, np.zeros(40), method="L-BFGS-B", bounds=bounds,
                    options={"ftol": 1e-15, "gtol": 1e-10, "maxiter": 20000, "maxfun": 10 ** 6}).fun
    res = solve_tracking(state[None], ref[None], Q, R, UMIN, UMAX, 0.1, 2.8, max_iter=100, tol=1e-12,
                         path_frame=True)
    assert res.cost[0] == pytest.approx(cost(res.controls[0].ravel()), rel=1e-12)
    assert best * (1 - 1e-4) <= res.cost[0] <= best * (1 + 1e-6)
    world = solve_tracking(state[None], ref[None], Q, R, UMIN, UMAX, 0.1, 2.8, max_iter=100, tol=1e-12)
    assert cost(world.controls[0].ravel()) > res.cost[0] * 1.01  # the frames pose different problems


@pytest.mark.parametrize("path_frame", [False, True])
def test_the_linearised_objective_is_exact_for_the_quadratic_tracking_cost(junction, path_frame):
    """The tracking cost is quadratic in states and controls: the model's change equals the exact change."""
    states, refs = junction((18.0, 30.0))
    plans = solve_tracking(states, refs, Q, R, UMIN, UMAX, 0.1, 2.8, path_frame=path_frame)
    geom = make_geometry((2.68, -0.28), (4.275, 2.375), 1.4, 0.1)
    ocp = linearized_ocp(plans.states, plans.controls, refs, np.ones(8, bool), Q, R, 0.0, UMIN, UMAX, 0.1, 2.8,
                         geom, 15.0, path_frame=path_frame)
    rng = np.random.default_rng(1)
    dz, du = rng.normal(0, 0.5, plans.states.shape), rng.normal(0, 0.1, plans.controls.shape)
    dz[:, 0] = 0.0

    def total(z, u):
        return sum(tracking_cost(z[i], u[i], refs[i], Q, R, path_frame) for i in range(8))

    change = total(plans.states + dz, plans.controls + du) - total(plans.states, plans.controls)
    assert lq_objective(ocp, du, dz) == pytest.approx(change, rel=1e-9)


def _deviations(plan, refs):
    """(n,) largest offsets [m] of the plans across and along their references' headings."""
    err = plan.states[:, 1:, :2] - refs[:, 1:, :2]
    c, s = np.cos(refs[:, 1:, 2]), np.sin(refs[:, 1:, 2])
    return np.abs(c * err[..., 1] - s * err[..., 0]).max(axis=1), np.abs(c * err[..., 0] + s * err[..., 1]).max(axis=1)


def test_cooperative_plans_keep_to_their_lanes_and_yield_in_the_path_frame(vehicle, timing, junction):
    """Eight cars crossing a junction from four sides. Weighed in world x and y, a high y weight keeps the cars
    from the west and east in lane but lets those from the south and north swerve; in the path frame every car
    keeps to its lane and the conflict is resolved along the paths."""
    states, refs = junction((18.0, 30.0))
    problem = PlanningProblem(states, refs, np.arange(8), 0.1)
    plans = {frame: make_planner("admm", {"tracking": {"Q": tuple(Q), "frame": frame}}, vehicle, timing).plan(problem)
             for frame in ("world", "path")}
    for plan in plans.values():
        assert plan.stats["max_violation_m"] <= 0.02
    across_world, _ = _deviations(plans["world"], refs)
    across_path, along_path = _deviations(plans["path"], refs)
    north_south = np.abs(np.sin(refs[:, 0, 2])) > 0.5
    assert across_path.max() < 0.5 * across_world[north_south].max()
    assert along_path.max() > 2.0 * across_path.max()  # yielding, not swerving
