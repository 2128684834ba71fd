"""Decentralised dual consensus ADMM for the linearised cooperative OCP of one subgraph.

Linearised problem (one re-linearisation), vehicles i = 1..n with deviations dz_i (H+1, 4), du_i (H, 2):

    min  sum_i LQ_i(dz_i, du_i)
    s.t. dz_i dynamics (LQR),  lo_i <= du_i <= hi_i,
         c_{p,i}' dz_{i,k} + c_{p,j}' dz_{j,k} >= beta_p     for every coupling row p of a pair (i, j)

Splitting. Each row p is shared by its two vehicles; vehicle i owns a share y_{p,i} of it and its own scaled
multiplier u_{p,i} (vehicle j owns y_{p,j}, u_{p,j}). Per iteration, in synchronous rounds:

  1. local LQR   dz_i = argmin LQ_i + rho/2 sum_p (c_{p,i}' dz_i - y_{p,i} + u_{p,i})^2 + rho_u/2 |du_i - w_i + m_i|^2
  2. message     vehicle i sends v_{p,i} = c_{p,i}' dz_i + u_{p,i} to its neighbour j (one number per shared row;
                 with over-relaxation `relax`, c' dz is replaced by relax c' dz + (1 - relax) y)
  3. local prox  with s = v_{p,i} + v_{p,j}:  y_{p,i} = v_{p,i} + t,  t = clip((beta_p - s) / 2, 0, M / rho)
                 (both ends compute the same t from the same two messages; a parked neighbour contributes 0 and
                 the moving vehicle takes the whole shift t = clip(beta_p - v_{p,i}, 0, M / rho))
  4. local dual  u_{p,i} <- v_{p,i} - y_{p,i} = -t;  input split w_i = clip(du_i + m_i, lo, hi), m_i += du_i - w_i

This is two-block ADMM on the splitting "row share = own row value" (equivalently Douglas-Rachford on the dual
of the coupling rows), with per-vehicle copies of the multipliers lambda_{p,i} = -rho u_{p,i} = rho t that
step 3 keeps in consensus (both copies are equal after every round). It is the dual consensus ADMM of Chang,
Hong & Wang (2015) with the multiplier sign constraint moved from the local step into the pairwise consensus
step: their local step carries a hinge [.]_+ whose active set changes the quadratic, ours is a plain LQR whose
quadratic part rho * sum c c' + rho_u I is fixed within a re-linearisation, so each vehicle factors once and
runs only the cached affine pass (`lqr.py`) per iteration. Every `adapt_every` iterations rho is doubled or
halved when the primal and dual residuals differ by 10x (residual balancing); only then do vehicles refactor.
The cap M / rho on t is the prox of an exact l1 penalty M [beta - s]_+: the linearised problem stays solvable when
the rows are infeasible (the multipliers are bounded by M), and it equals the hard constraint when M exceeds them.

Data flow is that of one computer per vehicle: in steps 1, 3 and 4 vehicle i reads only its own rows and the
neighbour messages v_{p,j} of step 2. The stopping test takes the max of the per-vehicle residuals (in a real
deployment a max-consensus over the same graph).

Arrays (one subgraph, n vehicles, P pairs, 4 rows per pair and step, horizon H):
  A (n, H, 4, 4), B (n, H, 4, 2); W (n, H+1, 4, 4) state Hessians (row 0 unused); w (n, H+1, 4) state gradient;
  Rd (2,) diagonal control Hessian; r (n, H, 2) control gradient; lo, hi (n, H, 2) bounds on du;
  moving (n,) bool (parked vehicles have dz = 0 and send 0);
  pair_veh (P, 2); coef (P, 2, NB, 4, 4) row gradients per side (block k acts on step min(k+1, H));
  beta (P, NB, 4) [m] (NB = H + braking samples, collision.py; -inf: row switched off);
  adj_start (n+1,), adj_pair (2P,), adj_side (2P,) each vehicle's (pair, side) list;
  state y, u (P, 2, NB, 4) and w_in, m_in (n, H, 2), warm-started by the caller.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from codrive_cli.planning.admm.lqr import lqr_affine_into, lqr_factor_into


class Adjacency(NamedTuple):
    """Each vehicle's (pair, side) list, CSR: vehicle i's entries are start[i]:start[i+1]."""

    start: np.ndarray  # (n+1,) int
    pair: np.ndarray   # (2P,) int: the pair p of each entry
    side: np.ndarray   # (2P,) int: the vehicle's side of it, 0 (pair_veh[p, 0]) or 1


@njit(cache=True)
def build_adjacency(pair_veh, n):
    """CSR lists of (pair, side) per vehicle: pair_veh (P, 2) -> Adjacency."""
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
    return Adjacency(count, adj_pair, adj_side)


@njit(cache=True)
def _factor_all(A, B, W, Rd, active, coef, beta, adj_start, adj_pair, adj_side, rho, rho_u, K, Quu_inv):
    """Per vehicle: factor W_k + rho sum_rows c c', R = diag(Rd) + rho_u I (lqr.lqr_factor_into)."""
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


@njit(cache=True)
def admm_solve(A, B, W, w, Rd, r, lo, hi, moving, pair_veh, coef, beta, adj_start, adj_pair, adj_side,
               y, u, w_in, m_in, rho, rho_u, penalty, relax, adapt_every, max_iter, tol_primal, tol_dual,
               du, dz, K, history):
    """Run ADMM from the given state (y, u, w_in, m_in, updated in place); write du, dz, K (n, H, 2, 4).

    relax: over-relaxation factor in [1, 2) applied to the row and input values before the prox;
    adapt_every: every this many iterations rho (and rho_u) is doubled or halved when the primal and dual
    residuals differ by more than 10x, and each vehicle refactors (0 = never). The cap is penalty / rho.
    history: (max_iter, 3) receives [primal m, dual m, rho] per iteration. Returns (iterations, final rho).
    Vehicles with moving=False or without rows are left at du = dz = 0.
    """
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
    _factor_all(A, B, W, Rd, active, coef, beta, adj_start, adj_pair, adj_side, rho, rho_u, K, Quu_inv)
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
                _factor_all(A, B, W, Rd, active, coef, beta, adj_start, adj_pair, adj_side, rho, rho_u, K, Quu_inv)
    return iters, rho
