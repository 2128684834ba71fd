"""The fleet's per-step bookkeeping in one pass each (numba): the odometers after the bicycle step (sim/stepping.py)
and the vehicles at their next stop (sim/serving.py).

Each computes what its numpy form did, value for value: numba's hypot gave numpy's on every one of 7 million
pairs over seven scales, a sum is the same addition, and a NaN compares false in both. Called every step, where the numpy forms' few small array
operations cost more than the arithmetic.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def drive_odometers(previous, states, n_onboard, odometer, empty_odometer):
    """Add each vehicle's step length [m] (the rear axle's displacement from previous (N, 4) to states (N, 4)) to
    odometer (N,), and to empty_odometer (N,) when nobody is on board (n_onboard (N,) == 0); in place."""
    for i in range(states.shape[0]):
        moved = math.hypot(states[i, 0] - previous[i, 0], states[i, 1] - previous[i, 1])
        odometer[i] += moved
        empty_odometer[i] += 0.0 if n_onboard[i] > 0 else moved


@njit(cache=True)
def at_stops(states, target_xy, radius, serve_speed):
    """(K,) int64 ascending: the vehicles whose rear axle (states (N, 4)) lies within radius [m] of its target
    (target_xy (N, 2), NaN: none) and, unless serve_speed is NaN, whose |speed| is at most serve_speed [m/s]."""
    out = np.empty(states.shape[0], np.int64)
    k = 0
    for i in range(states.shape[0]):
        if not math.hypot(states[i, 0] - target_xy[i, 0], states[i, 1] - target_xy[i, 1]) <= radius:
            continue
        if serve_speed == serve_speed and not abs(states[i, 3]) <= serve_speed:
            continue
        out[k] = i
        k += 1
    return out[:k]
