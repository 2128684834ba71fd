"""The ADMM's packed rows and the bicycle's affine LQR pass give the same result to the bit as the dense loops
they replaced (kept here as the reference: every row of every pair visited, switched-off ones skipped)."""

import numpy as np
import pytest
from numba import njit

from codrive_cli.planning.admm.collision import make_geometry
from codrive_cli.planning.admm.consensus import admm_solve, build_adjacency
from codrive_cli.planning.admm.dynamics import linearize, rollout_into
from codrive_cli.planning.admm.ilqr import solve_tracking
from codrive_cli.planning.admm.lqr import bicycle_affine_into, lqr_affine_into, lqr_factor, lqr_factor_into
from codrive_cli.planning.admm.sqp import linearized_ocp

Q = np.array([1.0, 1.0, 0.0, 0.1])
R = np.array([10.0, 0.1])
UMIN, UMAX = np.array([-0.6, -5.0]), np.array([0.6, 3.0])
GEOM = make_geometry((2.68, -0.28), (4.275, 2.375), 1.4, 0.1, 4.0, 5)


@njit
def _dense_factor_all(A, B, W, Rd, active, coef, beta, adj_start, adj_pair, adj_side, rho, rho_u, K, Quu_inv):
    """consensus._factor_all over all rows."""
    n = A.shape[0]
    H = A.shape[1]
    Wk = np.zeros((H + 1, 4, 4))
    Rm = np.zeros((2, 2))
    Rm[0, 0] = Rd[0] + rho_u
    Rm[1, 1] = Rd[1] + rho_u
    Pm = np.empty((H + 1, 4, 4))
    for i in range(n):
        if not active[i]:
            continue
        Wk[:] = W[i]
        Wk[0] = 0.0
        for e in range(adj_start[i], adj_start[i + 1]):
            p = adj_pair[e]
            s = adj_side[e]
            for k in range(coef.shape[2]):
                for row in range(4):
                    if beta[p, k, row] == -np.inf:
                        continue
                    for a in range(4):
                        ca = rho * coef[p, s, k, row, a]
                        for bb in range(4):
                            Wk[min(k + 1, H), a, bb] += ca * coef[p, s, k, row, bb]
        lqr_factor_into(A[i], B[i], Wk, Rm, K[i], Quu_inv[i], Pm)


@njit
def dense_admm_solve(A, B, W, w, Rd, r, lo, hi, moving, pair_veh, coef, beta, adj_start, adj_pair, adj_side,
               y, u, w_in, m_in, rho, rho_u, penalty, relax, adapt_every, max_iter, tol_primal, tol_dual,
               du, dz, K, history):
    """consensus.admm_solve before its rows were packed: every loop over all rows, skipping those off."""
    n = A.shape[0]
    H = A.shape[1]
    P = pair_veh.shape[0]
    active = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        active[i] = moving[i] and adj_start[i + 1] > adj_start[i]
        du[i] = 0.0
        dz[i] = 0.0
        K[i] = 0.0
    Quu_inv = np.empty((n, H, 2, 2))
    _dense_factor_all(A, B, W, Rd, active, coef, beta, adj_start, adj_pair, adj_side, rho, rho_u, K, Quu_inv)
    wl = np.empty((H + 1, 4))
    rl = np.empty((H, 2))
    kff = np.empty((H, 2))
    NB = coef.shape[2]
    msg = np.zeros((P, 2, NB, 4))
    iters = 0
    for it in range(max_iter):
        cap = penalty / rho
        # 1. local LQR affine passes
        for i in range(n):
            if not active[i]:
                continue
            for k in range(H + 1):
                for c in range(4):
                    wl[k, c] = w[i, k, c]
            for k in range(H):
                for c in range(2):
                    rl[k, c] = r[i, k, c] + rho_u * (m_in[i, k, c] - w_in[i, k, c])
            for e in range(adj_start[i], adj_start[i + 1]):
                p = adj_pair[e]
                s = adj_side[e]
                for k in range(NB):
                    for row in range(4):
                        if beta[p, k, row] == -np.inf:
                            continue
                        g = rho * (u[p, s, k, row] - y[p, s, k, row])
                        for c in range(4):
                            wl[min(k + 1, H), c] += g * coef[p, s, k, row, c]
            lqr_affine_into(A[i], B[i], K[i], Quu_inv[i], wl, rl, kff, du[i], dz[i])
        # 2. messages to neighbours: relaxed row value plus own scaled multiplier
        for i in range(n):
            for e in range(adj_start[i], adj_start[i + 1]):
                p = adj_pair[e]
                s = adj_side[e]
                for k in range(NB):
                    for row in range(4):
                        if beta[p, k, row] == -np.inf:
                            continue
                        v = 0.0
                        if active[i]:
                            cz = 0.0
                            for c in range(4):
                                cz += coef[p, s, k, row, c] * dz[i, min(k + 1, H), c]
                            v = relax * cz + (1.0 - relax) * y[p, s, k, row] + u[p, s, k, row]
                        msg[p, s, k, row] = v
        # 3-4. local prox and dual updates, each vehicle on its own rows
        primal = 0.0
        dual = 0.0
        for i in range(n):
            if not active[i]:
                continue
            for e in range(adj_start[i], adj_start[i + 1]):
                p = adj_pair[e]
                s = adj_side[e]
                nb_moving = active[pair_veh[p, 1 - s]]
                for k in range(NB):
                    for row in range(4):
                        if beta[p, k, row] == -np.inf:
                            continue
                        own = msg[p, s, k, row]
                        if nb_moving:
                            t = 0.5 * (beta[p, k, row] - own - msg[p, 1 - s, k, row])
                        else:
                            t = beta[p, k, row] - own
                        t = min(max(t, 0.0), cap)
                        y_new = own + t
                        cz = 0.0
                        for c in range(4):
                            cz += coef[p, s, k, row, c] * dz[i, min(k + 1, H), c]
                        dual = max(dual, abs(y_new - y[p, s, k, row]))
                        primal = max(primal, abs(cz - y_new))
                        y[p, s, k, row] = y_new
                        u[p, s, k, row] = -t
            for k in range(H):
                for c in range(2):
                    v = relax * du[i, k, c] + (1.0 - relax) * w_in[i, k, c] + m_in[i, k, c]
                    wn = min(max(v, lo[i, k, c]), hi[i, k, c])
                    dual = max(dual, abs(wn - w_in[i, k, c]))
                    primal = max(primal, abs(du[i, k, c] - wn))
                    w_in[i, k, c] = wn
                    m_in[i, k, c] = v - wn
        history[it, 0] = primal
        history[it, 1] = dual
        history[it, 2] = rho
        iters = it + 1
        if primal < tol_primal and dual < tol_dual:
            break
        if adapt_every > 0 and (it + 1) % adapt_every == 0:
            scale = 1.0
            if primal > 10.0 * dual:
                scale = 2.0
            elif dual > 10.0 * primal:
                scale = 0.5
            if scale != 1.0:
                rho *= scale
                rho_u *= scale
                for p in range(P):  # scaled multipliers u = lambda / rho
                    for s in range(2):
                        for k in range(NB):
                            for row in range(4):
                                u[p, s, k, row] /= scale
                for i in range(n):
                    for k in range(H):
                        for c in range(2):
                            m_in[i, k, c] /= scale
                _dense_factor_all(A, B, W, Rd, active, coef, beta, adj_start, adj_pair, adj_side, rho, rho_u, K,
                                  Quu_inv)
    return iters, rho


def _run(solve, ocp, rho, iters, adapt, tol):
    n, H = ocp.r.shape[:2]
    P, NB = ocp.beta.shape[:2]
    rng = np.random.default_rng(1)
    y, u = np.zeros((P, 2, NB, 4)), -np.abs(rng.standard_normal((P, 2, NB, 4)))   # warm multipliers, as re-used
    w_in, m_in = np.zeros((n, H, 2)), np.zeros((n, H, 2))
    du, dz, K = np.empty((n, H, 2)), np.empty((n, H + 1, 4)), np.empty((n, H, 2, 4))
    history = np.empty((iters, 3))
    its, rho_out = solve(ocp.A, ocp.B, ocp.W, ocp.w, ocp.Rd, ocp.r, ocp.lo, ocp.hi, ocp.moving, ocp.pair_veh,
                         ocp.coef, ocp.beta, *build_adjacency(ocp.pair_veh, n), y, u, w_in, m_in, rho, rho, 1e4,
                         1.6, adapt, iters, tol, tol, du, dz, K, history)
    return its, rho_out, du, dz, K, y, u, w_in, m_in, history[:its]


@pytest.mark.parametrize("parked", [(), (1, 6)])
@pytest.mark.parametrize("activation", [np.inf, 5.0])
@pytest.mark.parametrize("adapt", [0, 25])
def test_packed_rows_equal_the_dense_loops(junction, parked, activation, adapt):
    """On the 8-vehicle junction conflict, with parked neighbours and switched-off rows, with and without rho
    adaptation: every output array equal, bit for bit."""
    states, refs = junction((25.0, 37.0))
    plans = solve_tracking(states, refs, Q, R, UMIN, UMAX, 0.1, 2.8)
    moving = np.ones(len(states), bool)
    moving[list(parked)] = False
    ocp = linearized_ocp(plans.states, plans.controls, refs, moving, Q, R, 1.0, UMIN, UMAX, 0.1, 2.8, GEOM, 15.0,
                         activation)
    assert np.isinf(ocp.beta).any() == np.isfinite(activation) and len(ocp.pair_veh) > 4
    new = _run(admm_solve, ocp, 20.0, 300, adapt, 1e-5)
    old = _run(dense_admm_solve, ocp, 20.0, 300, adapt, 1e-5)
    assert new[0] == old[0] and new[1] == old[1]
    for a, b in zip(new[2:], old[2:]):
        np.testing.assert_array_equal(a, b)


def test_bicycle_affine_pass_equals_the_general_one():
    """On the bicycle's own Jacobians along a curving, braking trajectory, for random linear terms."""
    rng = np.random.default_rng(3)
    H, dt, b = 20, 0.1, 2.8
    controls = np.stack([0.2 * np.sin(np.arange(H) / 3.0), np.linspace(2.0, -4.0, H)], axis=1)
    states = np.zeros((H + 1, 4))
    states[0] = [3.0, -1.0, 0.4, 6.0]
    rollout_into(states[0], controls, dt, b, states)
    A, B = np.empty((H, 4, 4)), np.empty((H, 4, 2))
    linearize(states, controls, dt, b, A, B)
    W = np.zeros((H + 1, 4, 4))
    for k in range(1, H + 1):
        M = rng.standard_normal((4, 4))
        W[k] = M @ M.T + 0.1 * np.eye(4)
    factor = lqr_factor(A, B, W, np.diag([20.0, 0.4]))
    for _ in range(20):
        w, r = rng.standard_normal((H + 1, 4)), rng.standard_normal((H, 2))
        out = [np.empty((H, 2)), np.empty((H, 2)), np.empty((H + 1, 4))]
        ref = [np.empty((H, 2)), np.empty((H, 2)), np.empty((H + 1, 4))]
        bicycle_affine_into(A, B, factor.K, factor.Quu_inv, w, r, *out)
        lqr_affine_into(A, B, factor.K, factor.Quu_inv, w, r, *ref)
        for a, c in zip(out, ref):
            np.testing.assert_array_equal(a, c)


def test_bicycle_riccati_step_and_fused_step_equal_the_general_ones():
    """bicycle_q_expansion against q_expansion, and dynamics.step_jacobians against step_state with
    write_jacobians, bit for bit, on random bicycle states (the iLQR's backward and forward passes use them)."""
    from codrive_cli.core.bicycle import step_state
    from codrive_cli.planning.admm.dynamics import step_jacobians, write_jacobians
    from codrive_cli.planning.admm.lqr import bicycle_q_expansion, q_expansion

    rng = np.random.default_rng(9)
    for _ in range(200):
        x, y, th, v = rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-4, 4), rng.uniform(0, 15)
        delta, a = rng.uniform(-0.6, 0.6), rng.uniform(-5, 3)
        A, B, A2, B2 = np.empty((4, 4)), np.empty((4, 2)), np.empty((4, 4)), np.empty((4, 2))
        write_jacobians(th, v, delta, 0.1, 2.8, A, B)
        assert step_jacobians(x, y, th, v, delta, a, 0.1, 2.8, A2, B2) == step_state(x, y, th, v, delta, a, 0.1, 2.8)
        np.testing.assert_array_equal(A, A2)
        np.testing.assert_array_equal(B, B2)
        M = rng.standard_normal((4, 4))
        V = M @ M.T
        outs = [(np.empty((4, 4)), np.empty((4, 2)), np.empty((2, 4))) for _ in range(2)]
        q = q_expansion(V, A, B, 20.0, 0.0, 0.4, *outs[0])
        assert bicycle_q_expansion(V, A, B, 20.0, 0.0, 0.4, *outs[1]) == q
        for general, bicycle in zip(*outs):
            np.testing.assert_array_equal(general, bicycle)
