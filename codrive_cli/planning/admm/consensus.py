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
runs only the cached affine pass (`lqr.bicycle_affine_into`) per iteration, over the rows switched on only
(`active_rows`). Every `adapt_every` iterations rho is doubled or halved when the primal and dual residuals differ
by 10x (residual balancing); only then do vehicles refactor.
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

from codrive_cli.planning.admm.lqr import bicycle_affine_into, lqr_factor_into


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


class ActiveRows(NamedTuple):
    """The rows each active vehicle works on, packed: vehicle i's are entries start[i]:start[i+1], in the order of
    its (pair, side) list, then block, then row (the order of dense loops over all rows, so sums accumulate alike)."""

    start: np.ndarray    # (n+1,) int
    own: np.ndarray      # (E,) int: flat index of the row (p, s, k, row) into (P, 2, NB, 4) arrays
    partner: np.ndarray  # (E,) int: the entry of the same row on the neighbour's side; -1 if the neighbour is not
                         # active (it sends nothing)
    beta: np.ndarray     # (E,) [m] the row's bound
    step: np.ndarray     # (E,) int: the state step min(k + 1, H) the row reads
    coef: np.ndarray     # (E, 4) the row's gradient on the vehicle's state


@njit(cache=True)
def active_rows(active, pair_veh, coef, beta, adj_start, adj_pair, adj_side, H):
    """ActiveRows of the rows switched on (beta > -inf) of every active vehicle. coef (P, 2, NB, 4, 4), beta
    (P, NB, 4)."""
    n = active.shape[0]
    P, NB = beta.shape[0], beta.shape[1]
    entry = np.full(P * 2 * NB * 4, -1, dtype=np.int64)   # flat row -> its entry
    count = 0
    for i in range(n):
        if not active[i]:
            continue
        for e in range(adj_start[i], adj_start[i + 1]):
            p = adj_pair[e]
            s = adj_side[e]
            for k in range(NB):
                for row in range(4):
                    if beta[p, k, row] != -np.inf:
                        entry[((p * 2 + s) * NB + k) * 4 + row] = count
                        count += 1
    start = np.zeros(n + 1, dtype=np.int64)
    own = np.empty(count, dtype=np.int64)
    partner = np.empty(count, dtype=np.int64)
    bound = np.empty(count)
    step = np.empty(count, dtype=np.int64)
    rows = np.empty((count, 4))
    q = 0
    for i in range(n):
        if active[i]:
            for e in range(adj_start[i], adj_start[i + 1]):
                p = adj_pair[e]
                s = adj_side[e]
                for k in range(NB):
                    for row in range(4):
                        if beta[p, k, row] == -np.inf:
                            continue
                        own[q] = ((p * 2 + s) * NB + k) * 4 + row
                        partner[q] = entry[((p * 2 + 1 - s) * NB + k) * 4 + row]
                        bound[q] = beta[p, k, row]
                        step[q] = min(k + 1, H)
                        for c in range(4):
                            rows[q, c] = coef[p, s, k, row, c]
                        q += 1
        start[i + 1] = q
    return ActiveRows(start, own, partner, bound, step, rows)


@njit(cache=True)
def _factor_all(A, B, W, Rd, active, rows, rho, rho_u, K, Quu_inv):
    """Per vehicle: factor W_k + rho sum_rows c c', R = diag(Rd) + rho_u I (lqr.lqr_factor_into); rows:
    ActiveRows."""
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
        for q in range(rows.start[i], rows.start[i + 1]):
            c = rows.coef[q]
            kk = rows.step[q]
            for a in range(4):
                ca = rho * c[a]
                for bb in range(4):
                    Wk[kk, a, bb] += ca * c[bb]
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

    The rounds run over the rows switched on only (`active_rows`, listed once: most rows of a pair are clearer
    than the activation distance), in the order of the dense loops over (pair, side), block and row, so that the
    result is the same to the bit.
    """
    n = A.shape[0]
    H = A.shape[1]
    P = pair_veh.shape[0]
    NB = coef.shape[2]
    active = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        active[i] = moving[i] and adj_start[i + 1] > adj_start[i]
        du[i] = 0.0
        dz[i] = 0.0
        K[i] = 0.0
    rows = active_rows(active, pair_veh, coef, beta, adj_start, adj_pair, adj_side, H)
    Quu_inv = np.empty((n, H, 2, 2))
    _factor_all(A, B, W, Rd, active, rows, rho, rho_u, K, Quu_inv)
    wl = np.empty((H + 1, 4))
    rl = np.empty((H, 2))
    kff = np.empty((H, 2))
    y_f = y.reshape(P * 2 * NB * 4)
    u_f = u.reshape(P * 2 * NB * 4)
    E = rows.own.shape[0]
    ys = np.empty(E)   # the entries' shares and scaled multipliers, packed (scattered back at the end)
    us = np.empty(E)
    for q in range(E):
        ys[q] = y_f[rows.own[q]]
        us[q] = u_f[rows.own[q]]
    msg = np.empty(E)
    cz_row = np.empty(E)   # c' dz of each entry, from round 2 for round 3
    iters = 0
    for it in range(max_iter):
        cap = penalty / rho
        # 1. local LQR affine passes (inactive vehicles send nothing: they have no entries)
        for i in range(n):
            if not active[i]:
                continue
            for k in range(H + 1):
                for c in range(4):
                    wl[k, c] = w[i, k, c]
            for k in range(H):
                for c in range(2):
                    rl[k, c] = r[i, k, c] + rho_u * (m_in[i, k, c] - w_in[i, k, c])
            for q in range(rows.start[i], rows.start[i + 1]):
                g = rho * (us[q] - ys[q])
                kk = rows.step[q]
                for c in range(4):
                    wl[kk, c] += g * rows.coef[q, c]
            bicycle_affine_into(A[i], B[i], K[i], Quu_inv[i], wl, rl, kff, du[i], dz[i])
            # 2. messages to neighbours: relaxed row value plus own scaled multiplier (they read only the
            # vehicle's own rows and dz, so they follow its LQR pass at once)
            for q in range(rows.start[i], rows.start[i + 1]):
                kk = rows.step[q]
                cz = 0.0
                for c in range(4):
                    cz += rows.coef[q, c] * dz[i, kk, c]
                cz_row[q] = cz
                msg[q] = relax * cz + (1.0 - relax) * ys[q] + us[q]
        # 3-4. local prox and dual updates, each vehicle on its own rows
        primal = 0.0
        dual = 0.0
        for i in range(n):
            if not active[i]:
                continue
            for q in range(rows.start[i], rows.start[i + 1]):
                own = msg[q]
                o = rows.partner[q]
                if o >= 0:
                    t = 0.5 * (rows.beta[q] - own - msg[o])
                else:
                    t = rows.beta[q] - own
                t = min(max(t, 0.0), cap)
                y_new = own + t
                dual = max(dual, abs(y_new - ys[q]))
                primal = max(primal, abs(cz_row[q] - y_new))
                ys[q] = y_new
                us[q] = -t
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
                for f in range(u_f.shape[0]):  # scaled multipliers u = lambda / rho (the rows switched off too)
                    u_f[f] /= scale
                for q in range(E):
                    us[q] /= scale
                for i in range(n):
                    for k in range(H):
                        for c in range(2):
                            m_in[i, k, c] /= scale
                _factor_all(A, B, W, Rd, active, rows, rho, rho_u, K, Quu_inv)
    for q in range(E):
        y_f[rows.own[q]] = ys[q]
        u_f[rows.own[q]] = us[q]
    return iters, rho
