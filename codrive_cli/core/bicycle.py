"""Exact discrete kinematic bicycle (CoDriveVLM eq. 23).

Notation: state z = [x m, y m, theta rad, v m/s], control u = [delta rad (front steering), a m/s^2],
wheelbase b [m], step dt [s]. With g = v dt sin(delta) and f = b + v dt cos(delta) - sqrt(b^2 - g^2):

    x+ = x + f cos(theta),  y+ = y + f sin(theta),  theta+ = theta + asin(g / b),  v+ = v + dt a

The rear axle moves on a circle of radius b / tan(delta); for delta = 0 the update is a straight step v dt.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def step_state(x, y, theta, v, delta, a, dt, b):
    """One exact step for one vehicle. Scalars in, 4-tuple (x, y, theta, v) out."""
    g = v * dt * math.sin(delta)
    f = b + v * dt * math.cos(delta) - math.sqrt(b * b - g * g)
    return x + f * math.cos(theta), y + f * math.sin(theta), theta + math.asin(g / b), v + dt * a


def step_fleet(states, controls, dt, wheelbase, v_min=0.0):
    """Advance every vehicle one step.

    states: (N, 4) [x m, y m, theta rad, v m/s]; controls: (N, 2) [delta rad, a m/s^2] -> (N, 4) next states.
    The acceleration is raised to (v_min - v) / dt where it would take the speed below v_min [m/s] (a vehicle
    brakes to a stop, it does not reverse, unless v_min < 0); the planners respect the same bound. v_min: a
    scalar or (N,) per vehicle (a vehicle backing off out of a lock, planning/backoff.py).
    """
    if not (isinstance(v_min, np.ndarray) and v_min.shape == (states.shape[0],) and v_min.dtype == np.float64
            and v_min.flags.c_contiguous):   # (the episode's speed floor is one already)
        v_min = np.ascontiguousarray(np.broadcast_to(np.asarray(v_min, dtype=np.float64), (states.shape[0],)))
    return _step_fleet(states, controls, float(dt), float(wheelbase), v_min)


@njit(cache=True)
def _step_fleet(states, controls, dt, wheelbase, v_min):
    out = np.empty_like(states)
    for i in range(states.shape[0]):
        a = max(controls[i, 1], (v_min[i] - states[i, 3]) / dt)
        x, y, th, v = step_state(states[i, 0], states[i, 1], states[i, 2], states[i, 3],
                                 controls[i, 0], a, dt, wheelbase)
        out[i, 0] = x
        out[i, 1] = y
        out[i, 2] = th
        out[i, 3] = v
    return out


@njit(cache=True)
def rollout(state, controls, dt, wheelbase):
    """Open-loop rollout of one vehicle. state: (4,), controls: (H, 2) -> (H+1, 4) states."""
    H = controls.shape[0]
    out = np.empty((H + 1, 4))
    out[0] = state
    for k in range(H):
        x, y, th, v = step_state(out[k, 0], out[k, 1], out[k, 2], out[k, 3], controls[k, 0], controls[k, 1], dt, wheelbase)
        out[k + 1, 0] = x
        out[k + 1, 1] = y
        out[k + 1, 2] = th
        out[k + 1, 3] = v
    return out
