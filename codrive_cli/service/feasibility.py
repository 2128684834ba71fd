"""Schedule feasibility and cheapest insertion: numba kernels over stop codes and a travel-time matrix.

A schedule is an ordered array of stop codes (2 * rider + kind, see `service.model`), driven from a start
location at a start time with some seats already taken. Checking it walks the stops once: arrival times from
the travel-time matrix T (K, K) [s], plus `dwell` [s] at each stop; a pickup must come no later than the rider's
latest pickup, the load never exceeds the capacity, and each drop-off comes within the rider's longest allowed
ride after the pickup (the actual one for riders on board). The cost is the Alonso-Mora delay: the sum over
drop-offs of (drop-off time - request time - direct ride) [s].

Rider arrays travel together as the tuple `rider_arrays(riders)`:
(origin, destination, t_request, party, picked_at, direct_s, latest_pickup, max_ride_s).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from codrive_cli.service.model import (CAPACITY, DETOUR, MAX_WAIT, ORDER, UNREACHABLE, VIOLATIONS, Evaluation,
                                       Riders, ServiceConstraints, VehicleState, encode)

_EPS = 1e-9


def rider_arrays(riders: Riders) -> tuple:
    return (riders.origin, riders.destination, riders.t_request, riders.party, riders.picked_at,
            riders.direct_s, riders.latest_pickup, riders.max_ride_s)


@njit(cache=True)
def _walk(codes, k0, n, t, loc, load, delay, capacity, dwell, T, rider, out_times):
    """Drive stops k0..n-1 of codes from state (t [s] after dwelling, loc, load, delay [s]); out_times[:k0] must
    hold the earlier stops' arrival times. Returns (violation code, delay [s], time after the last stop [s],
    position of the violating stop or n)."""
    origin, destination, t_request, party, picked_at, direct, latest_pickup, max_ride = rider
    for k in range(k0, n):
        code = codes[k]
        r = code // 2
        pickup = code % 2 == 0
        nxt = origin[r] if pickup else destination[r]
        leg = T[loc, nxt]
        if not np.isfinite(leg):
            return UNREACHABLE, np.inf, np.inf, k
        t += leg
        out_times[k] = t
        if pickup:
            if t > latest_pickup[r] + _EPS:
                return MAX_WAIT, np.inf, np.inf, k
            load += party[r]
            if load > capacity:
                return CAPACITY, np.inf, np.inf, k
        else:
            t_pick = picked_at[r]
            if not np.isfinite(t_pick):
                for q in range(k):
                    if codes[q] == 2 * r:
                        t_pick = out_times[q]
                if not np.isfinite(t_pick):
                    return ORDER, np.inf, np.inf, k
            if t - t_pick > max_ride[r] + _EPS:
                return DETOUR, np.inf, np.inf, k
            load -= party[r]
            delay += t - t_request[r] - direct[r]
        t += dwell
        loc = nxt
    return 0, delay, t, n


@njit(cache=True)
def evaluate_codes(codes, n, start, t0, load0, capacity, dwell, T, rider, out_times):
    """Check the first n stops of codes from location start at time t0 [s] with load0 seats taken.

    rider: the rider-array tuple; out_times: (>= n,) float64 filled with the arrival time at each stop [s].
    Returns (violation code, delay [s], duration [s]).
    """
    status, delay, t_end, _ = _walk(codes, 0, n, t0, start, load0, 0.0, capacity, dwell, T, rider, out_times)
    return status, delay, t_end - t0


@njit(cache=True)
def best_insertion_codes(codes, n, r, start, t0, load0, capacity, dwell, T, rider, buf, times):
    """Cheapest feasible insertion of rider r's pickup and drop-off into the first n stops of codes.

    buf: (>= n + 2,) int64 scratch that holds the best new schedule on return; times: (>= n + 2,) float64 scratch.
    Returns (delay of the new schedule [s] or inf if none is feasible, pickup position, drop-off position);
    ties go to the earliest positions. The base schedule's state after each stop is computed once, so a trial
    is driven only from its pickup on.
    """
    return best_insertion_work(codes, n, r, start, t0, load0, capacity, dwell, T, rider, buf, times,
                               np.empty((3, n + 2)), np.empty((3, n + 2), np.int64))


@njit(cache=True)
def best_insertion_work(codes, n, r, start, t0, load0, capacity, dwell, T, rider, buf, times, work_f, work_i):
    """best_insertion_codes with its working arrays given, for callers in hot loops (no allocation per call):
    work_f: (3, >= n + 2) float64, work_i: (3, >= n + 2) int64."""
    origin, destination, party = rider[0], rider[1], rider[3]
    best = np.inf
    best_i = -1
    best_j = -1
    # state after the first k base stops: time (after dwell), location, load, delay
    st_t, st_delay, base_times = work_f[0], work_f[1], work_f[2]
    st_loc, st_load, trial = work_i[0], work_i[1], work_i[2]
    st_t[0], st_loc[0], st_load[0], st_delay[0] = t0, start, load0, 0.0
    for k in range(n):  # adding stops only delays the others: an infeasible schedule stays infeasible
        status, d, t_end, _ = _walk(codes, k, k + 1, st_t[k], st_loc[k], st_load[k], st_delay[k], capacity, dwell,
                                 T, rider, base_times)
        if status != 0:
            return best, best_i, best_j
        c = codes[k]
        st_t[k + 1], st_delay[k + 1] = t_end, d
        st_loc[k + 1] = origin[c // 2] if c % 2 == 0 else destination[c // 2]
        st_load[k + 1] = st_load[k] + (party[c // 2] if c % 2 == 0 else -party[c // 2])
    latest_pickup = rider[6]
    for i in range(n + 1):
        if st_t[i] + T[st_loc[i], origin[r]] > latest_pickup[r] + _EPS:
            continue  # the pickup after stop i-1 comes too late, whatever follows
        for k in range(i):
            trial[k] = codes[k]
            times[k] = base_times[k]
        for j in range(i, n + 1):
            # new order: codes[:i], P, codes[i:j], D, codes[j:n]
            m = i
            trial[m] = 2 * r
            m += 1
            for k in range(i, j):
                trial[m] = codes[k]
                m += 1
            trial[m] = 2 * r + 1
            m += 1
            for k in range(j, n):
                trial[m] = codes[k]
                m += 1
            status, delay, _, at = _walk(trial, i, n + 2, st_t[i], st_loc[i], st_load[i], st_delay[i], capacity,
                                         dwell, T, rider, times)
            if status == 0 and delay < best - _EPS:
                best, best_i, best_j = delay, i, j
                for k in range(n + 2):
                    buf[k] = trial[k]
            elif status != 0 and at <= j:
                break   # it broke before the drop-off: every later drop-off keeps that prefix, and breaks too
    return best, best_i, best_j


def evaluate_schedule(schedule, vehicle: VehicleState, riders: Riders, time_s: np.ndarray,
                      constraints: ServiceConstraints) -> Evaluation:
    """Check a schedule (Stops, (rider, kind) pairs or codes) for one vehicle; see the module docstring."""
    codes = np.asarray(schedule, np.int64) if isinstance(schedule, np.ndarray) else encode(schedule)
    times = np.full(len(codes), np.nan)
    status, delay, duration = evaluate_codes(codes, len(codes), int(vehicle.location), float(vehicle.t_ready),
                                             int(vehicle.load), int(constraints.capacity), float(constraints.dwell_s),
                                             np.asarray(time_s, float), rider_arrays(riders), times)
    if status:
        times[:] = np.nan
    return Evaluation(VIOLATIONS[int(status)], float(delay), float(duration), times)


def best_insertion(schedule, rider: int, vehicle: VehicleState, riders: Riders, time_s: np.ndarray,
                   constraints: ServiceConstraints) -> tuple[np.ndarray | None, float]:
    """The cheapest feasible schedule with `rider` inserted, as codes, and its delay [s]; (None, inf) if none."""
    codes = np.asarray(schedule, np.int64) if isinstance(schedule, np.ndarray) else encode(schedule)
    n = len(codes)
    buf = np.empty(n + 2, np.int64)
    delay, i, _ = best_insertion_codes(codes, n, int(rider), int(vehicle.location), float(vehicle.t_ready),
                                       int(vehicle.load), int(constraints.capacity), float(constraints.dwell_s),
                                       np.asarray(time_s, float), rider_arrays(riders), buf, np.empty(n + 2))
    return (buf.copy(), float(delay)) if i >= 0 else (None, np.inf)
