"""Jacobians of the exact discrete bicycle (CoDriveVLM eq. 23) for the iLQR and ADMM kernels.

Notation as in `codrive_cli.core.bicycle`: state z = [x m, y m, theta rad, v m/s], control u = [delta rad, a m/s^2],
wheelbase b [m], step dt [s], g = v dt sin(delta), r = sqrt(b^2 - g^2), f = b + v dt cos(delta) - r.

    A = d z+ / d z  (4, 4),  B = d z+ / d u  (4, 2)

    df/dv = dt cos(delta) + (g / r) dt sin(delta)      df/ddelta = -v dt sin(delta) + (g / r) v dt cos(delta)
    dtheta+/dv = dt sin(delta) / r                      dtheta+/ddelta = v dt cos(delta) / r
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from codrive_cli.core.bicycle import step_state


@njit(cache=True, inline="always")
def write_jacobians(theta, v, delta, dt, b, A, B):
    """Write A (4, 4) and B (4, 2) of one step at (theta, v, delta) into the given arrays (x, y do not enter)."""
    step_jacobians(0.0, 0.0, theta, v, delta, 0.0, dt, b, A, B)


@njit(cache=True, inline="always")
def step_jacobians(x, y, theta, v, delta, a, dt, b, A, B):
    """core.bicycle.step_state and write_jacobians at the same (theta, v, delta) at once, sharing their sines,
    cosines and square root (the same expressions, so the same values): writes A (4, 4), B (4, 2), returns the
    next state (x, y, theta, v)."""
    sd = math.sin(delta)
    cd = math.cos(delta)
    g = v * dt * sd
    r = math.sqrt(b * b - g * g)
    f = b + v * dt * cd - r
    df_dv = dt * cd + g / r * dt * sd
    df_dd = -v * dt * sd + g / r * v * dt * cd
    st = math.sin(theta)
    ct = math.cos(theta)
    for i in range(4):
        for j in range(4):
            A[i, j] = 1.0 if i == j else 0.0
        B[i, 0] = 0.0
        B[i, 1] = 0.0
    A[0, 2] = -f * st
    A[0, 3] = df_dv * ct
    A[1, 2] = f * ct
    A[1, 3] = df_dv * st
    A[2, 3] = dt * sd / r
    B[0, 0] = df_dd * ct
    B[1, 0] = df_dd * st
    B[2, 0] = v * dt * cd / r
    B[3, 1] = dt
    return x + f * ct, y + f * st, theta + math.asin(g / b), v + dt * a


@njit(cache=True, inline="always")
def accel_floor(v, v_min, dt, amin, amax):
    """Smallest admissible acceleration [m/s^2] at speed v [m/s]: amin, raised so that v + dt a >= v_min (the
    state-dependent bound a >= (v_min - v) / dt: braking stops at v_min instead of reversing), at most amax."""
    return min(max(amin, (v_min - v) / dt), amax)


@njit(cache=True, inline="always")
def steer_limit(v, steer_max, grip, b):
    """Largest admissible |delta| [rad] at speed v [m/s]: steer_max, lowered so that the lateral acceleration
    v^2 tan(delta) / b of the kinematic bicycle (wheelbase b [m]) stays within the tyres' grip [m/s^2] (inf: no
    limit). At 10 m/s a grip of 7 m/s^2 allows 0.19 rad; at walking pace steer_max holds."""
    v2 = v * v
    if v2 * math.tan(steer_max) <= grip * b:
        return steer_max
    return math.atan(grip * b / v2)


def steer_limits(v: np.ndarray, steer_max: float, grip: float | None, b: float) -> np.ndarray:
    """steer_limit for an array of speeds v [m/s] (grip None: steer_max everywhere)."""
    if grip is None:
        return np.full(np.shape(v), steer_max)
    with np.errstate(divide="ignore"):
        return np.minimum(steer_max, np.arctan(grip * b / np.square(v)))


@njit(cache=True)
def linearize(states, controls, dt, b, A, B):
    """Jacobians along one trajectory. states: (H+1, 4), controls: (H, 2) -> writes A (H, 4, 4), B (H, 4, 2)."""
    for k in range(controls.shape[0]):
        write_jacobians(states[k, 2], states[k, 3], controls[k, 0], dt, b, A[k], B[k])


@njit(cache=True)
def rollout_into(state, controls, dt, b, out):
    """Open-loop rollout of one vehicle. state: (4,), controls: (H, 2) -> writes out (H+1, 4)."""
    for i in range(4):
        out[0, i] = state[i]
    for k in range(controls.shape[0]):
        x, y, th, v = step_state(out[k, 0], out[k, 1], out[k, 2], out[k, 3], controls[k, 0], controls[k, 1], dt, b)
        out[k + 1, 0] = x
        out[k + 1, 1] = y
        out[k + 1, 2] = th
        out[k + 1, 3] = v


def jacobians(state: np.ndarray, control: np.ndarray, dt: float, b: float) -> tuple[np.ndarray, np.ndarray]:
    """Convenience wrapper for tests: state (4,), control (2,) -> A (4, 4), B (4, 2)."""
    A = np.empty((4, 4))
    B = np.empty((4, 2))
    write_jacobians(float(state[2]), float(state[3]), float(control[0]), dt, b, A, B)
    return A, B
