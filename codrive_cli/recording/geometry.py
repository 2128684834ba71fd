"""Pure array helpers that turn simulation state into what the recording draws.

Everything is in the map's planar frame [m] lifted to z-up 3-D (the map view is a top-down 3-D view, the one
rerun view that draws rotated, filled boxes).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from codrive_cli.dispatch.base import FREE, SCRIPTED, TO_DROPOFF, TO_PICKUP
from codrive_cli.recording.base import ARRIVED, ASSIGNED, ONBOARD, UNREACHABLE, WAITING

# RGBA, following the paper's BEV legend: free green, occupied yellow/orange, scripted sky blue.
VEHICLE_COLORS = {
    FREE: (40, 200, 60, 255),
    TO_PICKUP: (245, 200, 20, 255),
    TO_DROPOFF: (255, 130, 0, 255),
    SCRIPTED: (90, 180, 255, 255),
}
UNKNOWN_COLOR = (160, 160, 160, 255)
REQUEST_COLORS = {
    WAITING: (230, 30, 30, 255),
    ASSIGNED: (255, 150, 150, 255),
    ONBOARD: (60, 110, 255, 255),
    ARRIVED: (150, 150, 150, 255),
    UNREACHABLE: (120, 0, 160, 255),
}
ROUTE_COLORS = {"pickup": (245, 200, 20, 200), "dropoff": (255, 130, 0, 200), "scripted": (90, 180, 255, 200)}


def color_table(colors: dict[int, tuple], size: int = 8) -> np.ndarray:
    """(size, 4) uint8 lookup table: code -> RGBA, grey for codes not in `colors`."""
    table = np.tile(np.array(UNKNOWN_COLOR, dtype=np.uint8), (size, 1))
    for code, rgba in colors.items():
        table[code] = rgba
    return table


VEHICLE_COLOR_TABLE = color_table(VEHICLE_COLORS)
REQUEST_COLOR_TABLE = color_table(REQUEST_COLORS)


def lookup_colors(table: np.ndarray, codes: np.ndarray) -> np.ndarray:
    """codes: (...) int -> (..., 4) uint8 RGBA; codes outside the table are grey."""
    codes = np.asarray(codes, dtype=np.int64)
    safe = np.where((codes >= 0) & (codes < len(table)), codes, len(table) - 1)
    return table[safe]


def yaw_quaternions(theta: np.ndarray) -> np.ndarray:
    """theta: (...) [rad] about +z -> (..., 4) quaternions [x, y, z, w] (rerun's order)."""
    half = 0.5 * np.asarray(theta, dtype=np.float64)
    quat = np.zeros(half.shape + (4,), dtype=np.float32)
    quat[..., 2] = np.sin(half)
    quat[..., 3] = np.cos(half)
    return quat


def lift(xy: np.ndarray, z: float = 0.0) -> np.ndarray:
    """xy: (..., 2) [m] -> (..., 3) float32 [m] at height z."""
    xy = np.asarray(xy, dtype=np.float32)
    out = np.empty(xy.shape[:-1] + (3,), dtype=np.float32)
    out[..., :2] = xy
    out[..., 2] = z
    return out


class LaneEdges(NamedTuple):
    left: np.ndarray   # (K, 2) [m], left boundary in driving direction
    right: np.ndarray  # (K, 2) [m]


def lane_edges(centerline: np.ndarray, width: float) -> LaneEdges:
    """Offset a centreline (K, 2) [m] by half the lane width [m] to both sides along its normals."""
    c = np.asarray(centerline, dtype=np.float64)
    tangent = np.gradient(c, axis=0) if len(c) > 1 else np.array([[1.0, 0.0]])
    norm = np.linalg.norm(tangent, axis=1, keepdims=True)
    tangent = tangent / np.where(norm > 0, norm, 1.0)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    return LaneEdges(c + 0.5 * width * normal, c - 0.5 * width * normal)


class RoadMesh(NamedTuple):
    vertices: np.ndarray   # (V, 3) float32 [m], z = 0
    triangles: np.ndarray  # (T, 3) uint32 vertex indices


def road_mesh(lanes) -> RoadMesh:
    """One triangle strip per lane between its two edges, all lanes in one mesh (the grey road surface)."""
    vertices, triangles, offset = [], [], 0
    for lane in lanes:
        if len(lane.centerline) < 2:
            continue
        left, right = lane_edges(lane.centerline, lane.width)
        k = len(left)
        vertices.append(lift(np.concatenate([left, right])))
        i = np.arange(k - 1, dtype=np.uint32) + offset      # left k, right k + K
        j = i + k
        triangles.append(np.concatenate([np.stack([i, j, i + 1], 1), np.stack([j, j + 1, i + 1], 1)]))
        offset += 2 * k
    if not vertices:
        return RoadMesh(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32))
    return RoadMesh(np.concatenate(vertices), np.concatenate(triangles))


def heading_vectors(states: np.ndarray, length: float) -> np.ndarray:
    """states: (..., 4) [x, y, theta, v] -> (..., 3) float32 arrows of `length` [m] along each heading."""
    theta = states[..., 2]
    out = np.zeros(theta.shape + (3,), dtype=np.float32)
    out[..., 0] = length * np.cos(theta)
    out[..., 1] = length * np.sin(theta)
    return out
