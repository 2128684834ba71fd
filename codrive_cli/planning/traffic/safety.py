"""Pairs near each other, held (standing, blocked) vehicles, and the safety net over a whole plan.

Held vehicles. A vehicle standing (|v| < `hold.speed`) whose own iLQR plan violates the collision rows against
another vehicle's plan is blocked for this cycle: it holds still (it brakes to rest, steering 0) and becomes a fixed
obstacle, as parked vehicles are. Holding still at v = 0 is always feasible for itself, so this loses no safety
(the others plan around it); it only takes away the decision variables that queued traffic had made the ADMM
iterate over, and in a queue the obstacles cut the interaction graph that chained whole road networks into one
component. Of two standing vehicles that block each other, the follower holds (the one whose partner lies further
ahead along its heading), so a queue discharges from its head; side by side or crossing, the higher index holds, so
two vehicles waiting for each other at a junction cannot hold each other forever.

Safety net. After planning, every pair whose plans come within `cutoff` (whatever component or group they were
in) is checked with the planner's collision rows at the plan's steps (collision.pair_values, margin included, the
braking envelope left out: its linearised half-planes flag oncoming cars passing in adjacent lanes). For a pair violated by
more than `tolerance` [m], its moving vehicles may fall back to braking to rest along their planned steering
(curvature tan(delta) / b does not depend on speed, so the path stays, shorter), with zero feedback gains: one,
the other or both, whichever is verified best against every plan near them, and only if it beats the plan (a
vehicle crossing ahead of another must clear the conflict rather than stop in it). An option brakes with it, down
the chain, every free vehicle that the braking puts into violation: of the step rows (a follower driving into it)
or of the braking envelope, with closest-approach normals (one whose plan, made for the vehicle driving on, ends
where it can no longer stop short of it). The check is repeated with the new plans. Pairs still violated are
counted as unresolved.

The pair kernels are serial, but for the collision rows of THREADED_PAIRS pairs or more: a few microseconds of
work per pair, where a parallel launch costs more than the loop over a few, and far more when the cores are shared
(measured: 0.03 ms serial, 17-40 ms with prange on a busy machine; a sweep's workers run one thread each). The rows
of many pairs run on numba's threads, each taking the next pair as it comes free (core/threads.py): Helsinki-200's
926 calls a run (13-120 pairs each) 0.29 -> 0.14 s on two.

Arrays: traj (N, H+1, 4) [x m, y m, theta rad, v m/s]; controls (N, H, 2) [delta rad, a m/s^2]; pairs (P, 2)
vehicle indices i < j.
"""

from __future__ import annotations

import math

import numpy as np
from numba import get_num_threads, njit, prange
from scipy.spatial import cKDTree

from codrive_cli.planning.admm.collision import Geometry, nominal_reach, pair_values
from codrive_cli.core.bicycle import step_state
from codrive_cli.core.threads import fetch_add


def candidate_pairs(traj: np.ndarray, distance: float, brake_decel: float = 0.0) -> np.ndarray:
    """(P, 2) pairs i < j that close_mask may accept (a superset: start points within distance plus both vehicles'
    largest displacement over the horizon and braking distance). Memory linear in N."""
    if len(traj) < 2:
        return np.empty((0, 2), dtype=np.int64)
    disp = max_displacement(traj)
    if brake_decel > 0:
        disp += np.maximum(traj[:, -1, 3], 0.0).max() ** 2 / (2.0 * brake_decel)
    pairs = cKDTree(traj[:, 0, :2]).query_pairs(distance + 2.0 * disp, output_type="ndarray")
    return np.sort(pairs.astype(np.int64), axis=1).reshape(-1, 2)


@njit(cache=True)
def max_displacement(traj):
    """The largest distance [m] of any vehicle's rear axle at any step from its start, traj (N, H+1, 4): what numpy's
    sqrt(((traj[:, :, :2] - traj[:, :1, :2]) ** 2).sum(axis=2)).max() gives (NaN if any is), without its
    temporaries (two thirds of candidate_pairs' time at 200 vehicles)."""
    best = 0.0
    for i in range(traj.shape[0]):
        x0, y0 = traj[i, 0, 0], traj[i, 0, 1]
        for k in range(traj.shape[1]):
            dx, dy = traj[i, k, 0] - x0, traj[i, k, 1] - y0
            d = math.sqrt(dx * dx + dy * dy)
            if d != d:
                return d
            if d > best:
                best = d
    return best


@njit(cache=True)
def close_mask(traj, pairs, distance, brake_decel=0.0):
    """(P,) bool: the pair's rear axles come within `distance` [m] at some step k >= 1, or (brake_decel > 0
    [m/s^2]) their terminal states within distance plus both braking distances v^2 / 2 d (admm.sqp.come_close_braking)."""
    P = pairs.shape[0]
    out = np.zeros(P, dtype=np.bool_)
    d2 = distance * distance
    H = traj.shape[1] - 1
    for p in range(P):
        i = pairs[p, 0]
        j = pairs[p, 1]
        for k in range(1, traj.shape[1]):
            if (traj[i, k, 0] - traj[j, k, 0]) ** 2 + (traj[i, k, 1] - traj[j, k, 1]) ** 2 < d2:
                out[p] = True
                break
        if not out[p] and brake_decel > 0:
            reach = distance + (max(traj[i, H, 3], 0.0) ** 2 + max(traj[j, H, 3], 0.0) ** 2) / (2.0 * brake_decel)
            out[p] = (traj[i, H, 0] - traj[j, H, 0]) ** 2 + (traj[i, H, 1] - traj[j, H, 1]) ** 2 < reach * reach
    return out


def pair_min_rows(traj: np.ndarray, pairs: np.ndarray, geom: Geometry, reach: np.ndarray | None = None) -> np.ndarray:
    """(P,) smallest collision-row value h [m] of each pair over all blocks (< 0: violated); reach (N, 2): the
    vehicles' reaches in the braking envelope (admm/collision.py; default: every vehicle brakes as planned).
    From THREADED_PAIRS pairs on, on numba's threads, each taking the next pair as it comes free."""
    reach = nominal_reach(len(traj), geom) if reach is None else reach
    threads = get_num_threads()
    if len(pairs) >= THREADED_PAIRS and threads > 1:
        return _pair_min_rows_threaded(traj, pairs, geom, reach, threads)
    return _pair_min_rows(traj, pairs, geom, reach)


THREADED_PAIRS = 32   # pairs (about 4 us each); below, a parallel launch costs more than it saves


@njit(cache=True, parallel=True)
def _pair_min_rows_threaded(traj, pairs, geom, reach, threads):
    P = pairs.shape[0]
    out = np.empty(P)
    taken = np.zeros(1, np.int64)
    for _ in prange(threads):
        while True:
            p = fetch_add(taken, 0, 1)
            if p >= P:
                break
            i, j = pairs[p, 0], pairs[p, 1]
            out[p] = pair_values(traj[i], traj[j], geom, reach[i], reach[j])[0]
    return out


@njit(cache=True)
def _pair_min_rows(traj, pairs, geom, reach):
    P = pairs.shape[0]
    out = np.empty(P)
    for p in range(P):
        i, j = pairs[p, 0], pairs[p, 1]
        out[p] = pair_values(traj[i], traj[j], geom, reach[i], reach[j])[0]
    return out


@njit(cache=True)
def brake_into(traj, controls, gains, index, keep_steering, umin, umax, dt, b):
    """Replace the plans of vehicles `index` by braking to rest from their current state, in place.

    keep_steering: follow the planned steering (the same path, shorter) or drive straight (delta = 0).
    """
    H = controls.shape[1]
    for n in range(index.shape[0]):
        i = index[n]
        for k in range(H):
            if not keep_steering:
                controls[i, k, 0] = 0.0
            v = traj[i, k, 3]
            controls[i, k, 1] = min(max(-v / dt, umin[1]), umax[1])
            x1, y1, t1, v1 = step_state(traj[i, k, 0], traj[i, k, 1], traj[i, k, 2], v, controls[i, k, 0],
                                        controls[i, k, 1], dt, b)
            traj[i, k + 1, 0] = x1
            traj[i, k + 1, 1] = y1
            traj[i, k + 1, 2] = t1
            traj[i, k + 1, 3] = v1
        gains[i] = 0.0


def held_vehicles(traj: np.ndarray, parked: np.ndarray, pairs: np.ndarray, violated: np.ndarray,
                  hold_speed: float) -> np.ndarray:
    """(N,) bool: parked, or standing with a violated pair in the plans `traj` (module docstring; ties by index).

    pairs: (P, 2) close pairs; violated: (P,) bool, those whose plans violate the collision rows (pair_min_rows < 0).
    """
    held = parked.copy()
    if len(pairs) == 0:
        return held
    standing = np.abs(traj[:, 0, 3]) < hold_speed
    bad = pairs[violated]
    i, j = bad[:, 0], bad[:, 1]  # i < j
    held[i[standing[i] & ~standing[j]]] = True            # blocked by a vehicle that is moving
    held[j[standing[j] & ~standing[i]]] = True
    both = standing[i] & standing[j]
    i, j = i[both], j[both]
    # Two standing vehicles: the follower waits for the one ahead of it (holding the leader for its follower
    # would hold the whole queue for ever); side by side or crossing, the higher index waits.
    ahead_of_i = _longitudinal(traj[i, 0], traj[j, 0])    # j's position along i's heading [m]
    ahead_of_j = _longitudinal(traj[j, 0], traj[i, 0])
    i_follows = ahead_of_i - ahead_of_j > 1.0
    held[i[i_follows]] = True
    held[j[~i_follows]] = True                           # j follows i, or a tie
    return held


def _longitudinal(states: np.ndarray, others: np.ndarray) -> np.ndarray:
    """(P,) position of `others` along the heading of `states` (both (P, 4)) [m]: > 0 ahead."""
    d = others[:, :2] - states[:, :2]
    return d[:, 0] * np.cos(states[:, 2]) + d[:, 1] * np.sin(states[:, 2])


def _with_followers(option, traj, controls, gains, pairs, h, settled, geom, stop_geom, tolerance, umin, umax, dt, b):
    """Brake `option` on copies of the plans, then also every free vehicle whose pair with a braked one that
    braking puts into violation, of the step rows (`geom`) or of the braking envelope (`stop_geom`: one that could
    no longer stop short of it), and so on down the chain. Returns (vehicles braked, plans (traj, controls, gains),
    indices of their pairs).

    (Followers of followers count: on Helsinki with 1,000 taxis the net braked a car for the one ahead of it, into
    the path of a third, which could then not stop short of it and hit it two cycles later.)"""
    option = list(option)
    t, c, g = traj.copy(), controls.copy(), gains.copy()  # (small N per call: a handful of pairs)
    fresh = option
    while fresh:
        brake_into(t, c, g, np.asarray(fresh, dtype=np.int64), True, umin, umax, dt, b)
        theirs = np.flatnonzero(np.isin(pairs[:, 0], fresh) | np.isin(pairs[:, 1], fresh))
        rows = pair_min_rows(t, pairs[theirs], geom)
        worse = (rows < -tolerance) & (rows < h[theirs] - 1e-9)
        if stop_geom.brake_samples > 0:
            stops = pair_min_rows(t, pairs[theirs], stop_geom)
            worse |= (stops < -tolerance) & (stops < pair_min_rows(traj, pairs[theirs], stop_geom) - 1e-9)
        fresh = sorted({int(v) for v in pairs[theirs[worse]].ravel() if v not in option and not settled[v]})
        option += fresh
    local = np.flatnonzero(np.isin(pairs[:, 0], option) | np.isin(pairs[:, 1], option))
    return option, t, c, g, local


def safety_net(traj: np.ndarray, controls: np.ndarray, gains: np.ndarray, fixed: np.ndarray, geom: Geometry,
               cutoff: float, tolerance: float, umin: np.ndarray, umax: np.ndarray, dt: float, b: float,
               max_rounds: int = 4, stop_geom: Geometry | None = None) -> dict:
    """Check the whole plan and brake vehicles of violated pairs where that is verified better; in place.

    Per violated pair (worst first), the options "brake i", "brake j", "brake both" (moving, not yet braking) are
    evaluated against every plan near them, and the one with the best worst row over their pairs is applied if it
    beats keeping the plans: braking is not safe by itself (a vehicle crossing ahead of another must clear the
    conflict, not stop in it). Rounds repeat while a braking vehicle puts new pairs in violation.
    fixed: (N,) bool vehicles that already hold still (parked, held). Returns {"fallback": (F,) indices,
    "worst_before": worst row value [m] before, "worst_after": after, "unresolved": pairs still violated}.
    """
    stop_geom = geom if stop_geom is None else stop_geom
    # pairs within the braking reach too: followers that could not stop short of a vehicle the net brakes
    reach = stop_geom.brake_decel if stop_geom.brake_samples > 0 else 0.0
    pairs = candidate_pairs(traj, cutoff, reach)
    pairs = pairs[close_mask(traj, pairs, cutoff, reach) & ~(fixed[pairs[:, 0]] & fixed[pairs[:, 1]])]
    h = pair_min_rows(traj, pairs, geom) if len(pairs) else np.empty(0)
    worst_before = float(h.min(initial=np.inf))
    braking = np.zeros(len(traj), dtype=bool)
    for _ in range(max_rounds):
        bad = np.flatnonzero(h < -tolerance)
        changed = False
        for p in bad[np.argsort(h[bad])]:
            i, j = pairs[p]
            if h[p] >= -tolerance:  # fixed by an earlier choice of this round
                continue
            free = [v for v in (i, j) if not fixed[v] and not braking[v]]
            options = [[v] for v in free] + ([free] if len(free) == 2 else [])
            if not options:
                continue
            # An option must raise this pair's row without lowering the worst row over the pairs of the vehicles it
            # brakes: judged by the worst row alone, a follower was left driving into a vehicle the net had braked,
            # because a third pair of that vehicle stayed the worst either way. And a vehicle whose braking would
            # put a free follower into violation brakes with that follower, rather than drive on into the car
            # ahead of it (both seen in city-1000 at 3,000 trips/h).
            best, best_key, best_plan = None, None, None
            for option in options:
                option, t, c, g, local = _with_followers(option, traj, controls, gains, pairs, h, fixed | braking,
                                                         geom, stop_geom, tolerance, umin, umax, dt, b)
                rows = pair_min_rows(t, pairs[local], geom)
                before = (h[local].min(), h[p])
                key = (rows.min(), rows[int(np.flatnonzero(local == p)[0])])
                raises_pair = key[1] > before[1] + 1e-9 and key[0] >= before[0] - 1e-9
                raises_worst = key[0] > before[0] + 1e-9
                if not (raises_pair or raises_worst):
                    continue
                if best_key is None or key > best_key:
                    best, best_key, best_plan, best_local, best_rows = option, key, (t, c, g), local, rows
            if best is None:
                continue
            for v in best:
                traj[v], controls[v], gains[v] = best_plan[0][v], best_plan[1][v], best_plan[2][v]
                braking[v] = True
            h[best_local] = best_rows   # (only the pairs of the vehicles it braked change: h stays exact)
            changed = True
        if not changed:
            break
    return {"fallback": np.flatnonzero(braking), "worst_before": worst_before,
            "worst_after": float(h.min(initial=np.inf)), "unresolved": int((h < -tolerance).sum())}
