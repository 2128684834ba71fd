"""The plan's feedback law for the whole fleet in one pass (numba): u = u_plan + K (z - z_plan), clipped to the
input box.

The arithmetic is numpy's, operation for operation, so the controls are bit-identical to the vectorised form
`u = controls + einsum("nij,nj->ni", K, error)` with the heading error wrapped by `(e + pi) % (2 pi) - pi`, then
`np.clip`: numpy's einsum sums the four products of a row in two lanes, (p0 + p2) + (p1 + p3), into an output
that starts at +0.0 (so a sum of zeros is +0.0), and np.clip keeps the bound unless the value lies strictly beyond
it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit


class AccelBox(NamedTuple):
    accel_min: float   # [m/s^2]
    accel_max: float   # [m/s^2]


@njit(cache=True)
def _clip(x, low, high):
    """np.clip of one value: NaN stays NaN, the bound wins unless x lies strictly beyond it."""
    if x != x:
        return x
    x = x if x > low else low
    return x if x < high else high


@njit(cache=True)
def feedback_controls(states, plan_states, plan_controls, gains, j, steer_limit, box):
    """Controls (N, 2) [delta rad, a m/s^2] of the fleet at step j of its plan.

    states: (N, 4) [x m, y m, theta rad, v m/s] now; plan_states: (N, H+1, 4) the plan's states; plan_controls:
    (N, H, 2) its controls; gains: (N, H, 2, 4) its feedback gains; j: the plan's step (< H); steer_limit: (N,)
    [rad] the steering bound of each vehicle (the tyres' grip at its speed); box: AccelBox.
    """
    n = states.shape[0]
    out = np.empty((n, 2))
    error = np.empty(4)
    two_pi = 2.0 * math.pi
    for a in range(n):
        for c in range(4):
            error[c] = states[a, c] - plan_states[a, j, c]
        error[2] = (error[2] + math.pi) % two_pi - math.pi
        for r in range(2):
            feedback = 0.0 + ((gains[a, j, r, 0] * error[0] + gains[a, j, r, 2] * error[2])
                              + (gains[a, j, r, 1] * error[1] + gains[a, j, r, 3] * error[3]))
            out[a, r] = plan_controls[a, j, r] + feedback
        out[a, 0] = _clip(out[a, 0], -steer_limit[a], steer_limit[a])
        out[a, 1] = _clip(out[a, 1], box.accel_min, box.accel_max)
    return out
