"""The human driver at every step, and its prediction over a planning horizon: one kernel family.

A human-driven vehicle follows its route. What it reacts to is the nearest obstacle ahead on that route: the first
point of any other vehicle's body axis (rear bumper, rear axle, centre, front bumper) within `half_width` of the
route (two half body widths and a margin: the bodies would touch) within `look_ahead_m`, whichever way that vehicle
heads (ahead in its lane, crossing, cutting in, or where its own route leaves the lane); and, up to `ray_m` past its
front bumper, within `half_width` of its own axis, where pure pursuit cuts a corner off the route, unless it heads
against the route where the route comes nearest it (mid-turn, that ray sweeps across the oncoming lanes of the exit);
and the leader of its last step while the two converge (`memory_s`: _converging), when neither finds it now.
Changing lanes is where the route does: a vehicle heading the same way in another lane counts too where its bumpers
will be `merge_s` later at its speed, if that lies on the route where the route has left the driver's lane
(`merge_offset` off its axis): one ahead or abreast at the gap it has now as if it were on the route (the driver lets
it go by and merges behind it), one behind only if merging in front of it now would make it brake harder than
`safe_decel` (MOBIL's safety criterion: Kesting, Treiber and Helbing 2007), and then as a standing obstacle where the
merge would meet it (the driver waits before the merge point). Once the driver is moving over (within a body width
plus COMMITTED_M of that vehicle's axis), a vehicle behind in that lane is its follower, not a reason to stop. One
abreast holds the driver in its lane: it heads along that vehicle's heading, not the route's, until the gap is there.
And its junction stop line (sim/junctions.py, gap acceptance), a standing obstacle `min_gap` beyond the line so that
it comes to rest with its rear axle there. The obstacle's speed is its speed along the route's heading there (0 for
one crossing at right angles). Its acceleration is the smaller IDM response (traffic/idm.py) to the two, clipped to
the vehicle's bounds; its steering is pure pursuit (traffic/pursuit.py) on the route, or along the lane it holds.

The prediction rolls the same IDM forward over the horizon with the obstacle moving on at its present speed, the
stop line fixed and the desired speed that of the route's speed caps where the driver is predicted to be (`idm`),
or keeps the present speed (`constant_speed`); the driver steers as it does (pure pursuit on its route, or along the
lane it holds) on the same kinematic bicycle, so that the prediction cuts the corners it cuts.

Routes come as packed windows (sim/route_pack.py): vehicle i's rows are rows[first[i]:first[i] + size[i]], columns
[x m, y m, s m, heading rad], starting at route index lo[i]. States (N, 4) [x m, y m, theta rad, v m/s].
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from codrive_cli.core.bicycle import step_state
from codrive_cli.traffic.idm import idm_accel
from codrive_cli.traffic.pursuit import pure_pursuit_steer

X, Y, S, HEADING = 0, 1, 2, 3
LOCATE_WINDOW_M = 30.0   # a driver finds itself on its route this far past its last index [m]
NO_LEADER, STOP_LINE = -1, -2
COMMITTED_M = 0.9        # a driver this much closer than two half widths to another lane's axis is merging [m]


class DriveParams(NamedTuple):
    """Scalars of the drive kernel (module docstring)."""

    look_ahead_m: float       # how far along its route a driver looks for obstacles [m]
    front_m: float            # rear axle to front bumper [m]
    rear_m: float             # rear axle to rear bumper [m]
    half_width: float         # a body axis point this close to the route is in the way [m]
    ray_m: float              # ... or this close to the driver's own axis, up to ray_m past its front bumper [m]
    merge_s: float            # a vehicle in another lane is looked at this far ahead in time too [s]
    cos_same: float           # ... when heading the same way as the route there (within acos(cos_same))
    safe_decel: float         # MOBIL's b_safe: the most a new follower may have to brake [m/s^2]
    merge_offset: float       # a route this far beside the driver's own lane axis changes lane there [m]
    wheelbase: float          # [m]
    steer_max: float          # [rad]
    accel_min: float          # hardest braking [m/s^2]
    accel_max: float          # [m/s^2]
    lookahead_m: float        # pure pursuit's shortest look-ahead [m]
    lookahead_s: float        # ... and its look-ahead time [s]
    delta: float              # IDM exponent [-]
    memory_s: float           # a vehicle once found in the way stays so while, at the two's present velocities, they
                              # would come within half_width of each other within this time [s] (0: no memory)


class Drivers(NamedTuple):
    """Per-row IDM parameters (N,): desired speed cap factor is in v0, given per call."""

    time_headway_s: np.ndarray
    min_gap_m: np.ndarray
    accel: np.ndarray
    decel: np.ndarray


class Ahead(NamedTuple):
    """What each driver (M,) sees: its arc length s_now [m] and route index; the leader's bumper gap [m] (inf: none)
    and speed along the route [m/s], leader row (NO_LEADER); the stop line's IDM gap [m] (inf: none)."""

    s_now: np.ndarray
    progress: np.ndarray
    gap: np.ndarray
    lead_speed: np.ndarray
    leader: np.ndarray
    stop_gap: np.ndarray


@njit(cache=True)
def _locate(rows, a, m, x, y, k0):
    """Index (into rows[a:a+m]) of the window point nearest (x, y) searching LOCATE_WINDOW_M on from k0."""
    return _nearest(rows, a, m, x, y, k0, rows[a + k0, S] + LOCATE_WINDOW_M)


@njit(cache=True)
def _nearest(rows, a, m, x, y, k0, s_end):
    """Index (into rows[a:a+m]) of the window point nearest (x, y) from k0 to arc length s_end [m]."""
    best, best_d2 = k0, np.inf
    k = k0
    while k < m and rows[a + k, S] <= s_end:
        d2 = (rows[a + k, X] - x) ** 2 + (rows[a + k, Y] - y) ** 2
        if d2 < best_d2:
            best_d2, best = d2, k
        k += 1
    return best


@njit(cache=True)
def look_ahead(states, on, drivers, progress, lo, first, size, rows, stop_s, params, p, seen):
    """Ahead (module docstring) for drivers (M,) rows into states; progress (N,) route indices (read), stop_s (N,)
    junction stop lines along the routes [m] (inf: none), params: Drivers (N,) arrays; on (N,) bool: the rows that
    are obstacles (on the map); seen (N,): each row's leader at the last step (NO_LEADER: none), kept while it
    converges on the driver (_converging). merge_s = 0 looks at bodies only (no merging)."""
    min_gap = params.min_gap_m
    m_count = drivers.shape[0]
    n = states.shape[0]
    s_now = np.empty(m_count)
    new_progress = np.empty(m_count, np.int64)
    gap = np.full(m_count, np.inf)
    lead_speed = np.zeros(m_count)
    leader = np.full(m_count, NO_LEADER, np.int64)
    stop_gap = np.full(m_count, np.inf)
    reach = p.look_ahead_m + p.front_m + 8.0
    for q in range(m_count):
        i = drivers[q]
        a, m = first[i], size[i]
        if m == 0:
            s_now[q], new_progress[q] = 0.0, progress[i]
            continue
        x, y = states[i, 0], states[i, 1]
        k0 = min(max(progress[i] - lo[i], 0), m - 1)
        k = _locate(rows, a, m, x, y, k0)
        new_progress[q] = lo[i] + k
        s_here = rows[a + k, S]
        s_now[q] = s_here
        if stop_s[i] < np.inf:
            stop_gap[q] = stop_s[i] - s_here + min_gap[i]
        s_far = s_here + p.look_ahead_m + p.front_m
        ci, si = math.cos(states[i, 2]), math.sin(states[i, 2])
        for j in range(n):
            if j == i or not on[j]:
                continue
            dx0, dy0 = states[j, 0] - x, states[j, 1] - y
            if dx0 * dx0 + dy0 * dy0 > reach * reach:
                continue
            cj, sj = math.cos(states[j, 2]), math.sin(states[j, 2])
            vj = max(states[j, 3], 0.0)
            beside = abs(-dx0 * si + dy0 * ci) >= p.half_width   # not in the driver's own lane now
            # MOBIL's safety criterion for a vehicle behind in another lane: does it stay within b_safe of braking
            # if the driver merged in front of it now? (one already in its lane is the driver's follower: ignored)
            behind = dx0 * ci + dy0 * si + p.front_m < -p.rear_m
            unsafe = False
            if beside and behind and vj > 0.0:
                # (moving over already: off its own lane's centre towards the other; lanes are >= 3 m apart)
                in_its_lane = abs(dx0 * sj - dy0 * cj) < p.half_width + COMMITTED_M
                gap_f = -(dx0 * ci + dy0 * si) - p.front_m - p.rear_m
                unsafe = not in_its_lane and idm_accel(vj, max(vj, 1.0), gap_f, vj - max(states[i, 3], 0.0),
                                                       params.time_headway_s[i], min_gap[i], params.accel[i],
                                                       params.decel[i], p.delta) < -p.safe_decel
            for point in range(6):
                # the body's axis now; and, for a vehicle in another lane (ahead, abreast, or behind and closing
                # unsafely), its front and rear bumpers `merge_s` on at its speed: where the route changes lane
                # into its path
                ahead_s = p.merge_s if point >= 4 else 0.0
                if point >= 4 and not (ahead_s > 0.0 and beside and vj > 0.0 and (unsafe or not behind)):
                    continue
                off = (-p.rear_m, 0.0, 0.5 * (p.front_m - p.rear_m), p.front_m, p.front_m, -p.rear_m)[point]
                px = states[j, 0] + (off + vj * ahead_s) * cj
                py = states[j, 1] + (off + vj * ahead_s) * sj
                ds, along, hit = _first_on_route(rows, a, m, k, s_here, s_far, px, py, p.half_width, cj, sj)
                if ahead_s == 0.0:   # and straight ahead of the body, where pure pursuit cuts a corner off the route
                    ax, ay = px - x, py - y
                    forward = ax * ci + ay * si
                    if p.front_m < forward < p.front_m + p.ray_m and abs(-ax * si + ay * ci) < p.half_width \
                            and (ds < 0.0 or forward < ds) \
                            and not _against_route(rows, a, m, k, s_far, px, py, cj, sj, p.cos_same):
                        ds, along = forward, cj * ci + sj * si
                if ds < 0.0 or (ahead_s > 0.0 and along < p.cos_same):
                    continue
                beside_m = abs(-(rows[a + hit, X] - x) * si + (rows[a + hit, Y] - y) * ci)
                if ahead_s > 0.0 and beside_m < p.merge_offset:
                    continue   # the route is still in the driver's lane there: not its merge (one cutting in
                    # is seen when it is in the way; a cooperative one plans round the driver's prediction)
                if ahead_s > 0.0 and behind:   # wait before the merge point until it has gone by
                    g, speed = ds - p.front_m, 0.0
                else:   # where it is now, as if on the route
                    g, speed = ds - p.front_m - vj * ahead_s * max(along, 0.0), max(vj * along, 0.0)
                if g < gap[q]:
                    gap[q] = g
                    lead_speed[q] = speed
                    leader[q] = j
        j = seen[i]
        if j >= 0 and j != leader[q] and j != i and on[j] and p.memory_s > 0.0:
            g, speed = _converging(states, i, j, p)
            if g < gap[q]:
                gap[q], lead_speed[q], leader[q] = g, speed, j
    return Ahead(s_now, new_progress, gap, lead_speed, leader, stop_gap)


@njit(cache=True)
def _converging(states, i, j, p):
    """(bumper gap [m], speed along driver i's heading [m/s]) of vehicle j, which driver i found in its way at the
    last step, if they still converge: their body centres, at their present velocities, come within half_width of
    each other within memory_s and j's body is ahead of i's front bumper; (inf, 0) if not. Mid-turn, the route and
    the ray both swing away from a car that turns into the lane beside the driver's exit, and a driver that forgot
    it there would accelerate again towards it, not brake as it was seen (and predicted) to."""
    ci, si, cj, sj = math.cos(states[i, 2]), math.sin(states[i, 2]), math.cos(states[j, 2]), math.sin(states[j, 2])
    mid = 0.5 * (p.front_m - p.rear_m)
    rx = states[j, 0] + mid * cj - states[i, 0] - mid * ci
    ry = states[j, 1] + mid * sj - states[i, 1] - mid * si
    vi, vj = max(states[i, 3], 0.0), max(states[j, 3], 0.0)
    ux, uy = vj * cj - vi * ci, vj * sj - vi * si
    u2 = ux * ux + uy * uy
    t = min(max(-(rx * ux + ry * uy) / u2, 0.0), p.memory_s) if u2 > 0.0 else 0.0
    if (rx + ux * t) ** 2 + (ry + uy * t) ** 2 >= p.half_width * p.half_width:
        return np.inf, 0.0
    forward = np.inf   # the nearest point of j's body axis along i's heading, ahead of i's front bumper
    for off in (-p.rear_m, p.front_m):
        f = (states[j, 0] + off * cj - states[i, 0]) * ci + (states[j, 1] + off * sj - states[i, 1]) * si
        forward = min(forward, f)
    if forward <= p.front_m:
        return np.inf, 0.0
    return forward - p.front_m, max(vj * (cj * ci + sj * si), 0.0)


@njit(cache=True)
def _against_route(rows, a, m, k, s_far, px, py, cj, sj, cos_same):
    """Whether a vehicle at (px, py) heading (cj, sj) goes against the route (rows[a:a+m] from k to arc length s_far)
    where the route comes nearest to it: within acos(cos_same) of the opposite heading. Off the route, such a one is
    in an oncoming lane, not in the corner that pure pursuit cuts: mid-turn, the ray ahead of a driver sweeps across
    the oncoming lanes of its exit."""
    best = _nearest(rows, a, m, px, py, k, s_far)
    return cj * math.cos(rows[a + best, HEADING]) + sj * math.sin(rows[a + best, HEADING]) < -cos_same


@njit(cache=True)
def _first_on_route(rows, a, m, k, s_here, s_far, px, py, half_width, cj, sj):
    """(arc length ahead of s_here [m] of the first route sample from k on within half_width of (px, py), -1 if
    none before s_far; the cosine between the heading (cj, sj) and the route's there; that sample's index)."""
    kk = k
    while kk < m and rows[a + kk, S] <= s_far:
        ds = rows[a + kk, S] - s_here
        if ds > 0.05 and (rows[a + kk, X] - px) ** 2 + (rows[a + kk, Y] - py) ** 2 < half_width * half_width:
            return ds, cj * math.cos(rows[a + kk, HEADING]) + sj * math.sin(rows[a + kk, HEADING]), kk
        kk += 1
    return -1.0, 0.0, kk


@njit(cache=True)
def _idm_response(v, v0, gap, lead_speed, stop_gap, T, s0, a, b, delta):
    """The smaller IDM acceleration of the leader and the stop line [m/s^2]."""
    acc = idm_accel(v, v0, gap, v - lead_speed, T, s0, a, b, delta)
    if stop_gap < np.inf:
        acc = min(acc, idm_accel(v, v0, stop_gap, v, T, s0, a, b, delta))
    return acc


@njit(cache=True)
def drive_controls(states, drivers, ahead, v0, params, lo, first, size, rows, p):
    """(M, 2) [delta rad, a m/s^2] of drivers (M,) rows: IDM on `ahead` (look_ahead's result) and pure pursuit.
    v0 (N,) desired speed at each row's position [m/s]; params: Drivers (N,) arrays."""
    m_count = drivers.shape[0]
    out = np.zeros((m_count, 2))
    for q in range(m_count):
        i = drivers[q]
        v = states[i, 3]
        acc = _idm_response(v, v0[i], ahead.gap[q], ahead.lead_speed[q], ahead.stop_gap[q],
                            params.time_headway_s[i], params.min_gap_m[i], params.accel[i], params.decel[i], p.delta)
        out[q, 1] = min(max(acc, p.accel_min), p.accel_max)
        a, m = first[i], size[i]
        if m > 1:
            k = min(max(ahead.progress[q] - lo[i], 0), m - 1)
            ld = max(p.lookahead_m, p.lookahead_s * max(v, 0.0))
            hold = _hold_heading(states, i, ahead.leader[q], ahead.gap[q], rows[a + k, HEADING], p.cos_same)
            if not math.isnan(hold):
                out[q, 0] = _steer_along(hold, states[i, 2], ld, p)
            else:
                out[q, 0] = pure_pursuit_steer(states[i, 0], states[i, 1], states[i, 2], v, rows[a:a + m, :2], k,
                                               ld, p.wheelbase, p.steer_max)
    return out


@njit(cache=True, inline="always")
def _steer_along(heading, theta, ld, p):
    """Steering [rad] that turns a vehicle heading theta onto `heading` [rad], at pure pursuit's gain for a goal ld
    [m] ahead along it."""
    alpha = (heading - theta + math.pi) % (2.0 * math.pi) - math.pi
    return min(max(math.atan(2.0 * p.wheelbase * math.sin(alpha) / ld), -p.steer_max), p.steer_max)


@njit(cache=True)
def _hold_heading(states, i, leader, gap, route_heading, cos_same):
    """The heading [rad] along which driver i holds its lane, NaN if it follows its route. A driver whose route
    changes lanes while the leader it found there is abreast (a negative gap) brakes to let it by (look_ahead);
    steering on along the route would take it into that car's side. So it heads along that car's lane meanwhile,
    where the change is along a road: both headings within acos(cos_same) of the route's (route_heading) there."""
    if leader < 0 or gap >= 0.0:
        return math.nan
    theta, theta_other = states[i, 2], states[leader, 2]
    if math.cos(theta_other - route_heading) > cos_same and math.cos(theta - route_heading) > cos_same:
        return theta_other
    return math.nan


@njit(cache=True)
def predict(states, drivers, ahead, v0, params, first, size, rows, horizon, dt, constant_speed, p, caps, caps_first):
    """(M, horizon + 1, 4) predicted states of drivers (M,) along their routes, and (M, horizon, 2) controls [delta
    rad, a m/s^2] that drive them on the bicycle: the module docstring's rollout; row 0 is the present state. caps:
    the desired speed [m/s] at each route row, vehicle i's row r at caps[caps_first[i] + r] (caps_first[i] < 0: v0[i]
    all along)."""
    m_count = drivers.shape[0]
    out = np.empty((m_count, horizon + 1, 4))
    controls = np.zeros((m_count, horizon, 2))
    for q in range(m_count):
        i = drivers[q]
        a, m = first[i], size[i]
        s, v = ahead.s_now[q], max(states[i, 3], 0.0)
        gap, stop_gap = ahead.gap[q], ahead.stop_gap[q]
        out[q, 0] = states[i]
        k = 0
        while m > 0 and k < m - 2 and rows[a + k + 1, S] < s:
            k += 1
        hold = _hold_heading(states, i, ahead.leader[q], gap, rows[a + k, HEADING], p.cos_same) if m > 0 else math.nan
        kp = k
        for step in range(1, horizon + 1):
            if constant_speed:
                acc = 0.0
            else:
                while m > 0 and k < m - 2 and rows[a + k + 1, S] < s:
                    k += 1
                # the desired speed where it is: the caps slow a driver into a turn, as they do when it drives
                desired = caps[caps_first[i] + k] if caps_first[i] >= 0 and m > 0 else v0[i]
                acc = _idm_response(v, desired, gap, ahead.lead_speed[q], stop_gap, params.time_headway_s[i],
                                    params.min_gap_m[i], params.accel[i], params.decel[i], p.delta)
                acc = min(max(acc, p.accel_min), p.accel_max)
                acc = max(acc, -v / dt)
            controls[q, step - 1, 1] = acc
            moved = v * dt + 0.5 * acc * dt * dt
            v_before, v = v, v + acc * dt
            s += moved
            gap += ahead.lead_speed[q] * dt - moved
            stop_gap -= moved
            if m == 0:
                out[q, step] = out[q, step - 1]
                continue
            # the driver's own steering (drive_controls) on the bicycle: pure pursuit cuts the corners of its route
            x, y, theta = out[q, step - 1, 0], out[q, step - 1, 1], out[q, step - 1, 2]
            while kp < m - 1 and (rows[a + kp + 1, X] - x) ** 2 + (rows[a + kp + 1, Y] - y) ** 2 \
                    < (rows[a + kp, X] - x) ** 2 + (rows[a + kp, Y] - y) ** 2:
                kp += 1
            ld = max(p.lookahead_m, p.lookahead_s * v_before)
            if math.isnan(hold):
                delta = pure_pursuit_steer(x, y, theta, v_before, rows[a:a + m, :2], kp, ld, p.wheelbase, p.steer_max)
            else:
                delta = _steer_along(hold, theta, ld, p)
            controls[q, step - 1, 0] = delta
            out[q, step, 0], out[q, step, 1], out[q, step, 2], out[q, step, 3] = step_state(
                x, y, theta, v_before, delta, acc, dt, p.wheelbase)
    return out, controls

