"""Locked vehicles back off to let another through (AdmmOptions.backoff_after_s; off by default: no vehicle reverses).

Why. Creep (creep.py) frees a vehicle whose own plan clears the standing bodies round it. It cannot free two
vehicles each of whose bodies lies across the other's path. On `city-1000` (2,000 trips/h) two opposing left turns
braked hard in the district's centre box at 930 s, one of them 3.4 m off its path and pointing at the other's nose
1.4 m away; forward only, both stood to the end of the hour, and about 500 busy vehicles stood round them by then.
A driver backs up a few metres.

Rule. A vehicle that has stood for `backoff_after_s` backs off straight (steering 0) when
  - it neither creeps nor waits for a creeping vehicle, and no vehicle near it creeps or backs off this cycle;
  - every pair its own tracking plan violates is with a standing vehicle (it is locked);
  - one of those partners p has a plan that moves (its creep plan where it may creep, else its tracking plan),
    blocked by the vehicle's body (box gap below `creep_clearance` to its pose), that clears it, and keeps clear of
    every other standing vehicle near p as a creeping plan must (creep.keeps_clear), once the vehicle stands d
    metres further back, with d no more than what is left of
    `backoff_m` for this lock, and the whole straight way back keeps `creep_clearance` to the standing vehicles
    (see below);
  - its reverse plan (rest to rest within the horizon, at most `backoff_speed` at `backoff_accel`, this cycle's
    share of d) keeps `creep_clearance` to every near vehicle: to the pose of a standing one, to the tracking plan of
    a moving one step by step. Towards a standing vehicle it already stands closer to than that (knots brake to
    rest a few decimetres apart), the way back need only come no closer than it is.
Like a creeping vehicle it is a fixed obstacle for everyone else, and the standing vehicles near it hold still for
the cycle. It then stands for `backoff_yield_s`, neither driving on nor creeping, so that p goes first (p may
creep from the next cycle on; cooperative.py).
The distance reversed per lock is bounded by `backoff_m`; the count starts again once the vehicle drives on.

Arrays: traj (N, H+1, 4) [x m, y m, theta rad, v m/s]; pairs (P, 2) int vehicle indices.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from codrive_cli.metrics.boxes import _corners, box_gap
from codrive_cli.planning.creep import MOVES_M, keeps_clear, neighbours_of, plan_clearance
from codrive_cli.sim.bicycle import step_state

BACK_STEP_M = 0.25  # [m] resolution of the distance searched for


class BackoffParams(NamedTuple):
    """What a back-off may do: distances [m], speeds [m/s], accelerations [m/s^2], times [s]."""

    room_m: np.ndarray  # (N,) distance each vehicle may still reverse in its present lock
    speed: float        # top reversing speed
    accel: float        # acceleration and braking while reversing
    clearance: float    # box gap kept to every other vehicle
    brake_decel: float  # for the braking extension of the partners' plans (creep.plan_clearance)
    dt: float           # plan step
    wheelbase: float


class Backoff(NamedTuple):
    vehicles: np.ndarray  # (K,) int: the vehicles that reverse this cycle
    states: np.ndarray    # (K, H+1, 4) their reverse plans
    controls: np.ndarray  # (K, H, 2) [delta rad, a m/s^2]
    distance: np.ndarray  # (K,) [m] reversed by each plan
    waiting: np.ndarray   # (N,) bool: standing vehicles near them, held still for the cycle


@njit(cache=True)
def reverse_plan(state, distance, speed, accel, dt, H, wheelbase):
    """Straight reverse of one vehicle from state (4,) over H steps of dt [s]: accelerate backwards at accel
    [m/s^2] up to speed [m/s], and brake so as to stand after `distance` [m] (rest to rest when the horizon allows).
    Returns (states (H+1, 4), controls (H, 2) [delta = 0, a])."""
    states = np.empty((H + 1, 4))
    controls = np.zeros((H, 2))
    states[0] = state
    travelled = 0.0
    for k in range(H):
        v = states[k, 3]
        if v > 0.0:                               # still rolling forward: stop first
            a = -min(accel, v / dt)
        else:
            back, remaining = -v, distance - travelled
            a = min(accel, back / dt)             # brake, unless going faster (or as fast) still stops in time
            for faster in (min(speed, back + accel * dt), back):
                if 0.5 * (back + faster) * dt + faster * faster / (2.0 * accel) <= remaining:
                    a = (back - faster) / dt
                    break
        controls[k, 1] = a
        x, y, th, v1 = step_state(states[k, 0], states[k, 1], states[k, 2], v, 0.0, a, dt, wheelbase)
        states[k + 1, 0], states[k + 1, 1], states[k + 1, 2], states[k + 1, 3] = x, y, th, v1
        if v <= 0.0:
            travelled += math.hypot(x - states[k, 0], y - states[k, 1])
    return states, controls


@njit(cache=True)
def sweep_clearance(plan, other, length, width, offset):
    """Smallest box gap [m] between two plans (H+1, 4) at the same steps (0 when the boxes overlap)."""
    mine = np.empty((4, 2))
    theirs = np.empty((4, 2))
    best = np.inf
    for k in range(plan.shape[0]):
        _corners(plan[k, 0], plan[k, 1], plan[k, 2], length, width, offset, mine)
        _corners(other[k, 0], other[k, 1], other[k, 2], length, width, offset, theirs)
        best = min(best, box_gap(mine, theirs))
    return best


def no_backoff(n: int, horizon: int) -> Backoff:
    """Nobody backs off (n vehicles, plans of `horizon` steps)."""
    return Backoff(np.zeros(0, dtype=np.int64), np.zeros((0, horizon + 1, 4)), np.zeros((0, horizon, 2)),
                   np.zeros(0), np.zeros(n, dtype=bool))


def cycle_reach_m(speed: float, accel: float, horizon_s: float) -> float:
    """Longest rest-to-rest reverse [m] within horizon_s at top speed [m/s] and accel [m/s^2], less a margin for
    the discrete steps."""
    if accel * horizon_s / 2.0 <= speed:
        return 0.9 * accel * horizon_s ** 2 / 4.0
    return 0.9 * speed * (horizon_s - speed / accel)


def backing_vehicles(traj: np.ndarray, near: np.ndarray, violated: np.ndarray, eligible: np.ndarray,
                     busy: np.ndarray, hold_speed: float, box: tuple[float, float, float],
                     params: BackoffParams) -> Backoff:
    """The vehicles that back off this cycle, their reverse plans and the vehicles that wait (module docstring).

    near / violated: as for creep.creeping_vehicles; eligible: (N,) bool, stood for backoff_after_s and not
    yielding after a back-off of their own; busy: (N,) bool, creeping or waiting for a creeping vehicle.
    """
    n, H = traj.shape[0], traj.shape[1] - 1
    standing = np.abs(traj[:, 0, 3]) < hold_speed
    moves = np.hypot(*(traj[:, -1, :2] - traj[:, 0, :2]).T) > MOVES_M
    reach = cycle_reach_m(params.speed, params.accel, H * params.dt)
    waiting = np.zeros(n, dtype=bool)
    backing = np.zeros(n, dtype=bool)
    chosen, plans, controls, distances = [], [], [], []
    bad = near[violated]
    for c in np.flatnonzero(eligible & standing & ~busy & (params.room_m >= BACK_STEP_M)):
        neighbours = neighbours_of(near, c)
        partners = neighbours_of(bad, c)
        if (waiting[c] or not len(partners) or not standing[partners].all() or busy[neighbours].any()
                or backing[neighbours].any()):
            continue
        d = _distance_freeing(traj, near, c, partners[moves[partners]], standing, box, params)
        if d is None:
            continue
        # the whole way back, over as many cycles as it takes, and this cycle's share of it come no closer to a
        # standing neighbour than `clearance`, or than the vehicle stands now: backing away from a car it stopped
        # 0.4 m from is what frees them (a three-car knot in a box stood for the rest of an hour when it was not)
        standing_near = neighbours[standing[neighbours]]
        whole = _straight_back(traj[c, 0], d)
        if not all(keeps_clear(whole, traj[q, 0], box, params.clearance, 0.0) for q in standing_near):
            continue
        plan, u = reverse_plan(traj[c, 0], min(d, reach), params.speed, params.accel, params.dt, H, params.wheelbase)
        if not all(keeps_clear(plan, traj[q, 0], box, params.clearance, 0.0) for q in standing_near):
            continue
        if not all(sweep_clearance(plan, traj[q], *box) >= params.clearance for q in neighbours[~standing[neighbours]]):
            continue
        backing[c] = True
        waiting[neighbours[standing[neighbours]]] = True
        chosen.append(c)
        plans.append(plan)
        controls.append(u)
        distances.append(float(np.hypot(*(plan[-1, :2] - plan[0, :2]))))
    if not chosen:
        return no_backoff(n, H)
    return Backoff(np.array(chosen, dtype=np.int64), np.array(plans), np.array(controls), np.array(distances),
                   waiting & ~backing)


def _backed(pose: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(K, 4) standing poses d (K,) [m] straight back from pose (4,)."""
    x, y, th = pose[:3]
    return np.column_stack([x - d * math.cos(th), y - d * math.sin(th), np.full(len(d), th), np.zeros(len(d))])


def _straight_back(pose: np.ndarray, distance: float) -> np.ndarray:
    """(K, 4) standing poses every BACK_STEP_M along the straight line back from pose (4,) to distance [m]."""
    return _backed(pose, np.append(np.arange(0.0, distance, BACK_STEP_M), distance))


def _distance_freeing(traj: np.ndarray, near: np.ndarray, c: int, blocked: np.ndarray, standing: np.ndarray,
                      box: tuple[float, float, float], params: BackoffParams) -> float | None:
    """Shortest reverse [m] of vehicle c (within its room) after which the plan of one of the partners `blocked`
    (the one it would creep on) clears c and keeps clear of every other standing vehicle near that partner
    (creep.keeps_clear: as it would creep); None if none does."""
    back = np.arange(BACK_STEP_M, params.room_m[c] + 1e-9, BACK_STEP_M)
    poses = _backed(traj[c, 0], back)
    for p in blocked:
        if keeps_clear(traj[p], traj[c, 0], box, params.clearance, params.brake_decel):
            continue                      # c is not in p's way
        others = [q for q in neighbours_of(near, p) if q != c and standing[q]]
        if not all(keeps_clear(traj[p], traj[q, 0], box, params.clearance, params.brake_decel) for q in others):
            continue                      # something else keeps p in: backing off would not free it
        for d, pose in zip(back, poses):
            if plan_clearance(traj[p], pose, *box, params.brake_decel) >= params.clearance:
                return float(d)
    return None
