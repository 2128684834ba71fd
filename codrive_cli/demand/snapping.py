"""Points onto stopping places: nearest driving lane within a radius, routability by strongly connected parts.

Routability is decided without a search per trip: the road graph's strongly connected components are computed
once, and a trip is routable exactly when its two places lie in one component.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from codrive_cli.demand.schedule import Skips


@dataclass(frozen=True)
class SnapIndex:
    """KD-trees over every lane node and over the places' nodes, and each place's component label.

    lanes: over network.node_xy (P, 2) [m]; tree: over network.node_xy[places.nodes] (n, 2) [m];
    component: (n,) int, strongly connected part per place.
    """

    places: object
    lanes: cKDTree
    tree: cKDTree
    component: np.ndarray

    @classmethod
    def build(cls, places, network) -> "SnapIndex":
        _, labels = connected_components(network.graph, directed=True, connection="strong")
        nodes = np.asarray(places.nodes, np.int64)
        return cls(places, cKDTree(network.node_xy), cKDTree(network.node_xy[nodes]), labels[nodes])

    def snap(self, xy: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Nearest place to each point: xy (n, 2) [m] -> (place (n,) int, -1 where none; off_map (n,) bool).

        A point is off the map when no driving-lane node lies within radius_m; it has no place (-1) when it is
        on the map but no stopping place lies within radius_m of it (e.g. a lane cut off from the network).
        Non-finite points are off the map.
        """
        xy = np.asarray(xy, float).reshape(-1, 2)
        place = np.full(len(xy), -1, np.int64)
        finite = np.isfinite(xy).all(axis=1)
        off_map = ~finite
        if finite.any() and len(self.places.nodes):
            rows, pts = np.flatnonzero(finite), xy[finite]
            lane_gap, _ = self.lanes.query(pts, distance_upper_bound=radius_m)   # bounded: far points are cheap
            off_map[rows] = ~np.isfinite(lane_gap)
            near = rows[~off_map[rows]]
            gap, idx = self.tree.query(xy[near], distance_upper_bound=radius_m)
            ok = np.isfinite(gap)
            place[near[ok]] = idx[ok]
        elif finite.any():
            off_map[:] = True
        place[off_map] = -1
        return place, off_map

    def snap_trips(self, origin_xy: np.ndarray, dest_xy: np.ndarray, radius_m: float,
                   skips: Skips) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Snaps both ends; drops (and counts) off_map, no_stop_nearby, unroutable and same_stop trips.

        Returns (kept (n,) bool, origin place (n,), destination place (n,)); places are -1 where not kept.
        """
        o, o_off = self.snap(origin_xy, radius_m)
        d, d_off = self.snap(dest_xy, radius_m)
        keep = skips.drop("off_map", o_off | d_off)
        keep &= skips.drop("no_stop_nearby", keep & ((o < 0) | (d < 0)))
        comp_o = np.where(o >= 0, self.component[np.maximum(o, 0)], -1)
        comp_d = np.where(d >= 0, self.component[np.maximum(d, 0)], -2)
        keep &= skips.drop("unroutable", keep & (comp_o != comp_d))
        keep &= skips.drop("same_stop", keep & (o == d))
        return keep, np.where(keep, o, -1), np.where(keep, d, -1)
