"""Locked vehicles back off to let another through (planner.options.backoff; off by default: no vehicle reverses).

Why. Creep (creep.py) frees a vehicle whose own plan clears the standing bodies round it. It cannot free two
vehicles each of whose bodies lies across the other's path. On `city-1000` (2,000 trips/h) two opposing left turns
braked hard in the district's centre box at 930 s, one of them 3.4 m off its path and pointing at the other's nose
1.4 m away; forward only, both stood to the end of the hour, and about 500 busy vehicles stood round them by then.
A driver backs up a few metres.

Rule. A vehicle that has stood for `backoff.after_s` backs off straight (steering 0) when
  - it neither creeps nor waits for a creeping vehicle, and no vehicle near it creeps or backs off this cycle;
  - every pair its own tracking plan violates is with a standing vehicle (it is locked);
  - one of those partners p has a plan that moves (its creep plan where it may creep, else its tracking plan),
    blocked by the vehicle's body (box gap below `creep.clearance` to its pose), that clears it, and keeps clear of
    every other standing vehicle near p as a creeping plan must (creep.keeps_clear), once the vehicle stands d
    metres further back, with d no more than what is left of
    `backoff.distance_m` for this lock, and the whole straight way back keeps `creep.clearance` to the standing vehicles
    (see below);
  - its reverse plan (rest to rest within the horizon, at most `backoff.speed` at `backoff.accel`, this cycle's
    share of d) keeps `creep.clearance` to every near vehicle: to the pose of a standing one, to the tracking plan of
    a moving one step by step. Towards a standing vehicle it already stands closer to than that (knots brake to
    rest a few decimetres apart), the way back need only come no closer than it is.
Where the way back runs into the next car of its queue, standing in line behind it (straight, or turned by up to
IN_LINE_RAD round a turn or behind a tilted car: `_in_line`), that car reverses with it, and the one behind that,
up to `backoff.queue` cars (`queue_behind`): each has stood `backoff.after_s` and is not yielding, and each goes
straight back, in the same cycle, as far as the gap ahead of it must close by no more than to `creep.clearance` (a
queue standing 2 m apart takes up the first 1.5 m itself); only the last needs room behind it, and every car's plan
is judged as above. On `city-1000`
(6,000 trips/h, seed 0, from 893 s) a right turn that had swerved round a straight car stood 0.64 m from the nose
of a car waiting to cross, whose queue stood 0.7 and 1.9 m apart behind it: the turn's way out needed that car
2 m further back, and the knot stood for the rest of the hour while half the district's centre queued round it.
Like a creeping vehicle it is a fixed obstacle for everyone else, and the standing vehicles near it hold still for
the cycle. It then stands for `backoff.yield_s`, neither driving on nor creeping, so that p goes first (p may
creep from the next cycle on; cooperative.py).
The distance reversed per lock is bounded by `backoff.distance_m`; the count starts again once the vehicle drives on.

Arrays: traj (N, H+1, 4) [x m, y m, theta rad, v m/s]; pairs (P, 2) int vehicle indices.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from codrive_cli.core.boxes import box_corners, box_gap
from codrive_cli.planning.traffic.creep import (MOVES_M, ROOM_TOLERANCE_M, keeps_clear, neighbours_of,
                                                plan_clearance)
from codrive_cli.core.bicycle import step_state

BACK_STEP_M = 0.25  # [m] resolution of the distance searched for
IN_LINE_M = 1.75   # [m] the rear axle of the car ahead off a trailing car's axis, at most: half a lane
IN_LINE_RAD = math.radians(45.0)  # and its heading off that one's: a queue round a turn, or behind a tilted car


class BackoffParams(NamedTuple):
    """What a back-off may do: distances [m], speeds [m/s], accelerations [m/s^2], times [s]."""

    room_m: np.ndarray  # (N,) distance each vehicle may still reverse in its present lock
    speed: float        # top reversing speed
    accel: float        # acceleration and braking while reversing
    clearance: float    # box gap kept to every other vehicle
    brake_decel: float  # for the braking extension of the partners' plans (creep.plan_clearance)
    dt: float           # plan step
    wheelbase: float
    queue: int = 1      # most vehicles that reverse together: the one backing off and those queued behind it
    trails: np.ndarray | None = None  # (N,) bool: may reverse behind one backing off (stood long enough, not yielding)


class ReversePlan(NamedTuple):
    states: np.ndarray    # (H+1, 4) [x m, y m, theta rad, v m/s]
    controls: np.ndarray  # (H, 2) [delta rad, a m/s^2]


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
    Returns a ReversePlan (delta = 0)."""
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
    return ReversePlan(states, controls)


@njit(cache=True)
def sweep_clearance(plan, other, length, width, offset):
    """Smallest box gap [m] between two plans (H+1, 4) at the same steps (0 when the boxes overlap)."""
    mine = np.empty((4, 2))
    theirs = np.empty((4, 2))
    best = np.inf
    for k in range(plan.shape[0]):
        box_corners(plan[k, 0], plan[k, 1], plan[k, 2], length, width, offset, mine)
        box_corners(other[k, 0], other[k, 1], other[k, 2], length, width, offset, theirs)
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

    near / violated: as for creep.creeping_vehicles; eligible: (N,) bool, stood for backoff.after_s and not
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
        # 0.4 m from is what frees them (a three-car knot in a box stood for the rest of an hour when it was not);
        # where the next car of its queue is in the way, it reverses too (module docstring)
        queue = queue_behind(traj, near, c, d, standing, box, params)
        if queue is None or any(waiting[q] or backing[q] or busy[q] for q, _ in queue[1:]):
            continue
        members = np.array([q for q, _ in queue])
        around = np.unique(np.concatenate([neighbours_of(near, q) for q in members]))
        around = around[~np.isin(around, members)]
        if busy[around].any() or backing[around].any():
            continue
        shares = [min(dq, reach) for _, dq in queue]     # nearer the back of the queue, no more than the car ahead
        if any(params.room_m[q] < share for q, share in zip(members[1:], shares[1:])):
            continue
        reverse = [reverse_plan(traj[q, 0], share, params.speed, params.accel, params.dt, H, params.wheelbase)
                   for q, share in zip(members, shares)]
        if not _reverse_keeps_clear(traj, near, members, [plan for plan, _ in reverse], standing, box, params):
            continue
        backing[members] = True
        waiting[around[standing[around]]] = True
        for q, (plan, u) in zip(members, reverse):
            chosen.append(q)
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


def queue_behind(traj: np.ndarray, near: np.ndarray, c: int, distance: float, standing: np.ndarray,
                 box: tuple[float, float, float], params: BackoffParams) -> list[tuple[int, float]] | None:
    """Vehicle c and the cars queued behind it that must reverse with it, each with the distance [m] it must go
    straight back, for c to go `distance` back: every way back keeps clear (keeps_clear) of each standing vehicle
    but the next car of the queue, and that car goes back as far as the gap ahead of it must shrink by no more than
    to `clearance` (or than it is, where it is closer). Each next car stands in line behind the last (heading within
    IN_LINE_RAD, the last one's rear axle ahead of it and within IN_LINE_M of its axis) and may trail
    (params.trails). None where a way back is blocked otherwise, or needs more than params.queue cars."""
    queue = [(c, distance)]
    while True:
        tail, d = queue[-1]
        whole = _straight_back(traj[tail, 0], d)
        members = [q for q, _ in queue]
        blocking = [q for q in neighbours_of(near, tail) if standing[q] and q not in members
                    and not keeps_clear(whole, traj[q, 0], box, params.clearance, 0.0)]
        if not blocking:
            return queue
        q = blocking[0]
        if (len(blocking) > 1 or len(queue) >= params.queue or params.trails is None or not params.trails[q]
                or not _in_line(traj[tail, 0], traj[q, 0])):
            return None
        room = min(params.clearance, plan_clearance(traj[tail, :1], traj[q, 0], *box, 0.0)) - ROOM_TOLERANCE_M
        back = np.arange(BACK_STEP_M, d + BACK_STEP_M + 1e-9, BACK_STEP_M)
        fits = [dq for dq, pose in zip(back, _backed(traj[q, 0], back))
                if plan_clearance(whole, pose, *box, 0.0) >= room]
        if not fits:
            return None
        queue.append((q, float(fits[0])))


def _in_line(front: np.ndarray, back: np.ndarray) -> bool:
    """Whether a vehicle at pose `back` (4,) stands in line behind one at `front` (4,): `front` lies ahead along
    back's heading, near its axis, and turned by IN_LINE_RAD at most, so that reversing straight opens the gap
    between them. Judged in the trailing car's frame: the car ahead may stand further round a turn or tilted in its
    lane (an evasive plan, a knot). With the leader's axis and 10 degrees, `city-1000` (seed 2) locked for the rest
    of the hour twice: at 900 s a right turn stopped across an opposing lane could not back off from the car
    waiting there because the car behind it in the turn stood 27 degrees round; at 2,524 s (with 35 degrees) a car
    tilted 17 degrees could not, its follower 0.4 m off its own axis but 2.5 m off the tilted one's. Whether the gap
    the trailing car opens makes the room, fits and the reverse plans' clearances decide (queue_behind,
    _reverse_keeps_clear)."""
    c, s = math.cos(back[2]), math.sin(back[2])
    dx, dy = front[0] - back[0], front[1] - back[1]
    turn = (back[2] - front[2] + math.pi) % (2.0 * math.pi) - math.pi
    return dx * c + dy * s > 0.0 and abs(dy * c - dx * s) <= IN_LINE_M and abs(turn) <= IN_LINE_RAD


def _reverse_keeps_clear(traj: np.ndarray, near: np.ndarray, members: np.ndarray, reverse: list[np.ndarray],
                         standing: np.ndarray, box: tuple[float, float, float], params: BackoffParams) -> bool:
    """Whether the reverse plans (H+1, 4) of `members` (a vehicle and the queue behind it) keep `clearance` to every
    standing vehicle near them (or no closer than now, keeps_clear), to the tracking plans of moving ones step by
    step, and to each other (or no closer than they stand now)."""
    for q, plan in zip(members, reverse):
        around = neighbours_of(near, q)
        around = around[~np.isin(around, members)]
        if not all(keeps_clear(plan, traj[r, 0], box, params.clearance, 0.0) for r in around[standing[around]]):
            return False
        if not all(sweep_clearance(plan, traj[r], *box) >= params.clearance for r in around[~standing[around]]):
            return False
    for a, b in zip(reverse, reverse[1:]):
        if sweep_clearance(a, b, *box) < min(params.clearance, sweep_clearance(a[:1], b[:1], *box)) - ROOM_TOLERANCE_M:
            return False
    return True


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
