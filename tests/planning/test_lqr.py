"""The cached-factorisation LQR equals a dense KKT solve of the same equality-constrained QP."""

import numpy as np

from codrive_cli.planning.admm.lqr import lqr_factor, lqr_solve_affine


def _random_problem(rng, H=12):
    A = np.eye(4) + 0.1 * rng.standard_normal((H, 4, 4))
    B = 0.3 * rng.standard_normal((H, 4, 2))
    W = np.zeros((H + 1, 4, 4))
    for k in range(1, H + 1):
        M = rng.standard_normal((4, 4))
        W[k] = M @ M.T * 0.5 + 0.1 * np.eye(4)
    M = rng.standard_normal((2, 2))
    R = M @ M.T + 0.5 * np.eye(2)
    w = rng.standard_normal((H + 1, 4))
    r = rng.standard_normal((H, 2))
    return A, B, W, R, w, r


def _dense_kkt(A, B, W, R, w, r):
    """Variables [du_0..du_{H-1}, dx_1..dx_H]; constraints dx_{k+1} - A dx_k - B du_k = 0 with dx_0 = 0."""
    H = A.shape[0]
    nu, nx = 2 * H, 4 * H
    Hm = np.zeros((nu + nx, nu + nx))
    g = np.zeros(nu + nx)
    for k in range(H):
        Hm[2 * k:2 * k + 2, 2 * k:2 * k + 2] = R
        g[2 * k:2 * k + 2] = r[k]
        Hm[nu + 4 * k:nu + 4 * k + 4, nu + 4 * k:nu + 4 * k + 4] = W[k + 1]
        g[nu + 4 * k:nu + 4 * k + 4] = w[k + 1]
    C = np.zeros((nx, nu + nx))
    for k in range(H):
        C[4 * k:4 * k + 4, nu + 4 * k:nu + 4 * k + 4] = np.eye(4)
        C[4 * k:4 * k + 4, 2 * k:2 * k + 2] = -B[k]
        if k > 0:
            C[4 * k:4 * k + 4, nu + 4 * (k - 1):nu + 4 * k] = -A[k]
    kkt = np.block([[Hm, C.T], [C, np.zeros((nx, nx))]])
    sol = np.linalg.solve(kkt, np.concatenate([-g, np.zeros(nx)]))
    return sol[:nu].reshape(H, 2), sol[nu:nu + nx].reshape(H, 4)


def test_lqr_equals_dense_kkt():
    rng = np.random.default_rng(0)
    for _ in range(5):
        A, B, W, R, w, r = _random_problem(rng)
        du_ref, dx_ref = _dense_kkt(A, B, W, R, w, r)
        sol = lqr_solve_affine(A, B, lqr_factor(A, B, W, R), w, r)
        np.testing.assert_allclose(sol.du, du_ref, atol=1e-8, rtol=0)
        np.testing.assert_allclose(sol.dx[1:], dx_ref, atol=1e-8, rtol=0)
        assert np.all(sol.dx[0] == 0)


def test_one_factorisation_serves_many_affine_terms():
    rng = np.random.default_rng(1)
    A, B, W, R, w, r = _random_problem(rng)
    factor = lqr_factor(A, B, W, R)
    for _ in range(3):
        w = rng.standard_normal(w.shape)
        r = rng.standard_normal(r.shape)
        du_ref, _ = _dense_kkt(A, B, W, R, w, r)
        np.testing.assert_allclose(lqr_solve_affine(A, B, factor, w, r).du, du_ref, atol=1e-8, rtol=0)
