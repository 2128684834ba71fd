"""Decentralised ADMM on the linearised OCP of an 8-vehicle junction conflict, against centralized IPOPT."""

import numpy as np
import pytest

from codrive_cli.planning.admm.collision import make_geometry
from codrive_cli.planning.admm.consensus import admm_solve, build_adjacency
from codrive_cli.planning.admm.ilqr import solve_tracking
from codrive_cli.planning.admm.sqp import linearized_ocp, lq_objective, row_violation

casadi = pytest.importorskip("casadi")
from codrive_cli.planning.centralized import solve_lq  # noqa: E402

Q = np.array([1.0, 1.0, 0.0, 0.1])
R = np.array([10.0, 0.1])
UMIN, UMAX = np.array([-0.6, -5.0]), np.array([0.6, 3.0])


def _conflict(junction, distances, geom):
    """Linearise around the vehicles' own iLQR plans, which drive through each other in the junction."""
    states, refs = junction(distances)
    plans = solve_tracking(states, refs, Q, R, UMIN, UMAX, 0.1, 2.8)
    cost0 = float(sum(((plans.states[i, 1:] - refs[i, 1:]) ** 2 * Q).sum() + (plans.controls[i] ** 2 * R).sum()
                      for i in range(len(states))))
    ocp = linearized_ocp(plans.states, plans.controls, refs, np.ones(len(states), bool), Q, R, 1.0, UMIN, UMAX,
                         0.1, 2.8, geom, 15.0)
    return ocp, cost0


def _admm(ocp, rho=20.0, iters=6000, tol=1e-5, adapt=25):
    n, H = ocp.r.shape[:2]
    P, NB = ocp.beta.shape[:2]
    y, u = np.zeros((P, 2, NB, 4)), np.zeros((P, 2, NB, 4))
    w_in, m_in = np.zeros((n, H, 2)), np.zeros((n, H, 2))
    du, dz, K = np.empty((n, H, 2)), np.empty((n, H + 1, 4)), np.empty((n, H, 2, 4))
    history = np.empty((iters, 3))
    its, _ = admm_solve(ocp.A, ocp.B, ocp.W, ocp.w, ocp.Rd, ocp.r, ocp.lo, ocp.hi, ocp.moving, ocp.pair_veh,
                        ocp.coef, ocp.beta, *build_adjacency(ocp.pair_veh, n), y, u, w_in, m_in, rho, rho, 1e4, 1.6,
                        adapt, iters, tol, tol, du, dz, K, history)
    return du, dz, u, history[:its]


CASES = {
    "steps only, deep conflict": ((18.0, 30.0), make_geometry((2.68, -0.28), (4.275, 2.375), 1.4, 0.1)),
    "with braking envelope": ((25.0, 37.0), make_geometry((2.68, -0.28), (4.275, 2.375), 1.4, 0.1, 4.0, 5)),
}


@pytest.mark.parametrize("case", CASES)
def test_admm_matches_centralized_ipopt_on_the_linearised_problem(junction, case):
    ocp, cost0 = _conflict(junction, *CASES[case])
    assert row_violation(ocp, np.zeros((8, 21, 4))) > 2.0  # the independent plans collide
    du_c, dz_c, obj_c = solve_lq(ocp)
    du, dz, u, history = _admm(ocp)
    cost_c, cost = cost0 + obj_c, cost0 + lq_objective(ocp, du, dz)
    assert abs(cost - cost_c) <= 0.01 * cost_c
    assert row_violation(ocp, dz) <= 1e-3
    assert np.all(du >= ocp.lo - 1e-3) and np.all(du <= ocp.hi + 1e-3)


def test_each_vehicle_keeps_its_own_multiplier_copies_in_consensus(junction):
    """Both ends of every row hold the same multiplier after each round, and active rows carry a positive one."""
    ocp, _ = _conflict(junction, *CASES["steps only, deep conflict"])
    _, dz, u, _ = _admm(ocp)
    np.testing.assert_allclose(u[:, 0], u[:, 1], rtol=0, atol=1e-12)  # same messages, same shift, both ends
    lam = -u[:, 0]  # lambda / rho >= 0
    assert np.all(lam >= 0) and lam.max() > 0
    i, j = ocp.pair_veh[:, 0], ocp.pair_veh[:, 1]
    H = dz.shape[1] - 1
    slack = (np.einsum("pkrc,pkc->pkr", ocp.coef[:, 0, :H], dz[i, 1:])
             + np.einsum("pkrc,pkc->pkr", ocp.coef[:, 1, :H], dz[j, 1:]) - ocp.beta[:, :H])
    assert np.all(lam[:, :H][slack > 0.05] < 1e-6)  # complementary slackness on clearly inactive rows


def test_primal_and_dual_residuals_shrink(junction):
    ocp, _ = _conflict(junction, *CASES["with braking envelope"])
    _, _, _, history = _admm(ocp, adapt=0)
    windows = np.array_split(history[:, :2].max(axis=1), 5)
    medians = [np.median(w) for w in windows]
    assert all(b < a for a, b in zip(medians, medians[1:]))
    assert history[-1, :2].max() < 1e-3 * history[0, :2].max()
