"""The recording's static parts: the road map as rerun archetypes (converted once per network), its bounds, the
vehicle's box and heading arrow, and request-state labels."""

from __future__ import annotations

import weakref

import numpy as np
import pyarrow as pa
import rerun as rr

from codrive_cli.recording import geometry as geo
from codrive_cli.recording.blueprint import MAP_ROOT

_MAP_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def map_archetypes(network) -> list[tuple[str, object]]:
    """The static map as (entity path, archetype); converted once per network object (networks are memoised)."""
    try:
        return _MAP_CACHE[network]
    except (KeyError, TypeError):
        pass
    lanes = geo.lane_geometry(network.lanes)
    mesh = geo.road_mesh(lanes)
    outside = ~lanes.in_junction   # junction connectors overlap each other: their edges would be noise
    edges = [geo.lift(e, 0.02) for side in (lanes.left, lanes.right)
             for e, keep in zip(geo.split_lanes(side, lanes.offsets), outside) if keep]
    centers = [geo.lift(c, 0.03) for c in geo.split_lanes(lanes.centers, lanes.offsets)]
    center_colors = geo.pack_colors(np.where(lanes.in_junction[:, None], [[120, 120, 200, 255]],
                                             [[200, 200, 200, 255]]))
    archetypes = [
        (f"{MAP_ROOT}/map/surface", rr.Mesh3D(vertex_positions=mesh.vertices, triangle_indices=mesh.triangles,
                                             albedo_factor=(90, 90, 90, 255))),
        (f"{MAP_ROOT}/map/edges", rr.LineStrips3D(edges, radii=0.08, colors=[(255, 255, 255)])),
        (f"{MAP_ROOT}/map/centerlines", rr.LineStrips3D(centers, radii=0.03, colors=center_colors)),
    ]
    try:
        _MAP_CACHE[network] = archetypes
    except TypeError:   # an object that takes no weak reference is simply not cached
        pass
    return archetypes


def map_bounds(network) -> tuple[float, float, float, float]:
    if getattr(network, "bounds", None) is not None:
        return tuple(float(b) for b in network.bounds)
    points = np.concatenate([lane.centerline for lane in network.lanes])
    (xmin, ymin), (xmax, ymax) = points.min(axis=0), points.max(axis=0)
    return float(xmin), float(ymin), float(xmax), float(ymax)


def state_labels(render, *keys: np.ndarray) -> pa.Array:
    """M strings render(*key) for the M rows of the int key columns, each distinct key rendered once."""
    rendered: dict[tuple, str] = {}
    return pa.array([rendered[key] if key in rendered else rendered.setdefault(key, render(*key))
                     for key in zip(*(k.tolist() for k in keys))], type=pa.string())


def vehicle_shape(half_size: tuple[float, float, float]) -> list[rr.ComponentColumn]:
    """Box and heading arrow in the vehicle frame, one static row (shared by every vehicle)."""
    length, _, height = (2 * h for h in half_size)
    box = rr.Boxes3D.columns(centers=[(0.0, 0.0, 0.5 * height)], half_sizes=[half_size], fill_mode=["solid"])
    arrow = rr.Arrows3D.columns(origins=[(0.0, 0.0, height + 0.1)], vectors=[(0.8 * length, 0.0, 0.0)],
                                radii=[0.15], colors=[0xFFFFFFFF])
    return [*box, *arrow]
