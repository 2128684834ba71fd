"""Decentralised dual consensus ADMM for the linearised cooperative OCP of one subgraph.

Linearised problem (one re-linearisation), vehicles i = 1..n with deviations dz_i (H+1, 4), du_i (H, 2):

    min  sum_i LQ_i(dz_i, du_i)
    s.t. dz_i dynamics (LQR),  lo_i <= du_i <= hi_i,
         c_{p,i}' dz_{i,k} + c_{p,j}' dz_{j,k} >= beta_p     for every coupling row p of a pair (i, j)

Splitting. Each row p is shared by its two vehicles; vehicle i owns a share y_{p,i} of it and its own scaled
multiplier u_{p,i} (vehicle j owns y_{p,j}, u_{p,j}). Per iteration, in synchronous rounds:

  1. local LQR   dz_i = argmin LQ_i + rho/2 sum_p (c_{p,i}' dz_i - y_{p,i} + u_{p,i})^2 + rho_u/2 |du_i - w_i + m_i|^2
  2. message     vehicle i sends v_{p,i} = c_{p,i}' dz_i + u_{p,i} to its neighbour j (one number per shared row)
  3. local prox  with s = v_{p,i} + v_{p,j}:  y_{p,i} = v_{p,i} + t,  t = clip((beta_p - s) / 2, 0, M / rho)
                 (both ends compute the same t from the same two messages; a parked neighbour contributes 0 and
                 the moving vehicle takes the whole shift t = clip(beta_p - v_{p,i}, 0, M / rho))
  4. local dual  u_{p,i} <- v_{p,i} - y_{p,i} = -t;  input split w_i = clip(du_i + m_i, lo, hi), m_i += du_i - w_i

This is ADMM applied to the dual of the coupling constraints with per-vehicle copies of the multipliers,
lambda_{p,i} = -rho u_{p,i} = rho t, kept in consensus by step 3 (each pair of copies is equal after every
round). It is the dual consensus ADMM of Chang, Hong & Wang (2015) with the multiplier sign constraint moved from
the local step into the pairwise consensus step: their local step carries a hinge [.]_+ whose active set changes
the quadratic, ours is a plain LQR whose quadratic part rho * sum c c' + rho_u I is fixed within a
re-linearisation, so each vehicle factors once and runs only the cached affine pass (`lqr.py`) per iteration.
The cap M / rho on t is the prox of an exact l1 penalty M [beta - s]_+: the linearised problem stays solvable when
the rows are infeasible (the multipliers are bounded by M), and it equals the hard constraint when M exceeds them.

Data flow is that of one computer per vehicle: in steps 1, 3 and 4 vehicle i reads only its own rows and the
neighbour messages v_{p,j} of step 2. The stopping test takes the max of the per-vehicle residuals (in a real
deployment a max-consensus over the same graph).

Arrays (one subgraph, n vehicles, P pairs, 4 rows per pair and step, horizon H):
  A (n, H, 4, 4), B (n, H, 4, 2); Wd (4,) diagonal state Hessian; w (n, H+1, 4) state gradient;
  Rd (2,) diagonal control Hessian; r (n, H, 2) control gradient; lo, hi (n, H, 2) bounds on du;
  moving (n,) bool (parked vehicles have dz = 0 and send 0);
  pair_veh (P, 2); coef (P, 2, H, 4, 4) row gradients per side; beta (P, H, 4) [m];
  adj_start (n+1,), adj_pair (2P,), adj_side (2P,) each vehicle's (pair, side) list;
  state y, u (P, 2, H, 4) and w_in, m_in (n, H, 2), warm-started by the caller.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from codrive_cli.planning.lqr import lqr_affine_into, lqr_factor_into


@njit(cache=True)
def build_adjacency(pair_veh, n):
    """CSR lists of (pair, side) per vehicle. pair_veh (P, 2) -> adj_start (n+1,), adj_pair (2P,), adj_side (2P,)."""
    P = pair_veh.shape[0]
    count = np.zeros(n + 1, dtype=np.int64)
    for p in range(P):
        count[pair_veh[p, 0] + 1] += 1
        count[pair_veh[p, 1] + 1] += 1
    for i in range(n):
        count[i + 1] += count[i]
    fill = count[:-1].copy()
    adj_pair = np.empty(2 * P, dtype=np.int64)
    adj_side = np.empty(2 * P, dtype=np.int64)
    for p in range(P):
        for s in range(2):
            i = pair_veh[p, s]
            adj_pair[fill[i]] = p
            adj_side[fill[i]] = s
            fill[i] += 1
    return count, adj_pair, adj_side


@njit(cache=True)
def admm_solve(A, B, Wd, w, Rd, r, lo, hi, moving, pair_veh, coef, beta, adj_start, adj_pair, adj_side,
               y, u, w_in, m_in, rho, rho_u, cap, max_iter, tol_primal, tol_dual, du, dz, K, history):
    """Run ADMM from the given state (y, u, w_in, m_in, updated in place); write du, dz, K (n, H, 2, 4).

    history: (max_iter, 2) receives [primal m, dual m] residuals per iteration. Returns the iteration count.
    Vehicles with moving=False or without rows are left at du = dz = 0.
    """
    n = A.shape[0]
    H = A.shape[1]
    P = pair_veh.shape[0]
    active = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        active[i] = moving[i] and adj_start[i + 1] > adj_start[i]
    # factor once: W_k = diag(Wd) + rho sum_rows c c', R = diag(Rd) + rho_u I
    Quu_inv = np.empty((n, H, 2, 2))
    Wk = np.zeros((H + 1, 4, 4))
    Rm = np.zeros((2, 2))
    Rm[0, 0] = Rd[0] + rho_u
    Rm[1, 1] = Rd[1] + rho_u
    Pm = np.empty((H + 1, 4, 4))
    for i in range(n):
        du[i] = 0.0
        dz[i] = 0.0
        K[i] = 0.0
        if not active[i]:
            continue
        Wk[:] = 0.0
        for k in range(1, H + 1):
            for c in range(4):
                Wk[k, c, c] = Wd[c]
        for e in range(adj_start[i], adj_start[i + 1]):
            p = adj_pair[e]
            s = adj_side[e]
            for k in range(H):
                for row in range(4):
                    for a in range(4):
                        ca = coef[p, s, k, row, a]
                        for bb in range(4):
                            Wk[k + 1, a, bb] += rho * ca * coef[p, s, k, row, bb]
        lqr_factor_into(A[i], B[i], Wk, Rm, K[i], Quu_inv[i], Pm)
    wl = np.empty((H + 1, 4))
    rl = np.empty((H, 2))
    kff = np.empty((H, 2))
    msg = np.zeros((P, 2, H, 4))
    iters = 0
    for it in range(max_iter):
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
                for k in range(H):
                    for row in range(4):
                        g = rho * (u[p, s, k, row] - y[p, s, k, row])
                        for c in range(3):
                            wl[k + 1, c] += g * coef[p, s, k, row, c]
            lqr_affine_into(A[i], B[i], K[i], Quu_inv[i], wl, rl, kff, du[i], dz[i])
        # 2. messages to neighbours
        for i in range(n):
            for e in range(adj_start[i], adj_start[i + 1]):
                p = adj_pair[e]
                s = adj_side[e]
                for k in range(H):
                    for row in range(4):
                        v = 0.0
                        if active[i]:
                            v = u[p, s, k, row]
                            for c in range(3):
                                v += coef[p, s, k, row, c] * dz[i, k + 1, c]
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
                for k in range(H):
                    for row in range(4):
                        own = msg[p, s, k, row]
                        if nb_moving:
                            t = 0.5 * (beta[p, k, row] - own - msg[p, 1 - s, k, row])
                        else:
                            t = beta[p, k, row] - own
                        t = min(max(t, 0.0), cap)
                        y_new = own + t
                        dual = max(dual, abs(y_new - y[p, s, k, row]))
                        primal = max(primal, abs(own - u[p, s, k, row] - y_new))
                        y[p, s, k, row] = y_new
                        u[p, s, k, row] = -t
            for k in range(H):
                for c in range(2):
                    v = du[i, k, c] + m_in[i, k, c]
                    wn = min(max(v, lo[i, k, c]), hi[i, k, c])
                    dual = max(dual, abs(wn - w_in[i, k, c]))
                    primal = max(primal, abs(du[i, k, c] - wn))
                    w_in[i, k, c] = wn
                    m_in[i, k, c] = v - wn
        history[it, 0] = primal
        history[it, 1] = dual
        iters = it + 1
        if primal < tol_primal and dual < tol_dual:
            break
    return iters
