"""The starts of a subgraph's cooperative solve, and the solve per subgraph that keeps the best of them.

The re-linearisation loop (admm/sqp.py) runs from the iLQR plans and, if their collision rows are violated, also
(`yield_start`, our addition) from the same plans with one vehicle of every violated pair giving way
(`yielding_start`) and, if no result is clear, from both braking straight ahead (`braking_start`, our addition);
the result with the lowest merit is kept (`solve_group`). `solve_groups` runs the subgraphs in parallel.

params: an admm.sqp.AdmmParams record; geom: an admm.collision.Geometry. Shapes as in admm/ilqr.py; a subgraph is
a contiguous block of the arrays.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

from codrive_cli.planning.admm.collision import pair_values
from codrive_cli.planning.admm.sqp import come_close_braking, merit_cost, pair_merits, relinearize, relinearize_from
from codrive_cli.core.bicycle import step_state
from codrive_cli.core.threads import fetch_add


class GroupStats(NamedTuple):
    """What the cooperative solve of one subgraph reports (admm.sqp.LoopResult over all its starts)."""

    outer_iterations: int   # re-linearisations
    admm_iterations: int    # ADMM iterations, all starts together
    primal: float           # last ADMM primal residual [m]
    dual: float             # ... and dual residual [m]
    violation: float        # worst row violation of the result [m]
    min_row: float          # smallest row value of the result [m]
    cost: float             # tracking cost of the result
    pairs: int              # pairs with rows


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
    reach = geom.front_offset + geom.semi_major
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
            _give_way(traj[i], controls[i], s_stop[i], geom.brake_decel, umin, umax, dt, b, new_traj[i],
                      new_controls[i])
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
def violated_pairs(traj, moving, geom, reach, cutoff):
    """(n, n) bool, set at [i, j] for i < j: the pair, one of them moving, has violated collision rows (braking
    envelope included). Computed once for both alternative starts."""
    n = traj.shape[0]
    out = np.zeros((n, n), dtype=np.bool_)
    for i in range(n):
        for j in range(i + 1, n):
            out[i, j] = ((moving[i] or moving[j]) and come_close_braking(traj[i], traj[j], cutoff, geom, reach[i],
                                                                          reach[j])
                         and pair_values(traj[i], traj[j], geom, reach[i], reach[j])[1] > 0.0)
    return out


@njit(cache=True)
def solve_group(states0, refs, controls, traj, gains, moving, reach, Q, R, umin, umax, dt, b, geom, params):
    """Cooperative solve of one subgraph from its iLQR plans (controls, traj, gains updated in place).

    iLQR plans that violate no collision row are kept as they are (`keep_feasible`: each is its own vehicle's
    optimum) and, without it, are the loop's only start. When they violate rows, the loop also runs from the
    yielding start (`yielding_start`, with `yield_start`), and, when no result is yet clear to within `viol_tol`,
    from the braking start
    (`braking_start`); the result with the lowest merit is kept. The iLQR start finds ways around (overtaking,
    swerving), the yielding start one car behind the other where the pair is symmetric, the braking start the
    solutions that the others miss when plans overlap deeply. (Running the braking start always doubled the work
    of dense traffic for no gain where the first already converged clear.)
    reach (n, 2): the vehicles' reaches (admm/collision.py). Returns GroupStats.
    """
    # the start's merit terms, which pairs they find violated (violated_pairs) and the pairs' normal shifts, once
    # for the checks here and the loop from this start
    n = traj.shape[0]
    shifts = np.zeros((n, n, 4, 2))
    known = np.zeros((n, n), np.bool_)
    violated = np.zeros((n, n), np.bool_)
    viol, min_row = pair_merits(traj, moving, geom, reach, params.pair_cutoff, shifts, known, violated)
    cost = merit_cost(traj, controls, refs, Q, R, params.path_frame)
    if min_row > params.row_activation or (params.keep_feasible and viol <= 0.0):
        # every row is off at the iLQR plans, or (keep_feasible) none is violated: each plan is its own vehicle's
        # optimum, so together they solve the subgraph (the loop from them moved a vehicle by 1e-5 m median on
        # Helsinki-200, and cost a quarter of the solves' time)
        return GroupStats(0, 0, 0.0, 0.0, 0.0, min_row, cost, 0)
    if viol <= 0.0:
        out = relinearize_from(states0, refs, controls, traj, gains, moving, reach, Q, R, umin, umax, dt, b, geom,
                               params, cost, viol, min_row, shifts, known)
        return GroupStats(out.outer_iterations, out.admm_iterations, out.primal, out.dual, out.violation,
                          out.min_row, out.cost, out.pairs)
    yield_traj = np.empty_like(traj)
    yield_controls = np.empty_like(controls)
    brake_traj = np.empty_like(traj)
    brake_controls = np.empty_like(controls)
    yielding = params.yield_start and yielding_start(traj, controls, moving, violated, umin, umax, dt, b, geom,
                                                  yield_traj, yield_controls)
    braking = braking_start(traj, controls, moving, violated, umin, umax, dt, b, brake_traj, brake_controls)
    start_gains = gains.copy()
    out = relinearize_from(states0, refs, controls, traj, gains, moving, reach, Q, R, umin, umax, dt, b, geom, params,
                           cost, viol, min_row, shifts, known)
    admm_iterations = out.admm_iterations
    if yielding:
        out, its = _better_of(out, states0, refs, controls, traj, gains, yield_controls, yield_traj,
                              start_gains.copy(), moving, reach, Q, R, umin, umax, dt, b, geom, params)
        admm_iterations += its
    if braking and out.violation >= params.violation_tolerance:
        out, its = _better_of(out, states0, refs, controls, traj, gains, brake_controls, brake_traj, start_gains,
                              moving, reach, Q, R, umin, umax, dt, b, geom, params)
        admm_iterations += its
    return GroupStats(out.outer_iterations, admm_iterations, out.primal, out.dual, out.violation, out.min_row,
                      out.cost, out.pairs)


@njit(cache=True)
def _better_of(out, states0, refs, controls, traj, gains, alt_controls, alt_traj, alt_gains, moving, reach, Q, R,
               umin, umax, dt, b, geom, params):
    """Run the loop from the alternative start; keep whichever of it and the current result (`out`, already in
    controls, traj, gains) has the lower merit. Returns (that LoopResult, the new run's ADMM iterations)."""
    alt = relinearize(states0, refs, alt_controls, alt_traj, alt_gains, moving, reach, Q, R, umin, umax, dt, b,
                      geom, params)
    if alt.merit < out.merit:
        controls[:] = alt_controls
        traj[:] = alt_traj
        gains[:] = alt_gains
        return alt, alt.admm_iterations
    return out, alt.admm_iterations


@njit(cache=True, parallel=True)
def solve_groups(starts, states0, refs, controls, traj, gains, moving, reach, Q, R, umin, umax, dt, b, geom, params,
                 stats, threads):
    """Solve subgraphs g = 0..G-1 (vehicles starts[g]:starts[g+1] of the permuted arrays) in parallel, each of
    `threads` workers (numba.get_num_threads(), passed in: called in here, it keeps the kernel out of the cache)
    taking the next subgraph (in their order: largest first) as it comes free (core/threads.py).

    stats: (G, 8) receives solve_group's GroupStats per subgraph, in its field order. Arrays are updated in place.
    """
    G = starts.shape[0] - 1
    taken = np.zeros(1, np.int64)   # subgraphs handed out so far
    for _ in prange(threads):
        while True:
            g = fetch_add(taken, 0, 1)
            if g >= G:
                break
            s = starts[g]
            e = starts[g + 1]
            out = solve_group(states0[s:e], refs[s:e], controls[s:e], traj[s:e], gains[s:e], moving[s:e],
                              reach[s:e], Q, R, umin, umax, dt, b, geom, params)
            stats[g, 0] = out.outer_iterations
            stats[g, 1] = out.admm_iterations
            stats[g, 2] = out.primal
            stats[g, 3] = out.dual
            stats[g, 4] = out.violation
            stats[g, 5] = out.min_row
            stats[g, 6] = out.cost
            stats[g, 7] = out.pairs
