"""Lane markings and direction arrows derived from the lane geometry (computed once per network, then cached).

Each side of a lane outside junctions is classified by what lies one lane width across it: a lane driving the
same way (a dashed line, drawn once per pair), one driving the other way (a solid centre line, drawn once
per pair) or nothing (a solid edge line). Direction arrows sit on lane centrelines every ARROW_SPACING_M.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

DASH_M = (3.0, 3.0)        # dashed line: painted, gap [m]
ARROW_SPACING_M = 25.0     # between direction arrows along a lane [m]
ARROW_LENGTH_M = 3.0
NEIGHBOUR_TOL = 0.35       # a neighbour's centreline lies within this share of a lane width of the expected place


@dataclass(frozen=True, eq=False)
class Marking:
    lane: int                # index into network.lanes
    side: float              # +0.5 left edge, -0.5 right edge (share of the lane width, left of driving direction)
    style: str               # "edge" | "centre" | "dashed"
    points: np.ndarray       # (K, 2) [m]: the line; for "dashed" its painted pieces one after the other
    splits: tuple[int, ...] = ()   # dashed: where each piece after the first starts in `points`


@dataclass(frozen=True)
class Arrow:
    lane: int
    tail: tuple[float, float]  # [m]
    tip: tuple[float, float]   # [m]


@dataclass(frozen=True)
class LaneMarkings:
    markings: tuple[Marking, ...]
    arrows: tuple[Arrow, ...]


_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
_BY_ID: dict[int, LaneMarkings] = {}


def _normals(line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    tangent = np.gradient(line, axis=0)
    norm = np.hypot(tangent[:, 0], tangent[:, 1])
    norm[norm == 0] = 1.0
    tangent = tangent / norm[:, None]
    return tangent, np.column_stack((-tangent[:, 1], tangent[:, 0]))


def _arc(line: np.ndarray) -> np.ndarray:
    return np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(line, axis=0).T))))


def compute_markings(lanes) -> LaneMarkings:
    """Markings and arrows of `lanes` (objects with .centerline (K, 2) [m], .width [m], .in_junction)."""
    lines = [np.asarray(lane.centerline, dtype=np.float64) for lane in lanes]
    points, owner, directions = [], [], []
    for i, (lane, line) in enumerate(zip(lanes, lines)):
        if lane.in_junction or len(line) < 2:
            continue
        tangent, _ = _normals(line)
        points.append(line)
        owner.append(np.full(len(line), i))
        directions.append(tangent)
    if not points:
        return LaneMarkings((), ())
    tree = cKDTree(np.vstack(points))
    owner, directions = np.concatenate(owner), np.vstack(directions)
    markings, arrows = [], []
    for i, (lane, line) in enumerate(zip(lanes, lines)):
        if lane.in_junction or len(line) < 2:
            continue
        tangent, normal = _normals(line)
        for side in (0.5, -0.5):
            edge = line + side * lane.width * normal
            across = line + 2 * side * lane.width * normal
            dist, idx = tree.query(across, distance_upper_bound=NEIGHBOUR_TOL * lane.width)
            found = np.isfinite(dist)
            found[found] &= owner[idx[found]] != i
            if found.mean() < 0.5:
                markings.append(Marking(i, side, "edge", edge))
                continue
            other = owner[idx[found]]
            neighbour = int(np.bincount(other).argmax())
            if neighbour < i:  # the pair's boundary is drawn by the lane with the smaller index
                continue
            same = float(np.mean(np.einsum("ij,ij->i", tangent[found], directions[idx[found]]))) > 0
            if same:
                pieces = dashes(edge)
                splits = tuple(int(k) for k in np.cumsum([len(p) for p in pieces])[:-1])
                markings.append(Marking(i, side, "dashed", np.vstack(pieces), splits))
            else:
                markings.append(Marking(i, side, "centre", edge))
        s = _arc(line)
        for at in np.arange(0.5 * ARROW_SPACING_M, s[-1] - ARROW_LENGTH_M, ARROW_SPACING_M):
            tail = np.array([np.interp(at, s, line[:, 0]), np.interp(at, s, line[:, 1])])
            tip = np.array([np.interp(at + ARROW_LENGTH_M, s, line[:, 0]),
                            np.interp(at + ARROW_LENGTH_M, s, line[:, 1])])
            arrows.append(Arrow(i, (float(tail[0]), float(tail[1])), (float(tip[0]), float(tip[1]))))
    return LaneMarkings(tuple(markings), tuple(arrows))


def lane_markings(network) -> LaneMarkings:
    """compute_markings(network.lanes), cached for the network object's lifetime."""
    try:
        found = _CACHE.get(network)
    except TypeError:  # not weak-referenceable: cache by identity of its lanes tuple
        key = id(network.lanes)
        if key not in _BY_ID:
            _BY_ID.clear()
            _BY_ID[key] = compute_markings(network.lanes)
        return _BY_ID[key]
    if found is None:
        found = _CACHE[network] = compute_markings(network.lanes)
    return found


def dashes(line: np.ndarray, on_m: float = DASH_M[0], off_m: float = DASH_M[1]) -> list[np.ndarray]:
    """The painted pieces of a dashed line along `line` (K, 2) [m]."""
    s = _arc(line)
    pieces = []
    for start in np.arange(0.0, s[-1], on_m + off_m):
        end = min(start + on_m, s[-1])
        inner = (s > start) & (s < end)
        at = np.concatenate(([start], s[inner], [end]))
        pieces.append(np.column_stack((np.interp(at, s, line[:, 0]), np.interp(at, s, line[:, 1]))))
    return pieces
