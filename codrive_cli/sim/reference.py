"""Reference trajectories along a route: a speed profile and its time sampling over the planning horizon.

The speed cap along a route is the smallest of the cruise speed v_ref, the curve limit sqrt(a_lat / |kappa|),
a per-point limit (junction boxes: `junctions.box_speed`) and the braking envelope sqrt(2 a_dec (s_end - s)) that
brings the vehicle to rest at the route's end (a pickup or drop-off point). A backward pass makes the cap
reachable with deceleration a_dec everywhere.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def speed_caps(s, heading, v_ref, a_lat, a_dec, limit):
    """Speed cap per route point. s, heading, limit: (M,) [m, rad, m/s] (heading unwrapped; limit inf: none)
    -> (M,) [m/s]."""
    m = s.shape[0]
    cap = np.empty(m)
    for i in range(m):
        cap[i] = min(v_ref, limit[i])
        if 0 < i < m - 1:
            ds = s[i + 1] - s[i - 1]
            if ds > 1e-9:
                kappa = abs(heading[i + 1] - heading[i - 1]) / ds
                if kappa > 1e-9:
                    cap[i] = min(cap[i], math.sqrt(a_lat / kappa))
    cap[m - 1] = 0.0
    for i in range(m - 2, -1, -1):  # braking envelope, ending at rest
        cap[i] = min(cap[i], math.sqrt(cap[i + 1] ** 2 + 2.0 * a_dec * (s[i + 1] - s[i])))
    return cap


@njit(cache=True)
def sample_reference(xy, heading, s, cap, s0, v0, horizon, dt, a_acc, theta_now, s_stop=np.inf, a_stop=1.0):
    """Reference states over the horizon, starting at arc length s0 and speed v0.

    s_stop [m]: a stop line (a junction not yet entered, sim/junctions.py): the speed also keeps below the braking
    envelope sqrt(2 a_stop (s_stop - s)) [a_stop m/s^2], at rest from s_stop on.
    xy: (M, 2) [m]; heading, s, cap: (M,); returns (horizon+1, 4) [x, y, theta, v] whose theta is shifted by a
    multiple of 2 pi to lie within pi of theta_now (the vehicle's heading), so tracking errors never wrap.
    The speed rises from v0 at most a_acc [m/s^2] and never exceeds the cap at the current arc length.
    """
    out = np.empty((horizon + 1, 4))
    m = s.shape[0]
    pos, speed, i = s0, v0, 0
    for k in range(horizon + 1):
        while i < m - 2 and s[i + 1] < pos:
            i += 1
        ds = s[i + 1] - s[i] if m > 1 else 1.0
        w = min(max((pos - s[i]) / ds, 0.0), 1.0) if m > 1 else 0.0
        j = min(i + 1, m - 1)
        out[k, 0] = xy[i, 0] + w * (xy[j, 0] - xy[i, 0])
        out[k, 1] = xy[i, 1] + w * (xy[j, 1] - xy[i, 1])
        out[k, 2] = heading[i] + w * (heading[j] - heading[i])
        limit = cap[i] + w * (cap[j] - cap[i])
        if pos < s_stop:
            limit = min(limit, math.sqrt(2.0 * a_stop * (s_stop - pos)))
        else:
            limit = 0.0
        speed = min(speed + a_acc * dt, limit) if k > 0 else min(max(speed, 0.0), max(limit, speed))
        out[k, 3] = speed
        pos = min(pos + speed * dt, s[m - 1])
    shift = 2.0 * math.pi * math.floor((out[0, 2] - theta_now + math.pi) / (2.0 * math.pi))
    for k in range(horizon + 1):
        out[k, 2] -= shift
    return out

