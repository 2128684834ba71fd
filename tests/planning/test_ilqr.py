"""Box-DDP iLQR against closed-form cases and a bounded quasi-Newton solve of the same problem."""

import itertools

import numpy as np
import pytest
from scipy.optimize import minimize

from codrive_cli.planning.admm.ilqr import box_qp2, solve_tracking, tracking_cost
from codrive_cli.core.bicycle import rollout

Q = np.array([1.0, 1.0, 0.0, 0.1])
R = np.array([10.0, 0.1])
UMIN = np.array([-0.6, -5.0])
UMAX = np.array([0.6, 3.0])


def test_box_qp2_matches_brute_force_grid():
    rng = np.random.default_rng(0)
    for _ in range(50):
        M = rng.standard_normal((2, 2))
        Hm = M @ M.T + 0.1 * np.eye(2)
        g = 3 * rng.standard_normal(2)
        lo = -rng.uniform(0, 1, 2)
        hi = rng.uniform(0, 1, 2)
        d0, d1, _, _ = box_qp2(Hm[0, 0], Hm[0, 1], Hm[1, 1], g[0], g[1], lo[0], hi[0], lo[1], hi[1])
        grid = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], 401), np.linspace(lo[1], hi[1], 401)), -1).reshape(-1, 2)
        vals = 0.5 * np.einsum("ni,ij,nj->n", grid, Hm, grid) + grid @ g
        d = np.array([d0, d1])
        assert lo[0] - 1e-12 <= d0 <= hi[0] + 1e-12 and lo[1] - 1e-12 <= d1 <= hi[1] + 1e-12
        assert 0.5 * d @ Hm @ d + g @ d <= vals.min() + 1e-12


def test_on_reference_at_cruise_speed_needs_no_control(line):
    ref = line(0, 0, 0.7, 10.0)
    res = solve_tracking(ref[:1, :], ref[None], Q, R, UMIN, UMAX, 0.1, 2.8)
    np.testing.assert_allclose(res.controls, 0.0, atol=1e-12)
    np.testing.assert_allclose(res.states[0], ref, atol=1e-9)


def _bounded_reference_solve(state, ref):
    H = ref.shape[0] - 1

    def cost(flat):
        u = flat.reshape(H, 2)
        return tracking_cost(rollout(state, u, 0.1, 2.8), u, ref, Q, R, False)

    bounds = list(itertools.chain.from_iterable([(UMIN[0], UMAX[0]), (UMIN[1], UMAX[1])] for _ in range(H)))
    best = minimize(cost, np.zeros(2 * H), method="L-BFGS-B", bounds=bounds,
                    options={"ftol": 1e-15, "gtol": 1e-10, "maxiter": 20000, "maxfun": 10 ** 6})
    return best.fun


@pytest.mark.parametrize("state,ref_args", [
    ([0.0, 0.0, 0.0, 0.0], (0.0, 0.0, 0.0, 10.0)),      # start from rest: acceleration saturates at 3 m/s^2
    ([0.0, 1.5, 0.2, 9.0], (0.0, 0.0, 0.0, 10.0)),      # lateral offset and heading error: steering
    ([0.0, 0.0, 0.0, 12.0], (0.0, 0.0, 0.0, 0.0)),      # stop at a point: hard braking at -5 m/s^2
])
def test_ilqr_reaches_the_bounded_optimum(state, ref_args, line):
    state = np.array(state)
    ref = line(*ref_args)
    res = solve_tracking(state[None], ref[None], Q, R, UMIN, UMAX, 0.1, 2.8, max_iter=100, tol=1e-12)
    assert np.all(res.controls >= UMIN - 1e-15) and np.all(res.controls <= UMAX + 1e-15)
    np.testing.assert_allclose(res.states[0], rollout(state, res.controls[0], 0.1, 2.8), atol=1e-12)
    reference_cost = _bounded_reference_solve(state, ref)
    assert res.cost[0] <= reference_cost * (1 + 1e-6)
    assert res.cost[0] >= reference_cost * (1 - 1e-4)  # L-BFGS-B is not better than iLQR by more than its tolerance
