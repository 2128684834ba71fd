"""Locked vehicles creep past standing ones at body clearance (planner.options.creep; off by default).

Why. The collision rows keep every other vehicle outside the authors' ellipse round each vehicle (about 10 x 5.7 m
with the margin), whatever the speed. Two or three vehicles that brake to a stand inside a junction box, each in
another's ellipse, are then locked for good: forward-only, none has a plan that clears the others' ellipses, even
while they stand still. On `city-1000` such a knot of three (a left turn met by a straight and an opposing car,
all braking in the box) stood from 690 s to the end of the hour and its queues spread to five junctions. Yet the
turning car's own plan cleared both standing bodies by 0.7 m: a driver would edge past at walking pace.

Rule. A vehicle may creep once it has stood (|v| below the planner's hold speed) for `creep.after_s`, or while it
crept in the previous cycle, if
  - its own tracking plan (the iLQR warm start) moves it,
  - every pair that plan violates is with a standing vehicle (a moving one is left to the cooperative solve),
  - no vehicle near it creeps this cycle (candidates are taken in index order; judged against each other's
    poses, two standing side by side once crept into each other on plans steering towards their paths), and
  - the plan, extended by braking straight to rest at `collision.brake_decel` from its end, keeps `creep.clearance` [m]
    between the vehicle boxes against the current pose of every standing vehicle near it, partner or not (a
    standing vehicle whose own plan moves may yet be held still this cycle: judged by its plan, such cars were
    driven into 14 times in the first 24 minutes of `city-1000`), or, towards one it already stands closer to,
    comes no closer than it is (`keeps_clear`);
  - and the same against every pose at which a moving vehicle near it would come to rest, braking straight from
    now at `collision.brake_decel` or harder (`braking_poses`): a creeping car is a fixed obstacle, so a car coming the
    other way can only brake for it, and on Helsinki (1,000 taxis, 474 s) one braked to rest 0.4 m ahead of a
    creeping car that had sped up to 2 m/s towards where it would stand, too close to stop short.
A creeping vehicle keeps its tracking plan and becomes a fixed obstacle for everyone else, as held vehicles are,
and its standing partners hold still for the cycle (planned around it, a partner whose rows against it start
violated could move into it: that is how the first version collided, 5 times in 900 s of `city-1000`). So the
pairs between a creeping vehicle and its partners are the only rows it violates, their bodies stay
`creep.clearance` apart, and everyone else plans around its moving body with the usual rows.

Arrays: traj (N, H+1, 4) [x m, y m, theta rad, v m/s]; pairs (P, 2) int vehicle indices.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from codrive_cli.core.bicycle import step_state
from codrive_cli.core.boxes import box_corners, box_gap

MOVES_M = 0.5            # [m] a plan shorter than this does not count as moving
CREEP_LOOKAHEAD_M = 3.0  # [m] pure pursuit's look-ahead for a creeping vehicle
ROOM_TOLERANCE_M = 1e-6  # [m] a plan's first pose is the vehicle's present one: its gap, to rounding


@njit(cache=True)
def plan_clearance(plan, pose, length, width, offset, brake_decel):
    """Smallest box gap [m] between a plan (H+1, 4) and a vehicle standing at pose (4,), the plan extended by
    braking straight to rest at brake_decel [m/s^2] from its last state (0 when the boxes overlap)."""
    mine = np.empty((4, 2))
    other = np.empty((4, 2))
    box_corners(pose[0], pose[1], pose[2], length, width, offset, other)
    best = np.inf
    for k in range(plan.shape[0]):
        box_corners(plan[k, 0], plan[k, 1], plan[k, 2], length, width, offset, mine)
        best = min(best, box_gap(mine, other))
    x, y, th, v = plan[-1, 0], plan[-1, 1], plan[-1, 2], max(plan[-1, 3], 0.0)
    stop = v * v / (2.0 * brake_decel) if brake_decel > 0 else 0.0
    for m in range(1, 5):
        s = stop * m / 4.0
        box_corners(x + s * math.cos(th), y + s * math.sin(th), th, length, width, offset, mine)
        best = min(best, box_gap(mine, other))
    return best


def keeps_clear(plan: np.ndarray, pose: np.ndarray, box: tuple[float, float, float], clearance: float,
                brake_decel: float) -> bool:
    """Whether a plan (H+1, 4) from its first pose, extended by braking at brake_decel [m/s^2], keeps `clearance`
    [m] of box gap to a vehicle standing at pose (4,), or, from one it already stands closer to (but not touching),
    comes no closer than it is: knots brake their cars to rest a few decimetres apart, and a plan that moves along
    or away from such a body is as safe as standing there (the back-off's way back was already judged so)."""
    now = plan_clearance(plan[:1], pose, *box, 0.0)
    room = min(clearance, now) - ROOM_TOLERANCE_M if now > ROOM_TOLERANCE_M else clearance
    return plan_clearance(plan, pose, *box, brake_decel) >= room


@njit(cache=True)
def pursuit_plan(state, ref, top_speed, accel, dt, wheelbase, steer_max, lookahead_m):
    """A creeping vehicle's own plan: pure pursuit of its reference path from state (4,) over the H steps of ref
    (H+1, 4), at the reference speed capped at top_speed [m/s], speeding up at accel [m/s^2] and braking as the
    reference does. The target is the first reference point lookahead_m [m] away (else the last one). Unlike the
    tracking plan, whose steering weight keeps a car at rest from turning onto a curve within one 2-s plan, it
    follows the path round a junction at walking pace. Returns (states (H+1, 4), controls (H, 2) [delta, a])."""
    H = ref.shape[0] - 1
    states = np.empty((H + 1, 4))
    controls = np.zeros((H, 2))
    states[0] = state
    for k in range(H):
        x, y, th, v = states[k, 0], states[k, 1], states[k, 2], states[k, 3]
        j = k + 1
        while j < H and math.hypot(ref[j, 0] - x, ref[j, 1] - y) < lookahead_m:
            j += 1
        dx, dy = ref[j, 0] - x, ref[j, 1] - y
        dist = math.hypot(dx, dy)
        alpha = math.atan2(dy, dx) - th
        alpha = (alpha + math.pi) % (2.0 * math.pi) - math.pi
        target = min(top_speed, max(ref[k + 1, 3], 0.0))
        if abs(alpha) > 0.5 * math.pi or dist < 0.2:
            target = 0.0                          # the path lies behind: stand
        delta = math.atan2(2.0 * wheelbase * math.sin(alpha), max(dist, 1e-6))
        delta = min(max(delta, -steer_max), steer_max)
        a = min(max((target - v) / dt, -4.0 * accel), accel)
        a = max(a, -v / dt)                       # forward only: brake to a stand, never reverse
        controls[k, 0], controls[k, 1] = delta, a
        x1, y1, t1, v1 = step_state(x, y, th, v, delta, a, dt, wheelbase)
        states[k + 1, 0], states[k + 1, 1], states[k + 1, 2], states[k + 1, 3] = x1, y1, t1, v1
    return states, controls


def braking_poses(state: np.ndarray, brake_decel: float, samples: int = 4) -> np.ndarray:
    """Where a vehicle in state (4,) may come to rest if it brakes straight from now at brake_decel [m/s^2] or
    harder: samples + 1 poses (K, 4) at rest from its present one to its stop point."""
    v = max(float(state[3]), 0.0)
    stop = v * v / (2.0 * brake_decel) if brake_decel > 0 else 0.0
    s = stop * np.arange(samples + 1) / samples
    poses = np.repeat(state[None, :], samples + 1, axis=0)
    poses[:, 0] += s * math.cos(state[2])
    poses[:, 1] += s * math.sin(state[2])
    poses[:, 3] = 0.0
    return poses


def neighbours_of(pairs: np.ndarray, c: int) -> np.ndarray:
    """Indices paired with vehicle c in pairs (P, 2)."""
    return np.concatenate([pairs[pairs[:, 0] == c, 1], pairs[pairs[:, 1] == c, 0]])


class Creep(NamedTuple):
    moving: np.ndarray    # (N,) bool: vehicles that creep on their own plans this cycle
    waiting: np.ndarray   # (N,) bool: their standing partners, which hold still while they pass
    states: np.ndarray    # (N, H+1, 4) the plans judged (the candidates' own plans in their rows)
    controls: np.ndarray  # (N, H, 2)


def creeping_vehicles(traj: np.ndarray, controls: np.ndarray, near: np.ndarray, violated: np.ndarray,
                      eligible: np.ndarray, hold_speed: float, box: tuple[float, float, float], clearance: float,
                      brake_decel: float) -> Creep:
    """The vehicles that creep this cycle and the partners that wait for them (module docstring).

    traj: plans (a candidate's own plan in its row), controls: (N, H, 2) theirs; near: (P, 2) pairs whose tracking
    plans come close; violated: (P,) bool, those whose tracking plans violate the collision rows; eligible: (N,)
    bool (stood long enough, or crept last cycle); box: vehicle (length, width, centre offset ahead of the rear
    axle) [m].
    """
    creep = np.zeros(len(traj), dtype=bool)
    waiting = np.zeros(len(traj), dtype=bool)
    standing = np.abs(traj[:, 0, 3]) < hold_speed
    moves = np.hypot(*(traj[:, -1, :2] - traj[:, 0, :2]).T) > MOVES_M
    bad = near[violated]
    for c in np.flatnonzero(eligible & moves):
        partners = neighbours_of(bad, c)
        if not len(partners) or waiting[c] or not standing[partners].all():
            continue
        neighbours = neighbours_of(near, c)
        if creep[neighbours].any():    # one creeper per neighbourhood: two side by side, each judged against the
            continue                   # other's pose, steered into each other (city-1000, 3,000 trips/h)
        if all(keeps_clear(traj[c], traj[p, 0], box, clearance, brake_decel)
               for p in neighbours[standing[neighbours]]) and \
                all(keeps_clear(traj[c], pose, box, clearance, brake_decel)
                    for m in neighbours[~standing[neighbours]] for pose in braking_poses(traj[m, 0], brake_decel)):
            creep[c] = True
            waiting[partners] = True
    return Creep(creep, waiting, traj, controls)
