"""The re-linearisation loop (sequential convex programming) of one subgraph's OCP, around the ADMM.

From a start (controls, traj), per outer iteration:
  1. grow the pair set with every pair of the subgraph whose rear axles come within `pair_cutoff` [m] at some step
     (pairs are never dropped, so the multipliers of a pair survive re-linearisation as warm starts);
  2. linearise the bicycle (dynamics.py) and the collision rows (collision.py) around the current trajectories;
     the cost is exact (quadratic) plus a proximal term sigma ||dz||^2 that keeps the step where the model is valid;
  3. solve the linearised OCP by decentralised ADMM (consensus.py);
  4. line search alpha in {1, 1/2, 1/4} on the exact rollout u = clip(u + alpha du + K (z' - z - alpha dz)) with
     the l1 merit J + M sum max(0, -h) (M = `penalty`, the same as the ADMM cap, so the merit is exact); when no
     step decreases the merit, sigma grows 4x (a smaller trust region) and the iteration is repeated, and it
     shrinks back towards its option value after full steps;
  5. stop when the relative change of the tracking cost is below `cost_tol` and the worst row violation below
     `viol_tol` [m], or when no step is accepted from a point whose worst violation is already below `viol_tol`,
     or when the worst violation has stalled (our addition): `stall_iterations` outer iterations in a row without
     lowering the best worst violation so far by 5 % (on Town10HD with 100 vehicles, a start whose plans overlap
     deeply kept 0.84 m of violation through all 12 iterations while the braking start cleared it; a plan stuck at
     its irreducible few centimetres spent thousands of ADMM iterations on no change).
A component with more than `large_component` moving vehicles gets the smaller caps `large_outer_iterations` and
`large_iterations` (our addition: dense queues; what they leave violated the safety net brakes).

The acceleration keeps the speed floor a_k >= (v_min - v_k) / dt (dynamics.accel_floor), and the steering the
grip limit |delta_k| <= atan(b grip / v_k^2) (dynamics.steer_limit): in the linearised problem as bounds on du at
the linearisation point's speeds, in the rollouts at the rolled-out speeds (exact).

Parked vehicles (moving = False) keep their trajectory and act as obstacles. A moving vehicle that has no pair
keeps its iLQR plan: nothing constrains it, so that plan is already optimal for the joint problem. The starts the
loop runs from, and the per-subgraph driver, are in traffic/starts.py.

params: an `AdmmParams` record (built by `admm_params` from the planner's options); geom: a collision.Geometry.
Shapes as in ilqr.py; a subgraph is a contiguous block of the arrays.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from codrive_cli.planning.admm.collision import (n_blocks, nominal_reach, pair_rows_into, pair_rows_with, pair_shifts,
                                                pair_values_with, reach_distance)
from codrive_cli.planning.admm.consensus import admm_solve, build_adjacency
from codrive_cli.planning.admm.dynamics import accel_floor, linearize, steer_limit
from codrive_cli.planning.admm.ilqr import add_state_gradient, add_state_hessian, tracking_cost
from codrive_cli.core.bicycle import step_state


class AdmmParams(NamedTuple):
    """What the re-linearisation loop and its ADMM take (options.Admm, the bounds' v_min and grip)."""

    rho: float                 # ADMM penalty on the coupling rows
    rho_input: float           # ... on the input-bound rows
    sigma: float               # proximal weight on state steps (the trust region's start)
    penalty: float             # exact l1 penalty M per metre of row violation
    primal_tolerance: float    # [m]
    dual_tolerance: float      # [m]
    cost_tolerance: float      # relative change of the tracking cost [-]
    violation_tolerance: float  # worst row violation [m]
    pair_cutoff: float         # pairs get rows within this distance [m]
    relaxation: float          # ADMM over-relaxation in [1, 2)
    row_activation: float      # rows clearer than this at the linearisation are off [m]
    v_min: float               # speed floor [m/s]
    grip: float                # most lateral acceleration [m/s^2] (inf: none)
    iterations: int            # ADMM iteration cap per re-linearisation
    outer_iterations: int      # re-linearisation cap
    adapt_every: int           # rho rebalancing period (0: fixed)
    large_component: int       # components with more moving vehicles than this get the smaller caps:
    large_outer_iterations: int
    large_iterations: int
    stall_iterations: int      # stop after this many outer iterations without progress (0: off)
    path_frame: bool           # Q's position weights along and across the reference heading (ilqr.py)
    yield_start: bool          # also solve from the yielding start
    keep_feasible: bool        # a start that violates no row is kept without a solve (traffic/starts.py)


def admm_params(options, bounds) -> AdmmParams:
    """The record of an `admm` planner's options (options.AdmmOptions) and its bounds (base.Bounds)."""
    a = options.admm
    return AdmmParams(
        rho=float(a.rho), rho_input=float(a.rho_input), sigma=float(a.sigma), penalty=float(a.violation_penalty),
        primal_tolerance=float(a.primal_tolerance), dual_tolerance=float(a.dual_tolerance),
        cost_tolerance=float(a.cost_tolerance), violation_tolerance=float(a.violation_tolerance),
        pair_cutoff=float(a.pair_cutoff), relaxation=float(a.relaxation), row_activation=float(a.row_activation),
        v_min=float(bounds.v_min), grip=float(bounds.grip), iterations=int(a.iterations),
        outer_iterations=int(a.outer_iterations), adapt_every=int(a.adapt_every),
        large_component=int(a.large_component), large_outer_iterations=int(a.large_outer_iterations),
        large_iterations=int(a.large_iterations), stall_iterations=int(a.stall_iterations),
        path_frame=bool(options.tracking.path_frame), yield_start=bool(options.yield_start.enabled),
        keep_feasible=bool(a.keep_feasible))


class LoopResult(NamedTuple):
    """One run of the re-linearisation loop (`relinearize`)."""

    outer_iterations: int   # re-linearisations
    admm_iterations: int    # ADMM iterations over all of them
    primal: float           # last ADMM primal residual [m]
    dual: float             # ... and dual residual [m]
    violation: float        # worst row violation of the result [m]
    min_row: float          # smallest row value of the result [m]
    cost: float             # tracking cost of the result
    pairs: int              # pairs with rows
    merit: float            # cost + penalty * total row violation


@njit(cache=True)
def come_close(zi, zj, cutoff):
    c2 = cutoff * cutoff
    for k in range(1, zi.shape[0]):
        if (zi[k, 0] - zj[k, 0]) ** 2 + (zi[k, 1] - zj[k, 1]) ** 2 < c2:
            return True
    return False


@njit(cache=True)
def come_close_braking(zi, zj, cutoff, geom, ri, rj):
    """come_close, or terminal states within cutoff plus both longest reaches (collision.reach_distance; v^2 / 2 d
    for a cooperative vehicle): the braking envelope's rows (collision.py) reach that far, so a pair closing at
    speed gets its rows before it is too late to brake."""
    if come_close(zi, zj, cutoff):
        return True
    if geom.brake_samples <= 0:
        return False
    H = zi.shape[0] - 1
    reach = cutoff + reach_distance(zi[H, 3], ri) + reach_distance(zj[H, 3], rj)
    return (zi[H, 0] - zj[H, 0]) ** 2 + (zi[H, 1] - zj[H, 1]) ** 2 < reach * reach


@njit(cache=True)
def merit_terms(traj, controls, refs, moving, Q, R, path_frame, geom, reach, cutoff):
    """(total tracking cost, total violation [m], min row value [m]) of a subgraph's trajectories (n, H+1, 4);
    reach (n, 2): the vehicles' reaches (collision.py)."""
    n = traj.shape[0]
    viol, min_h = pair_merits(traj, moving, geom, reach, cutoff, np.zeros((n, n, 4, 2)), np.zeros((n, n), np.bool_),
                              np.empty((n, n), np.bool_))
    return merit_cost(traj, controls, refs, Q, R, path_frame), viol, min_h


@njit(cache=True)
def merit_cost(traj, controls, refs, Q, R, path_frame):
    """The merit's total tracking cost of a subgraph's trajectories (n, H+1, 4) and controls (n, H, 2)."""
    cost = 0.0
    for i in range(traj.shape[0]):
        cost += tracking_cost(traj[i], controls[i], refs[i], Q, R, path_frame)
    return cost


@njit(cache=True)
def pair_merits(traj, moving, geom, reach, cutoff, shifts, known, violated):
    """(total violation [m], min row value [m]) over the close pairs of a subgraph's trajectories (n, H+1, 4), the
    merit's rows (merit_terms).

    shifts (n, n, 4, 2), known (n, n) bool: the pairs' normal shifts at traj (collision.pair_shifts), read where
    known[i, j] (i < j) and else computed there and stored: the loop keeps them for the pairs whose trajectories a
    step leaves, and the linearisation at the accepted point reads them (the same values, their golden sections
    once). violated (n, n) bool receives at [i, j] whether the pair is close and violated (violated_pairs)."""
    n = traj.shape[0]
    viol = 0.0
    min_h = np.inf
    for i in range(n):
        for j in range(i + 1, n):
            violated[i, j] = False
            if (moving[i] or moving[j]) and come_close_braking(traj[i], traj[j], cutoff, geom, reach[i], reach[j]):
                if geom.brake_samples > 0 and not known[i, j]:
                    shifts[i, j] = pair_shifts(traj[i], traj[j], geom, reach[i], reach[j])
                    known[i, j] = True
                h, v = pair_values_with(traj[i], traj[j], geom, reach[i], reach[j], shifts[i, j])
                viol += v
                min_h = min(min_h, h)
                violated[i, j] = v > 0.0
    return viol, min_h


@njit(cache=True)
def grow_pairs(traj, moving, cutoff, geom, reach, flag, pair_veh, u):
    """Append newly close pairs; returns (pair_veh, u) grown (old rows and multipliers kept in place).

    u: (P, 2, NB, 4) multipliers."""
    n = traj.shape[0]
    NB = u.shape[2]
    extra = 0
    for i in range(n):
        for j in range(i + 1, n):
            if not flag[i, j] and (moving[i] or moving[j]) and come_close_braking(traj[i], traj[j], cutoff, geom,
                                                                                  reach[i], reach[j]):
                extra += 1
    if extra == 0:
        return pair_veh, u
    P = pair_veh.shape[0]
    new_pv = np.empty((P + extra, 2), dtype=np.int64)
    new_u = np.zeros((P + extra, 2, NB, 4))
    new_pv[:P] = pair_veh
    new_u[:P] = u
    q = P
    for i in range(n):
        for j in range(i + 1, n):
            if not flag[i, j] and (moving[i] or moving[j]) and come_close_braking(traj[i], traj[j], cutoff, geom,
                                                                                  reach[i], reach[j]):
                flag[i, j] = True
                new_pv[q, 0] = i
                new_pv[q, 1] = j
                q += 1
    return new_pv, new_u


@njit(cache=True)
def linearize_group(traj, controls, refs, Q, R, path_frame, umin, umax, v_min, grip, dt, b, A, B, w, r, lo, hi):
    """Quadratic model of every vehicle's tracking problem around (traj, controls).

    Writes A (n, H, 4, 4), B (n, H, 4, 2), state gradient w (n, H+1, 4), control gradient r (n, H, 2) and the
    bounds lo, hi (n, H, 2) on du: the acceleration's at the speed floor, the steering's at the grip limit
    (dynamics.steer_limit), both at the linearisation point's speed and widened to keep du = 0 admissible (the
    rollout clamps to the exact bounds). The Hessians do not depend on the linearisation point: those of
    `state_hessians_into` and diag(2 R).
    """
    n = traj.shape[0]
    H = controls.shape[1]
    for i in range(n):
        linearize(traj[i], controls[i], dt, b, A[i], B[i])
        for k in range(H + 1):
            w[i, k] = 0.0
            add_state_gradient(traj[i, k], refs[i, k], Q, path_frame, w[i, k])
        for k in range(H):
            for c in range(2):
                r[i, k, c] = 2.0 * R[c] * controls[i, k, c]
                lo[i, k, c] = umin[c] - controls[i, k, c]
                hi[i, k, c] = umax[c] - controls[i, k, c]
            v = traj[i, k, 3]
            lo[i, k, 0] = min(-steer_limit(v, -umin[0], grip, b) - controls[i, k, 0], 0.0)
            hi[i, k, 0] = max(steer_limit(v, umax[0], grip, b) - controls[i, k, 0], 0.0)
            lo[i, k, 1] = min(accel_floor(v, v_min, dt, umin[1], umax[1]) - controls[i, k, 1], 0.0)


@njit(cache=True)
def state_hessians_into(refs, Q, path_frame, sigma, W):
    """W (n, H+1, 4, 4): the tracking cost's state Hessians at the references (n, H+1, 4) plus 2 sigma I."""
    for i in range(refs.shape[0]):
        for k in range(refs.shape[1]):
            W[i, k] = 0.0
            add_state_hessian(refs[i, k], Q, path_frame, W[i, k], 2.0 * sigma)


@njit(cache=True)
def linearize_pairs(traj, pair_veh, geom, reach, activation, coef, beta):
    """Collision rows of every pair: coef (P, 2, NB, 4, 4), beta (P, NB, 4) (collision.pair_rows_into).

    Rows clearer than `activation` [m] at the linearisation point are switched off (beta = -inf, no gradient):
    they cannot bind within one step, and leaving them out saves the ADMM their work and their damping.
    """
    for p in range(pair_veh.shape[0]):
        i, j = pair_veh[p, 0], pair_veh[p, 1]
        pair_rows_into(traj[i], traj[j], geom, coef[p, 0], coef[p, 1], beta[p], reach[i], reach[j])
        _switch_off_clear_rows(coef, beta, p, activation)


@njit(cache=True, inline="always")
def _switch_off_clear_rows(coef, beta, p, activation):
    """Pair p's rows clearer than activation [m]: beta -inf, coefficients 0 (linearize_pairs)."""
    for k in range(beta.shape[1]):
        for r in range(4):
            if -beta[p, k, r] > activation:
                beta[p, k, r] = -np.inf
                for s in range(2):
                    for c in range(4):
                        coef[p, s, k, r, c] = 0.0


@njit(cache=True)
def linearize_pairs_with(traj, pair_veh, geom, reach, activation, coef, beta, shifts, known):
    """linearize_pairs with the pairs' normal shifts read from shifts (n, n, 4, 2) where known (n, n) (computed and
    stored where not: pair_merits)."""
    for p in range(pair_veh.shape[0]):
        i, j = pair_veh[p, 0], pair_veh[p, 1]
        if geom.brake_samples > 0 and not known[i, j]:
            shifts[i, j] = pair_shifts(traj[i], traj[j], geom, reach[i], reach[j])
            known[i, j] = True
        pair_rows_with(traj[i], traj[j], geom, reach[i], reach[j], shifts[i, j], coef[p, 0], coef[p, 1], beta[p])
        _switch_off_clear_rows(coef, beta, p, activation)


@njit(cache=True)
def _root(parent, a):
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@njit(cache=True)
def interaction_labels(traj, moving, distance):
    """Connected components of "rear axles within `distance` [m] at the same step" over traj (n, H+1, 4).

    Pairs of parked vehicles do not link. Returns (n,) component labels (the smallest member index).
    """
    n = traj.shape[0]
    parent = np.arange(n)
    for i in range(n):
        for j in range(i + 1, n):
            if (moving[i] or moving[j]) and come_close(traj[i], traj[j], distance):
                ri = _root(parent, i)
                rj = _root(parent, j)
                if ri != rj:
                    parent[max(ri, rj)] = min(ri, rj)
    labels = np.empty(n, dtype=np.int64)
    for i in range(n):
        labels[i] = _root(parent, i)
    return labels


@njit(cache=True)
def relinearize(states0, refs, controls, traj, gains, moving, reach, Q, R, umin, umax, dt, b, geom, params):
    """The re-linearisation loop from the start (controls, traj, gains), which it updates in place; reach (n, 2):
    the vehicles' reaches (collision.py). Returns a LoopResult."""
    n = traj.shape[0]
    shifts = np.zeros((n, n, 4, 2))
    known = np.zeros((n, n), np.bool_)
    viol, min_h = pair_merits(traj, moving, geom, reach, params.pair_cutoff, shifts, known,
                              np.empty((n, n), np.bool_))
    cost = merit_cost(traj, controls, refs, Q, R, params.path_frame)
    return relinearize_from(states0, refs, controls, traj, gains, moving, reach, Q, R, umin, umax, dt, b, geom, params,
                            cost, viol, min_h, shifts, known)


@njit(cache=True)
def relinearize_from(states0, refs, controls, traj, gains, moving, reach, Q, R, umin, umax, dt, b, geom, params,
                     cost, viol, min_h, shifts, known):
    """relinearize with the start's merit terms given (merit_terms: cost, viol, min_h) and its pairs' normal shifts
    (pair_merits: shifts, known, updated in place)."""
    rho, rho_u, sigma, penalty = params.rho, params.rho_input, params.sigma, params.penalty
    tol_p, tol_d, cost_tol, viol_tol = (params.primal_tolerance, params.dual_tolerance, params.cost_tolerance,
                                        params.violation_tolerance)
    cutoff, relax, activation = params.pair_cutoff, params.relaxation, params.row_activation
    v_min, grip = params.v_min, params.grip
    admm_iters = params.iterations
    outer_iters = params.outer_iterations
    if moving.sum() > params.large_component:
        outer_iters = min(outer_iters, params.large_outer_iterations)
        admm_iters = min(admm_iters, params.large_iterations)
    adapt_every = params.adapt_every
    stall_limit = params.stall_iterations
    path_frame = params.path_frame
    n = states0.shape[0]
    H = controls.shape[1]
    flag = np.zeros((n, n), dtype=np.bool_)
    pair_veh = np.empty((0, 2), dtype=np.int64)
    NB = n_blocks(geom, H)
    u = np.zeros((0, 2, NB, 4))
    A = np.empty((n, H, 4, 4))
    B = np.empty((n, H, 4, 2))
    W = np.empty((n, H + 1, 4, 4))
    Rd = np.empty(2)
    sig = sigma  # proximal weight, grown when no step is accepted (trust region)
    state_hessians_into(refs, Q, path_frame, sig, W)
    Rd[0] = 2.0 * R[0]
    Rd[1] = 2.0 * R[1]
    w = np.empty((n, H + 1, 4))
    r = np.empty((n, H, 2))
    lo = np.empty((n, H, 2))
    hi = np.empty((n, H, 2))
    w_in = np.zeros((n, H, 2))
    m_in = np.zeros((n, H, 2))
    du = np.empty((n, H, 2))
    dz = np.empty((n, H + 1, 4))
    K = np.empty((n, H, 2, 4))
    history = np.empty((admm_iters, 3))
    new_traj = np.empty((n, H + 1, 4))
    new_controls = np.empty((n, H, 2))
    new_shifts = np.zeros_like(shifts)   # the candidates' shifts, known where their pair's vehicles did not step
    new_known = np.zeros_like(known)
    violated = np.empty_like(known)
    stepped = np.zeros(n, np.bool_)
    merit = cost + penalty * viol
    total_admm = 0
    primal = 0.0
    dual = 0.0
    outer = 0
    best_worst = max(0.0, -min_h)  # the best worst-row violation so far [m], and outer iterations without progress
    stalled = 0
    for _ in range(outer_iters):
        pair_veh, u = grow_pairs(traj, moving, cutoff, geom, reach, flag, pair_veh, u)
        P = pair_veh.shape[0]
        if P == 0:
            break
        outer += 1
        linearize_group(traj, controls, refs, Q, R, path_frame, umin, umax, v_min, grip, dt, b, A, B, w, r, lo, hi)
        w_in[:] = 0.0
        coef = np.empty((P, 2, NB, 4, 4))
        beta = np.empty((P, NB, 4))
        linearize_pairs_with(traj, pair_veh, geom, reach, activation, coef, beta, shifts, known)
        adj_start, adj_pair, adj_side = build_adjacency(pair_veh, n)
        y = np.zeros((P, 2, NB, 4))
        rho_prev = rho
        its, rho = admm_solve(A, B, W, w, Rd, r, lo, hi, moving, pair_veh, coef, beta, adj_start, adj_pair,
                              adj_side, y, u, w_in, m_in, rho, rho_u, penalty, relax, adapt_every, admm_iters, tol_p,
                              tol_d, du, dz, K, history)
        rho_u *= rho / rho_prev  # the adapted penalties carry over with the scaled multipliers
        total_admm += its
        primal = history[its - 1, 0]
        dual = history[its - 1, 1]
        accepted = False
        alpha = 1.0
        for i in range(n):
            stepped[i] = moving[i] and adj_start[i + 1] > adj_start[i]
        for _ls in range(3):
            for i in range(n):
                for c in range(4):
                    new_traj[i, 0, c] = traj[i, 0, c]
                for k in range(H):
                    for c in range(2):
                        if stepped[i]:
                            v = controls[i, k, c] + alpha * du[i, k, c]
                            for a in range(4):
                                v += K[i, k, c, a] * (new_traj[i, k, a] - traj[i, k, a] - alpha * dz[i, k, a])
                            speed = new_traj[i, k, 3]
                            if c == 0:
                                lo_c = -steer_limit(speed, -umin[0], grip, b)
                                hi_c = steer_limit(speed, umax[0], grip, b)
                            else:
                                lo_c, hi_c = accel_floor(speed, v_min, dt, umin[1], umax[1]), umax[1]
                            new_controls[i, k, c] = min(max(v, lo_c), hi_c)
                        else:
                            new_controls[i, k, c] = controls[i, k, c]
                    if stepped[i]:
                        x1, y1, t1, v1 = step_state(new_traj[i, k, 0], new_traj[i, k, 1], new_traj[i, k, 2],
                                                    new_traj[i, k, 3], new_controls[i, k, 0], new_controls[i, k, 1],
                                                    dt, b)
                        new_traj[i, k + 1, 0] = x1
                        new_traj[i, k + 1, 1] = y1
                        new_traj[i, k + 1, 2] = t1
                        new_traj[i, k + 1, 3] = v1
                    else:
                        for c in range(4):
                            new_traj[i, k + 1, c] = traj[i, k + 1, c]
            for i in range(n):
                for j in range(i + 1, n):
                    new_known[i, j] = known[i, j] and not stepped[i] and not stepped[j]
                    if new_known[i, j]:
                        new_shifts[i, j] = shifts[i, j]
            c_new = merit_cost(new_traj, new_controls, refs, Q, R, path_frame)
            v_new, h_new = pair_merits(new_traj, moving, geom, reach, cutoff, new_shifts, new_known, violated)
            m_new = c_new + penalty * v_new
            if m_new < merit:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:  # the model misled: shrink the trust region and solve again from the same point
            if -min_h < viol_tol:  # clear already: the model finds nothing better
                break
            stalled += 1
            if stall_limit > 0 and stalled >= stall_limit and best_worst >= viol_tol:
                break
            sig *= 4.0
            if sig > 1e4 * max(sigma, 1.0):
                break
            state_hessians_into(refs, Q, path_frame, sig, W)
            continue
        if alpha == 1.0 and sig > sigma:  # full steps again: widen it back
            sig = max(sigma, 0.5 * sig)
            state_hessians_into(refs, Q, path_frame, sig, W)
        for i in range(n):
            if stepped[i]:
                traj[i] = new_traj[i]
                controls[i] = new_controls[i]
                gains[i] = K[i]
        shifts, new_shifts = new_shifts, shifts   # the accepted point's, for its linearisation and the next step
        known, new_known = new_known, known
        change = abs(cost - c_new)  # the tracking cost's, not the merit's: the l1 term keeps shaving
        merit = m_new               # millimetres off many rows long after the plan stopped changing
        cost = c_new
        viol = v_new
        min_h = h_new
        if change < cost_tol * cost and -min_h < viol_tol:
            break
        worst = max(0.0, -min_h)
        if worst < 0.95 * best_worst:
            best_worst = worst
            stalled = 0
        else:
            stalled += 1
        if stall_limit > 0 and stalled >= stall_limit and worst >= viol_tol:
            break
    max_row_violation = max(0.0, -min_h)
    return LoopResult(outer, total_admm, primal, dual, max_row_violation, min_h, cost, pair_veh.shape[0], merit)


class LinearizedOCP(NamedTuple):
    """The convex subproblem of one re-linearisation (shapes as in admm.py); objective in `lq_objective`."""

    A: np.ndarray
    B: np.ndarray
    W: np.ndarray
    w: np.ndarray
    Rd: np.ndarray
    r: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    moving: np.ndarray
    pair_veh: np.ndarray
    coef: np.ndarray
    beta: np.ndarray


def linearized_ocp(traj, controls, refs, moving, Q, R, sigma, umin, umax, dt, b, geom, cutoff,
                   activation=np.inf, v_min=-np.inf, grip=np.inf, path_frame=False, reach=None) -> LinearizedOCP:
    """Build the subproblem solve_group would pose at (traj (n, H+1, 4), controls (n, H, 2)); reach (n, 2) the
    vehicles' reaches (default: all cooperative, collision.nominal_reach)."""
    n, H = controls.shape[:2]
    reach = nominal_reach(n, geom) if reach is None else np.asarray(reach, dtype=np.float64)
    A, B = np.empty((n, H, 4, 4)), np.empty((n, H, 4, 2))
    w, r = np.empty((n, H + 1, 4)), np.empty((n, H, 2))
    lo, hi = np.empty((n, H, 2)), np.empty((n, H, 2))
    Q, R = np.asarray(Q, float), np.asarray(R, float)
    linearize_group(traj, controls, refs, Q, R, bool(path_frame), np.asarray(umin, float), np.asarray(umax, float),
                    v_min, grip, dt, b, A, B, w, r, lo, hi)
    pair_veh, _ = grow_pairs(traj, moving, cutoff, geom, reach, np.zeros((n, n), dtype=np.bool_),
                             np.empty((0, 2), np.int64), np.zeros((0, 2, n_blocks(geom, H), 4)))
    nb = n_blocks(geom, H)
    coef, beta = np.empty((len(pair_veh), 2, nb, 4, 4)), np.empty((len(pair_veh), nb, 4))
    linearize_pairs(traj, pair_veh, geom, reach, activation, coef, beta)
    W = np.empty((n, H + 1, 4, 4))
    state_hessians_into(np.ascontiguousarray(refs, dtype=np.float64), Q, bool(path_frame), float(sigma), W)
    return LinearizedOCP(A, B, W, w, 2 * R, r, lo, hi, moving, pair_veh, coef, beta)


def lq_objective(ocp: LinearizedOCP, du: np.ndarray, dz: np.ndarray) -> float:
    """Model cost change sum_i 1/2 dz'W dz + w'dz + 1/2 du'R du + r'du over moving vehicles."""
    m = ocp.moving
    quadratic = np.einsum("nka,nkab,nkb->", dz[m, 1:], ocp.W[m, 1:], dz[m, 1:])
    return float(0.5 * quadratic + (ocp.w[m, 1:] * dz[m, 1:]).sum()
                 + (0.5 * ocp.Rd * du[m] ** 2 + ocp.r[m] * du[m]).sum())


def row_violation(ocp: LinearizedOCP, dz: np.ndarray) -> float:
    """Worst violation [m] of the linearised collision rows at dz (n, H+1, 4)."""
    if len(ocp.pair_veh) == 0:
        return 0.0
    i, j = ocp.pair_veh[:, 0], ocp.pair_veh[:, 1]
    at = np.minimum(np.arange(1, ocp.beta.shape[1] + 1), dz.shape[1] - 1)  # block k reads step min(k + 1, H)
    lhs = (np.einsum("pkrc,pkc->pkr", ocp.coef[:, 0], dz[i][:, at])
           + np.einsum("pkrc,pkc->pkr", ocp.coef[:, 1], dz[j][:, at]))
    return float(max(0.0, (ocp.beta - lhs).max()))
