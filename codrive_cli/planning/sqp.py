"""Re-linearisation loop of the cooperative planner for one subgraph, and the parallel driver over subgraphs.

Start: the iLQR plans and, if their collision rows are violated, also (`yield_start`) the same plans with one
vehicle of every violated pair giving way (`yielding_start`) and, if no result is clear, with both braking straight
ahead (`braking_start`); the result with the lowest merit is kept. Per outer iteration
(sequential convex programming on the nonlinear OCP):
  1. grow the pair set with every pair of the subgraph whose rear axles come within `pair_cutoff` [m] at some step
     (pairs are never dropped, so the multipliers of a pair survive re-linearisation as warm starts);
  2. linearise the bicycle (dynamics.py) and the collision rows (collision.py) around the current trajectories;
     the cost is exact (quadratic) plus a proximal term sigma ||dz||^2 that keeps the step where the model is valid;
  3. solve the linearised OCP by decentralised ADMM (admm.py);
  4. line search alpha in {1, 1/2, 1/4} on the exact rollout u = clip(u + alpha du + K (z' - z - alpha dz)) with
     the l1 merit J + M sum max(0, -h) (M = `penalty`, the same as the ADMM cap, so the merit is exact); when no
     step decreases the merit, sigma grows 4x (a smaller trust region) and the iteration is repeated, and it
     shrinks back towards its option value after full steps;
  5. stop when the relative change of the tracking cost is below `cost_tol` and the worst row violation below
     `viol_tol` [m], or when no step is accepted from a point whose worst violation is already below `viol_tol`,
     or when the worst violation has stalled: `stall_iterations` outer iterations in a row without lowering the
     best worst violation so far by 5 % (on Town10HD with 100 vehicles, a start whose plans overlap deeply kept
     0.84 m of violation through all 12 iterations while the braking start cleared it; a plan stuck at its
     irreducible few centimetres spent thousands of ADMM iterations on no change).

The acceleration keeps the speed floor a_k >= (v_min - v_k) / dt (dynamics.accel_floor), and the steering the
grip limit |delta_k| <= atan(b grip / v_k^2) (dynamics.steer_limit): in the linearised problem as bounds on du at
the linearisation point's speeds, in the rollouts at the rolled-out speeds (exact).

Parked vehicles (moving = False) keep their trajectory and act as obstacles. A moving vehicle that has no pair
keeps its iLQR plan: nothing constrains it, so that plan is already optimal for the joint problem.

fparams: (13,) [rho, rho_u, sigma, penalty, tol_primal, tol_dual, cost_tol, viol_tol, pair_cutoff, relax,
row_activation, v_min m/s, grip m/s^2 (inf: none)];
iparams: (9,) [admm_iterations, outer_iterations, adapt_every, large_component, large_outer_iterations,
large_admm_iterations, stall_iterations, path_frame, yield_start] (a component with more than large_component
moving vehicles gets the smaller caps; path_frame 1: Q's position weights along and across the reference heading,
ilqr.py; yield_start 1: the yielding start too).
Shapes as in ilqr.py; a subgraph is a contiguous block of the arrays.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

from codrive_cli.core.bicycle import step_state
from codrive_cli.planning.admm import admm_solve, build_adjacency
from codrive_cli.planning.collision import n_blocks, pair_rows_into, pair_values
from codrive_cli.planning.dynamics import accel_floor, linearize, steer_limit
from codrive_cli.planning.ilqr import add_state_gradient, add_state_hessian, tracking_cost


@njit(cache=True)
def come_within(zi, zj, cutoff):
    """True when two trajectories (H+1, 4) come within cutoff [m] of each other at a step k >= 1."""
    c2 = cutoff * cutoff
    for k in range(1, zi.shape[0]):
        if (zi[k, 0] - zj[k, 0]) ** 2 + (zi[k, 1] - zj[k, 1]) ** 2 < c2:
            return True
    return False


@njit(cache=True)
def _close_braking(zi, zj, cutoff, geom):
    """come_within, or terminal states within cutoff plus both braking distances (v^2 / 2 d): the braking envelope's
    rows (collision.py) reach that far, so a pair closing at speed gets its rows before it is too late to brake."""
    if come_within(zi, zj, cutoff):
        return True
    if geom[7] <= 0:
        return False
    H = zi.shape[0] - 1
    reach = cutoff + (max(zi[H, 3], 0.0) ** 2 + max(zj[H, 3], 0.0) ** 2) / (2.0 * geom[6])
    return (zi[H, 0] - zj[H, 0]) ** 2 + (zi[H, 1] - zj[H, 1]) ** 2 < reach * reach


@njit(cache=True)
def merit_terms(traj, controls, refs, moving, Q, R, path_frame, geom, cutoff):
    """(total tracking cost, total violation [m], min row value [m]) of a subgraph's trajectories (n, H+1, 4)."""
    n = traj.shape[0]
    cost = 0.0
    for i in range(n):
        cost += tracking_cost(traj[i], controls[i], refs[i], Q, R, path_frame)
    viol = 0.0
    min_h = np.inf
    for i in range(n):
        for j in range(i + 1, n):
            if (moving[i] or moving[j]) and _close_braking(traj[i], traj[j], cutoff, geom):
                h, v = pair_values(traj[i], traj[j], geom)
                viol += v
                min_h = min(min_h, h)
    return cost, viol, min_h


@njit(cache=True, inline="always")
def brake_to_rest(v, dt, amin, amax):
    """Acceleration [m/s^2] that brakes towards v = 0 as hard as the box allows, without overshooting it."""
    return min(max(-v / dt, amin), amax)


@njit(cache=True)
def braking_start(traj, controls, moving, violated, umin, umax, dt, b, new_traj, new_controls):
    """Alternative warm start: every moving vehicle with a violated pair (`violated_pairs`) brakes straight ahead
    at umin[1] (to rest, not beyond). Writes new_traj, new_controls; returns whether any vehicle was changed.

    This is the manoeuvre the braking envelope of the previous plan certified (collision.py), so it is clear
    whenever that plan was; and where the iLQR plans overlap deeply, their linearised rows point at the nearest
    way out, which can be forwards through the obstacle, while from the braking start it is backwards.
    """
    n = traj.shape[0]
    brake = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        for j in range(i + 1, n):
            if violated[i, j]:
                brake[i] = moving[i]
                brake[j] = moving[j]
    new_traj[:] = traj
    new_controls[:] = controls
    for i in range(n):
        if not brake[i]:
            continue
        for k in range(controls.shape[1]):
            new_controls[i, k, 0] = 0.0
            new_controls[i, k, 1] = brake_to_rest(new_traj[i, k, 3], dt, umin[1], umax[1])
            x1, y1, t1, v1 = step_state(new_traj[i, k, 0], new_traj[i, k, 1], new_traj[i, k, 2], new_traj[i, k, 3],
                                        new_controls[i, k, 0], new_controls[i, k, 1], dt, b)
            new_traj[i, k + 1, 0] = x1
            new_traj[i, k + 1, 1] = y1
            new_traj[i, k + 1, 2] = t1
            new_traj[i, k + 1, 3] = v1
    return brake.any()


@njit(cache=True)
def yielding_start(traj, controls, moving, violated, umin, umax, dt, b, geom, new_traj, new_controls):
    """Alternative warm start: in every violated pair (`violated_pairs`) one vehicle gives way (`yielder`): along
    its iLQR path it brakes so as to stand before it comes within `reach` of the other's planned path
    (`_give_way`), while the other keeps its iLQR plan. Writes new_traj, new_controls; returns whether any
    vehicle was changed.

    Why: a pair's problem is often symmetric (two cars reaching a junction from two arms at the same distance and
    speed, which a regular grid at one cruise speed makes common), and from a symmetric start the solve stays
    symmetric: both brake, or both swerve to the same side, and stand or drive on side by side inside each other's
    ellipses. From the yielding start the solve finds one car behind the other (city-1000, 3-s horizon, 806 s:
    merit 236 against 2,076 for the braking start, whose side-by-side plan put the pair 4.9 m apart, converging,
    at the next re-plan, and into a collision 0.1 s later).
    reach = the front circle's offset plus the ellipse's semi-major axis [m]: standing there, its front circle
    keeps clear of a body on the other's path.
    """
    n = traj.shape[0]
    reach = geom[0] + geom[2]
    s_stop = np.full(n, np.inf)
    for i in range(n):
        for j in range(i + 1, n):
            if violated[i, j]:
                if yielder(traj[i], traj[j], moving[i], moving[j], reach) == 0:
                    s_stop[i] = min(s_stop[i], _arc_to_near(traj[i], traj[j], reach))
                else:
                    s_stop[j] = min(s_stop[j], _arc_to_near(traj[j], traj[i], reach))
    new_traj[:] = traj
    new_controls[:] = controls
    changed = False
    for i in range(n):
        if s_stop[i] < np.inf:
            _give_way(traj[i], controls[i], s_stop[i], geom[6], umin, umax, dt, b, new_traj[i], new_controls[i])
            changed = True
    return changed


@njit(cache=True)
def yielder(zi, zj, moving_i, moving_j, reach):
    """Which of a conflicting pair gives way: 0 for i, 1 for j (trajectories (H+1, 4); at least one moving).

    A parked or held vehicle never does; of two moving ones the follower (the one with the other ahead of it,
    and itself behind the other), else the one that comes within `reach` [m] of the other's planned path later,
    else (a tie: a symmetric pair) j, the higher index."""
    if not moving_i:
        return 1
    if not moving_j:
        return 0
    dx = zj[0, 0] - zi[0, 0]
    dy = zj[0, 1] - zi[0, 1]
    j_ahead = dx * np.cos(zi[0, 2]) + dy * np.sin(zi[0, 2]) > 0.0
    i_ahead = -(dx * np.cos(zj[0, 2]) + dy * np.sin(zj[0, 2])) > 0.0
    if j_ahead and not i_ahead:
        return 0
    if i_ahead and not j_ahead:
        return 1
    return 0 if _first_near(zi, zj, reach) > _first_near(zj, zi, reach) else 1


@njit(cache=True)
def _first_near(zi, zj, reach):
    """The first step at which trajectory zi (H+1, 4) comes within reach [m] of any point of zj (H+1 if never)."""
    r2 = reach * reach
    for k in range(zi.shape[0]):
        for m in range(zj.shape[0]):
            if (zi[k, 0] - zj[m, 0]) ** 2 + (zi[k, 1] - zj[m, 1]) ** 2 < r2:
                return k
    return zi.shape[0]


@njit(cache=True)
def _arc_to_near(zi, zj, reach):
    """Arc length [m] along zi (H+1, 4) to its first step within reach [m] of zj's path (inf if it never comes)."""
    k_near = _first_near(zi, zj, reach)
    if k_near >= zi.shape[0]:
        return np.inf
    s = 0.0
    for k in range(k_near):
        s += np.sqrt((zi[k + 1, 0] - zi[k, 0]) ** 2 + (zi[k + 1, 1] - zi[k, 1]) ** 2)
    return s


@njit(cache=True)
def _give_way(z, u, s_stop, decel, umin, umax, dt, b, new_z, new_u):
    """Re-time one plan (z (H+1, 4), u (H, 2)) to stand by arc length s_stop [m]: each step's speed is capped by
    the discrete braking envelope at decel [m/s^2] (harder, up to umin[1], where that is too late), and the
    steering is the plan's at the same arc length, so the path stays the plan's. Writes new_z, new_u."""
    H = u.shape[0]
    s_plan = np.zeros(H + 1)
    for k in range(H):
        s_plan[k + 1] = s_plan[k] + np.sqrt((z[k + 1, 0] - z[k, 0]) ** 2 + (z[k + 1, 1] - z[k, 1]) ** 2)
    new_z[0] = z[0]
    s = 0.0
    m = 0
    for k in range(H):
        while m < H - 1 and s_plan[m + 1] <= s:
            m += 1
        v = new_z[k, 3]
        # after this step's travel (v dt: positions step at the present speed), a speed w brakes to rest within
        # w^2 / 2 decel + w dt / 2 at decel in steps of dt
        rest = max(s_stop - s - max(v, 0.0) * dt, 0.0)
        w = 0.5 * (np.sqrt((decel * dt) ** 2 + 8.0 * decel * rest) - decel * dt)
        target = min(z[k + 1, 3], w)
        new_u[k, 0] = u[m, 0]
        new_u[k, 1] = min(max((target - v) / dt, umin[1]), umax[1])
        if v + new_u[k, 1] * dt < 0.0:         # to rest, not beyond
            new_u[k, 1] = brake_to_rest(v, dt, umin[1], umax[1])
        x1, y1, t1, v1 = step_state(new_z[k, 0], new_z[k, 1], new_z[k, 2], v, new_u[k, 0], new_u[k, 1], dt, b)
        s += np.sqrt((x1 - new_z[k, 0]) ** 2 + (y1 - new_z[k, 1]) ** 2)
        new_z[k + 1, 0] = x1
        new_z[k + 1, 1] = y1
        new_z[k + 1, 2] = t1
        new_z[k + 1, 3] = v1


@njit(cache=True)
def violated_pairs(traj, moving, geom, cutoff):
    """(n, n) bool, set at [i, j] for i < j: the pair, one of them moving, has violated collision rows (braking
    envelope included). Computed once for both alternative starts."""
    n = traj.shape[0]
    out = np.zeros((n, n), dtype=np.bool_)
    for i in range(n):
        for j in range(i + 1, n):
            out[i, j] = ((moving[i] or moving[j]) and _close_braking(traj[i], traj[j], cutoff, geom)
                         and pair_values(traj[i], traj[j], geom)[1] > 0.0)
    return out


@njit(cache=True)
def grow_pairs(traj, moving, cutoff, geom, flag, pair_veh, u):
    """Append newly close pairs; returns (pair_veh, u) grown (old rows and multipliers kept in place).

    u: (P, 2, NB, 4) multipliers."""
    n = traj.shape[0]
    NB = u.shape[2]
    extra = 0
    for i in range(n):
        for j in range(i + 1, n):
            if not flag[i, j] and (moving[i] or moving[j]) and _close_braking(traj[i], traj[j], cutoff, geom):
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
            if not flag[i, j] and (moving[i] or moving[j]) and _close_braking(traj[i], traj[j], cutoff, geom):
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
def linearize_pairs(traj, pair_veh, geom, activation, coef, beta):
    """Collision rows of every pair: coef (P, 2, NB, 4, 4), beta (P, NB, 4) (collision.pair_rows_into).

    Rows clearer than `activation` [m] at the linearisation point are switched off (beta = -inf, no gradient):
    they cannot bind within one step, and leaving them out saves the ADMM their work and their damping.
    """
    for p in range(pair_veh.shape[0]):
        pair_rows_into(traj[pair_veh[p, 0]], traj[pair_veh[p, 1]], geom, coef[p, 0], coef[p, 1], beta[p])
        for k in range(beta.shape[1]):
            for r in range(4):
                if -beta[p, k, r] > activation:
                    beta[p, k, r] = -np.inf
                    for s in range(2):
                        for c in range(4):
                            coef[p, s, k, r, c] = 0.0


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
            if (moving[i] or moving[j]) and come_within(traj[i], traj[j], distance):
                ri = _root(parent, i)
                rj = _root(parent, j)
                if ri != rj:
                    parent[max(ri, rj)] = min(ri, rj)
    labels = np.empty(n, dtype=np.int64)
    for i in range(n):
        labels[i] = _root(parent, i)
    return labels


@njit(cache=True)
def _relinearize(states0, refs, controls, traj, gains, moving, Q, R, umin, umax, dt, b, geom, fparams, iparams):
    """The re-linearisation loop from the start (controls, traj, gains), which it updates in place.

    Returns (outer_iterations, admm_iterations, primal [m], dual [m], violation [m], min_h [m], cost, pairs, merit).
    """
    rho, rho_u, sigma, penalty, tol_p, tol_d, cost_tol, viol_tol, cutoff, relax, activation, v_min, grip = (
        fparams[0], fparams[1], fparams[2], fparams[3], fparams[4], fparams[5], fparams[6], fparams[7], fparams[8],
        fparams[9], fparams[10], fparams[11], fparams[12])
    admm_iters = iparams[0]
    outer_iters = iparams[1]
    if moving.sum() > iparams[3]:
        outer_iters = min(outer_iters, iparams[4])
        admm_iters = min(admm_iters, iparams[5])
    adapt_every = iparams[2]
    stall_limit = iparams[6]
    path_frame = iparams[7] != 0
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
    cost, viol, min_h = merit_terms(traj, controls, refs, moving, Q, R, path_frame, geom, cutoff)
    merit = cost + penalty * viol
    total_admm = 0
    primal = 0.0
    dual = 0.0
    outer = 0
    best_worst = max(0.0, -min_h)  # the best worst-row violation so far [m], and outer iterations without progress
    stalled = 0
    for _ in range(outer_iters):
        pair_veh, u = grow_pairs(traj, moving, cutoff, geom, flag, pair_veh, u)
        P = pair_veh.shape[0]
        if P == 0:
            break
        outer += 1
        linearize_group(traj, controls, refs, Q, R, path_frame, umin, umax, v_min, grip, dt, b, A, B, w, r, lo, hi)
        w_in[:] = 0.0
        coef = np.empty((P, 2, NB, 4, 4))
        beta = np.empty((P, NB, 4))
        linearize_pairs(traj, pair_veh, geom, activation, coef, beta)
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
        for _ls in range(3):
            for i in range(n):
                stepped = moving[i] and adj_start[i + 1] > adj_start[i]
                for c in range(4):
                    new_traj[i, 0, c] = traj[i, 0, c]
                for k in range(H):
                    for c in range(2):
                        if stepped:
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
                    if stepped:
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
            c_new, v_new, h_new = merit_terms(new_traj, new_controls, refs, moving, Q, R, path_frame, geom, cutoff)
            m_new = c_new + penalty * v_new
            if m_new < merit:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:  # the model misled: shrink the trust region and solve again from the same point
            if -min_h < viol_tol and sig > 20.0 * sigma:  # clear already, and two smaller regions failed too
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
            if moving[i] and adj_start[i + 1] > adj_start[i]:
                traj[i] = new_traj[i]
                controls[i] = new_controls[i]
                gains[i] = K[i]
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
    return outer, total_admm, primal, dual, max_row_violation, min_h, cost, pair_veh.shape[0], merit


@njit(cache=True)
def solve_group(states0, refs, controls, traj, gains, moving, Q, R, umin, umax, dt, b, geom, fparams, iparams):
    """Cooperative solve of one subgraph from its iLQR plans (controls, traj, gains updated in place).

    When the iLQR plans violate collision rows, the loop also runs from the yielding start (`yielding_start`,
    with `yield_start`), and, when no result is yet clear to within `viol_tol`, from the braking start
    (`braking_start`); the result with the lowest merit is kept. The iLQR start finds ways around (overtaking,
    swerving), the yielding start one car behind the other where the pair is symmetric, the braking start the
    solutions that the others miss when plans overlap deeply. (Running the braking start always doubled the work
    of dense traffic for no gain where the first already converged clear.)
    Returns (outer_iterations, admm_iterations, primal [m], dual [m], violation [m], min_h [m], cost, pairs).
    """
    cutoff = fparams[8]
    path_frame = iparams[7] != 0
    viol = merit_terms(traj, controls, refs, moving, Q, R, path_frame, geom, cutoff)[1]
    if viol <= 0.0:
        out = _relinearize(states0, refs, controls, traj, gains, moving, Q, R, umin, umax, dt, b, geom, fparams,
                           iparams)
        return out[0], out[1], out[2], out[3], out[4], out[5], out[6], out[7]
    yield_traj = np.empty_like(traj)
    yield_controls = np.empty_like(controls)
    brake_traj = np.empty_like(traj)
    brake_controls = np.empty_like(controls)
    violated = violated_pairs(traj, moving, geom, cutoff)
    yielding = iparams[8] != 0 and yielding_start(traj, controls, moving, violated, umin, umax, dt, b, geom,
                                                  yield_traj, yield_controls)
    braking = braking_start(traj, controls, moving, violated, umin, umax, dt, b, brake_traj, brake_controls)
    start_gains = gains.copy()
    out = _relinearize(states0, refs, controls, traj, gains, moving, Q, R, umin, umax, dt, b, geom, fparams, iparams)
    admm_iterations = out[1]
    if yielding:
        out, its = _better_of(out, states0, refs, controls, traj, gains, yield_controls, yield_traj,
                              start_gains.copy(), moving, Q, R, umin, umax, dt, b, geom, fparams, iparams)
        admm_iterations += its
    if braking and out[4] >= fparams[7]:
        out, its = _better_of(out, states0, refs, controls, traj, gains, brake_controls, brake_traj, start_gains,
                              moving, Q, R, umin, umax, dt, b, geom, fparams, iparams)
        admm_iterations += its
    return out[0], admm_iterations, out[2], out[3], out[4], out[5], out[6], out[7]


@njit(cache=True)
def _better_of(out, states0, refs, controls, traj, gains, alt_controls, alt_traj, alt_gains, moving, Q, R, umin, umax,
               dt, b, geom, fparams, iparams):
    """Run the loop from the alternative start; keep whichever of it and the current result (`out`, already in
    controls, traj, gains) has the lower merit. Returns (that result, the new run's ADMM iterations)."""
    alt = _relinearize(states0, refs, alt_controls, alt_traj, alt_gains, moving, Q, R, umin, umax, dt, b, geom,
                       fparams, iparams)
    if alt[8] < out[8]:
        controls[:] = alt_controls
        traj[:] = alt_traj
        gains[:] = alt_gains
        return alt, alt[1]
    return out, alt[1]


@njit(cache=True, parallel=True)
def solve_groups(starts, states0, refs, controls, traj, gains, moving, Q, R, umin, umax, dt, b, geom, fparams,
                 iparams, stats):
    """Solve subgraphs g = 0..G-1 (vehicles starts[g]:starts[g+1] of the permuted arrays) in parallel.

    stats: (G, 8) receives solve_group's return values per subgraph. Arrays are updated in place.
    """
    G = starts.shape[0] - 1
    for g in prange(G):
        s = starts[g]
        e = starts[g + 1]
        out = solve_group(states0[s:e], refs[s:e], controls[s:e], traj[s:e], gains[s:e], moving[s:e], Q, R,
                          umin, umax, dt, b, geom, fparams, iparams)
        stats[g, 0] = out[0]
        stats[g, 1] = out[1]
        stats[g, 2] = out[2]
        stats[g, 3] = out[3]
        stats[g, 4] = out[4]
        stats[g, 5] = out[5]
        stats[g, 6] = out[6]
        stats[g, 7] = out[7]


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
                   activation=np.inf, v_min=-np.inf, grip=np.inf, path_frame=False) -> LinearizedOCP:
    """Build the subproblem solve_group would pose at (traj (n, H+1, 4), controls (n, H, 2))."""
    n, H = controls.shape[:2]
    A, B = np.empty((n, H, 4, 4)), np.empty((n, H, 4, 2))
    w, r = np.empty((n, H + 1, 4)), np.empty((n, H, 2))
    lo, hi = np.empty((n, H, 2)), np.empty((n, H, 2))
    Q, R = np.asarray(Q, float), np.asarray(R, float)
    linearize_group(traj, controls, refs, Q, R, bool(path_frame), np.asarray(umin, float), np.asarray(umax, float),
                    v_min, grip, dt, b, A, B, w, r, lo, hi)
    pair_veh, _ = grow_pairs(traj, moving, cutoff, geom, np.zeros((n, n), dtype=np.bool_), np.empty((0, 2), np.int64),
                             np.zeros((0, 2, n_blocks(geom, H), 4)))
    nb = n_blocks(geom, H)
    coef, beta = np.empty((len(pair_veh), 2, nb, 4, 4)), np.empty((len(pair_veh), nb, 4))
    linearize_pairs(traj, pair_veh, geom, activation, coef, beta)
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
