"""Shortest forward paths of bounded curvature between two poses (Dubins 1957): where a map's connection turns
tighter than a car can (a dead end's U-turn), the builder lays this path instead.

    path = dubins_path(start_xy, start_heading, end_xy, end_heading, radius=4.0)
    xy, heading = sample_path(path, step=1.0)

A Dubins path is three pieces, each a left arc (L), a right arc (R) or a straight (S), of radius `radius`; the
shortest is one of LSL, RSR, LSR, RSL, RLR, LRL (formulas of Shkel & Lumelsky 2001, in units of the radius).
Every candidate is integrated and kept only if it lands on the end pose, so a word that does not apply is never
returned.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

WORDS = ("LSL", "RSR", "LSR", "RSL", "RLR", "LRL")
LAND_TOL = 1e-6  # [m, rad] a candidate must land this close to the end pose
ROUND_OFF = 1e-9  # a squared length this far below 0 is 0 (a piece of length 0, e.g. a quarter circle's S)


class DubinsPath(NamedTuple):
    """start: (x m, y m, heading rad); word: e.g. "RLR"; lengths: (3,) [m] of the three pieces; radius [m]."""

    start: tuple[float, float, float]
    word: str
    lengths: tuple[float, float, float]
    radius: float

    @property
    def length(self) -> float:
        return float(sum(self.lengths))


def _mod2pi(a: float) -> float:
    return a % (2.0 * math.pi)


def _word_params(word: str, d: float, a: float, b: float) -> tuple[float, float, float] | None:
    """(t, p, q) in units of the radius for one word, or None where it has no solution."""
    sa, sb, ca, cb, cab = math.sin(a), math.sin(b), math.cos(a), math.cos(b), math.cos(a - b)
    if word == "LSL":
        p2 = 2 + d * d - 2 * cab + 2 * d * (sa - sb)
        if p2 < -ROUND_OFF:
            return None
        tmp = math.atan2(cb - ca, d + sa - sb)
        return _mod2pi(tmp - a), math.sqrt(max(p2, 0.0)), _mod2pi(b - tmp)
    if word == "RSR":
        p2 = 2 + d * d - 2 * cab + 2 * d * (sb - sa)
        if p2 < -ROUND_OFF:
            return None
        tmp = math.atan2(ca - cb, d - sa + sb)
        return _mod2pi(a - tmp), math.sqrt(max(p2, 0.0)), _mod2pi(tmp - b)
    if word == "LSR":
        p2 = -2 + d * d + 2 * cab + 2 * d * (sa + sb)
        if p2 < -ROUND_OFF:
            return None
        p = math.sqrt(max(p2, 0.0))
        tmp = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        return _mod2pi(tmp - a), p, _mod2pi(tmp - b)
    if word == "RSL":
        p2 = d * d - 2 + 2 * cab - 2 * d * (sa + sb)
        if p2 < -ROUND_OFF:
            return None
        p = math.sqrt(max(p2, 0.0))
        tmp = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        return _mod2pi(a - tmp), p, _mod2pi(b - tmp)
    if word == "RLR":
        c = (6 - d * d + 2 * cab + 2 * d * (sa - sb)) / 8
        if abs(c) > 1:
            return None
        p = _mod2pi(2 * math.pi - math.acos(c))
        t = _mod2pi(a - math.atan2(ca - cb, d - sa + sb) + p / 2)
        return t, p, _mod2pi(a - b - t + p)
    c = (6 - d * d + 2 * cab + 2 * d * (sb - sa)) / 8   # LRL
    if abs(c) > 1:
        return None
    p = _mod2pi(2 * math.pi - math.acos(c))
    t = _mod2pi(-a - math.atan2(ca - cb, d + sa - sb) + p / 2)
    return t, p, _mod2pi(b - a - t + p)


def _advance(pose: tuple[float, float, float], kind: str, s: float, radius: float) -> tuple[float, float, float]:
    """The pose s [m] further along one piece (L, R or S) of the given radius."""
    x, y, h = pose
    if kind == "S":
        return x + s * math.cos(h), y + s * math.sin(h), h
    turn = s / radius if kind == "L" else -s / radius
    sign = 1.0 if kind == "L" else -1.0
    return (x + sign * radius * (math.sin(h + turn) - math.sin(h)),
            y - sign * radius * (math.cos(h + turn) - math.cos(h)), h + turn)


def path_end(path: DubinsPath) -> tuple[float, float, float]:
    pose = path.start
    for kind, s in zip(path.word, path.lengths):
        pose = _advance(pose, kind, s, path.radius)
    return pose


def dubins_path(start_xy, start_heading: float, end_xy, end_heading: float, radius: float) -> DubinsPath:
    """The shortest forward path from (start_xy [m], start_heading [rad]) to (end_xy, end_heading) whose
    curvature never exceeds 1 / radius [1/m]."""
    dx, dy = float(end_xy[0] - start_xy[0]), float(end_xy[1] - start_xy[1])
    d = math.hypot(dx, dy) / radius
    phi = math.atan2(dy, dx) if d > 0 else 0.0
    a, b = _mod2pi(start_heading - phi), _mod2pi(end_heading - phi)
    start = (float(start_xy[0]), float(start_xy[1]), float(start_heading))
    best = None
    for word in WORDS:
        params = _word_params(word, d, a, b)
        if params is None:
            continue
        path = DubinsPath(start, word, tuple(radius * v for v in params), radius)
        x, y, h = path_end(path)
        off = max(abs(x - end_xy[0]), abs(y - end_xy[1]),
                  abs((h - end_heading + math.pi) % (2 * math.pi) - math.pi))
        if off < LAND_TOL * max(1.0, radius) and (best is None or path.length < best.length):
            best = path
    if best is None:   # every pose pair has a Dubins path: this would be a bug, not bad input
        raise ArithmeticError(f"no Dubins path from {start} to ({dx}, {dy}) away at {end_heading}")
    return best


def sample_path(path: DubinsPath, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Poses every `step` [m] along the path from its start, its end excluded: xy (K, 2) [m], heading (K,) [rad]."""
    count = max(1, math.ceil(path.length / step - 1e-9))
    xy, heading = np.empty((count, 2)), np.empty(count)
    bounds = np.cumsum((0.0,) + path.lengths)
    for k, s in enumerate(np.arange(count) * (path.length / count)):
        piece = min(int(np.searchsorted(bounds, s, side="right")) - 1, 2)
        pose = path.start
        for kind, length in zip(path.word[:piece], path.lengths[:piece]):
            pose = _advance(pose, kind, length, path.radius)
        pose = _advance(pose, path.word[piece], s - bounds[piece], path.radius)
        xy[k], heading[k] = pose[:2], (pose[2] + math.pi) % (2 * math.pi) - math.pi
    return xy, heading
