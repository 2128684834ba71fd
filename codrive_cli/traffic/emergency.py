"""A cooperative vehicle's last resort against human drivers, between re-plans: one kernel family.

Between re-plans the fleet follows its plans blind, and a plan made round a driver's prediction runs into the
driver when the driver does what it was not predicted to do (brakes for the plan's own vehicle, which it then sees
in its way, or accelerates again). Two checks, each step, for a cooperative vehicle near a human driver:

- `emergency`, behind a driver on its route: the gap is shorter than both braking at their hardest need.
- `conflict_brakes`, any other way round (crossing, turning side by side, cutting the corner): the cooperative
  vehicle on its plan and the driver on its present controls (constant steering and acceleration, the extrapolation
  of automatic emergency braking) or on a path predicted for it now, their boxes come within `margin` of each other before the cooperative vehicle
  could stop plus a step, and they do not if it brakes at its hardest now (steering as it does). Braking where it
  cannot help (the driver would run into the stopped car all the same) would only break the plans made with it, so
  it does not brake then; nor where its plan keeps clear of the driver doing what it does now.

A braked vehicle brakes for one step; the fleet then re-plans (sim/background.py). States (N, 4) [x m, y m, theta
rad, v m/s], controls (N, 2) [delta rad, a m/s^2].
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from codrive_cli.core.bicycle import step_state
from codrive_cli.core.boxes import box_corners, box_gap


class ConflictParams(NamedTuple):
    """Scalars of conflict_brakes."""

    length: float        # body length [m]
    width: float         # body width [m]
    offset: float        # body centre ahead of the rear axle [m]
    wheelbase: float     # [m]
    accel_min: float     # hardest braking [m/s^2] (< 0)
    dt: float            # step [s]
    margin: float        # boxes closer than this conflict [m]
    longest_s: float     # no window longer than this [s]


def emergency(states, rows, ahead, accel_min, dt, margin_m):
    """(M,) bool: rows (M,) that must brake now for the obstacle `ahead` found on their routes: its gap [m] is
    shorter than what braking at |accel_min| [m/s^2] after one step dt [s] needs, if the obstacle brakes as hard,
    plus margin_m [m]."""
    v = np.maximum(states[rows, 3], 0.0)
    need = (v * v - ahead.lead_speed ** 2) / (2.0 * abs(accel_min)) + v * dt + margin_m
    return np.isfinite(ahead.gap) & (ahead.gap < need) & (v > 0.5)


@njit(cache=True)
def conflict_brakes(states, controls, plan_ahead, pairs, paths, path_row, p):
    """(P,) bool: for pairs (P, 2) [cooperative row i, human-driven row j], whether i must brake now (module
    docstring). plan_ahead (N, K, 4): the plan's states from this step on (row 0 now), which i follows going on
    (past its end, on its present controls). j follows paths[path_row[j]] ((M, L, 4), row 0 now) where path_row[j]
    >= 0, else (and past the path's end) its present controls. The window is i's time to rest at |accel_min| plus
    one step, at most longest_s."""
    out = np.zeros(pairs.shape[0], np.bool_)
    ci, cj = np.empty((4, 2)), np.empty((4, 2))
    reach = math.hypot(p.length, p.width) + p.margin   # centres further apart cannot touch
    for q in range(pairs.shape[0]):
        i, j = pairs[q, 0], pairs[q, 1]
        vi, vj = max(states[i, 3], 0.0), max(states[j, 3], 0.0)
        window = min(vi / -p.accel_min + p.dt, p.longest_s)
        steps = int(math.ceil(window / p.dt))
        if _centre_distance(states[i], states[j], p.offset) - (vi + vj) * window > reach:
            continue   # too far apart to meet within the window
        path = paths[path_row[j]] if path_row[j] >= 0 else paths[0, :1]   # (a path of one row: none)
        if _first_conflict(states, i, j, False, controls, plan_ahead[i], path, steps, reach, ci, cj, p) > steps:
            continue
        out[q] = _first_conflict(states, i, j, True, controls, plan_ahead[i], path, steps, reach, ci, cj, p) > steps
    return out


@njit(cache=True, inline="always")
def _centre_distance(zi, zj, offset):
    """Distance [m] between the body centres of states zi, zj (4,), offset [m] ahead of their rear axles."""
    return math.hypot(zi[0] - zj[0] + offset * (math.cos(zi[2]) - math.cos(zj[2])),
                      zi[1] - zj[1] + offset * (math.sin(zi[2]) - math.sin(zj[2])))


@njit(cache=True)
def _first_conflict(states, i, j, braking, controls, plan, path, steps, reach, ci, cj, p):
    """The first step (1..steps) at which i (braking: from its state at accel_min, its steering held, not below
    rest; else on its plan (K, 4)) and j (on its path (L, 4), then its controls held) come within margin of each
    other; steps + 1 if none."""
    xi, yi, ti, vi = states[i, 0], states[i, 1], states[i, 2], max(states[i, 3], 0.0)
    xj, yj, tj, vj = states[j, 0], states[j, 1], states[j, 2], max(states[j, 3], 0.0)
    for step in range(1, steps + 1):
        if not braking and step < plan.shape[0]:
            xi, yi, ti, vi = plan[step, 0], plan[step, 1], plan[step, 2], plan[step, 3]
        else:
            ai = max(p.accel_min if braking else controls[i, 1], -max(vi, 0.0) / p.dt)
            xi, yi, ti, vi = step_state(xi, yi, ti, vi, controls[i, 0], ai, p.dt, p.wheelbase)
        if step < path.shape[0]:
            xj, yj, tj, vj = path[step, 0], path[step, 1], path[step, 2], path[step, 3]
        else:
            aj = max(controls[j, 1], -vj / p.dt)
            xj, yj, tj, vj = step_state(xj, yj, tj, vj, controls[j, 0], aj, p.dt, p.wheelbase)
        if math.hypot(xi - xj + p.offset * (math.cos(ti) - math.cos(tj)),
                      yi - yj + p.offset * (math.sin(ti) - math.sin(tj))) > reach:
            continue
        box_corners(xi, yi, ti, p.length, p.width, p.offset, ci)
        box_corners(xj, yj, tj, p.length, p.width, p.offset, cj)
        if box_gap(ci, cj) < p.margin:
            return step
    return steps + 1
