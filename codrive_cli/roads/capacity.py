"""How many vehicles a map holds at rest: stopping places kept at least a minimum spacing apart.

    capacity = stopping_capacity(net.kerb_points(net.kerb_nodes(), clearance_m), min_spacing_m=2 * vehicle_length)

Greedy in the given order over a hash grid of min_spacing cells (linear time): the count is a maximal, not a
maximum, packing, so a random order (as sim/fleet.spawn_fleet uses) gives about the same figure.
"""

from __future__ import annotations

import math

import numpy as np


class FleetDoesNotFit(ValueError):
    """fleet.size exceeds the map's capacity (a scenario error: exit 2 before any work)."""

    def __init__(self, size: int, capacity: int, map_name: str, min_spacing_m: float):
        super().__init__(f"fleet.size={size} does not fit map {map_name!r}: it holds {capacity} vehicles "
                         f"{min_spacing_m:.1f} m apart at its stopping places")
        self.size, self.capacity = size, capacity


def stopping_capacity(xy: np.ndarray, min_spacing_m: float, limit: int | None = None) -> int:
    """How many places of xy (n, 2) [m], taken in order, keep >= min_spacing_m from all kept before (<= limit)."""
    cell = max(float(min_spacing_m), 1e-6)
    grid: dict[tuple[int, int], list[tuple[float, float]]] = {}
    kept = 0
    for x, y in np.asarray(xy, dtype=np.float64).reshape(-1, 2).tolist():
        cx, cy = math.floor(x / cell), math.floor(y / cell)
        if all(math.hypot(x - px, y - py) >= min_spacing_m
               for dx in (-1, 0, 1) for dy in (-1, 0, 1) for px, py in grid.get((cx + dx, cy + dy), ())):
            grid.setdefault((cx, cy), []).append((x, y))
            kept += 1
            if limit is not None and kept >= limit:
                break
    return kept


def check_fleet_fits(size: int, xy: np.ndarray, min_spacing_m: float, map_name: str) -> int:
    """The capacity (counted up to size); raises FleetDoesNotFit naming fleet.size and the capacity when it is less."""
    capacity = stopping_capacity(xy, min_spacing_m, limit=size)
    if capacity < size:
        raise FleetDoesNotFit(size, stopping_capacity(xy, min_spacing_m), map_name, min_spacing_m)
    return capacity
