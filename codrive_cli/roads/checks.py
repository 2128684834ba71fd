"""Node-placement invariants of a lane graph (tested on every map, printed by benchmarks/bench_roads.py).

1. Spacing: no two nodes of one lane are closer than half the interpolation step (a lane shorter than the step
   has one node).
2. No duplicates: two nodes closer than COINCIDENT_M lie where lanes genuinely join, which is one of
   - a split: both are the first nodes of lanes that leave the end of one common predecessor lane (each lane's
     end is its successors' first node, so one lane splitting into k lanes gives k nodes at its end point);
   - an overlap: two lanes that run the same way there (headings within OVERLAP_HEADING_RAD), at least one of them
     a junction lane: connectors sharing their first metres before they diverge (CARLA towns, netconvert
     junctions), or a netconvert connector that starts on top of a road lane.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from codrive_cli.roads.network import RoadNetwork

COINCIDENT_M = 0.01
OVERLAP_HEADING_RAD = math.radians(10.0)


class NodeChecks(NamedTuple):
    """close_same_lane: (K, 2) node pairs of one lane closer than step / 2; duplicates: (D, 2) coincident pairs that
    are neither a split nor an overlap; splits, overlaps: how many coincident pairs are of each allowed kind."""

    close_same_lane: np.ndarray
    duplicates: np.ndarray
    splits: int
    overlaps: int


def lane_first_nodes(net: RoadNetwork) -> np.ndarray:
    """(P,) bool: the node is the first of its lane (nodes of a lane are consecutive, in driving order)."""
    first = np.ones(len(net.node_lane), dtype=bool)
    first[1:] = net.node_lane[1:] != net.node_lane[:-1]
    return first


def check_nodes(net: RoadNetwork) -> NodeChecks:
    """The invariants above on `net`."""
    tree = cKDTree(net.node_xy)
    near = tree.query_pairs(0.5 * net.interp_step_m * (1 - 1e-9), output_type="ndarray").reshape(-1, 2)
    close_same_lane = near[net.node_lane[near[:, 0]] == net.node_lane[near[:, 1]]]

    pairs = tree.query_pairs(COINCIDENT_M, output_type="ndarray").reshape(-1, 2)
    first = lane_first_nodes(net)
    coo = net.graph.tocoo()
    link = first[coo.col] & (net.node_lane[coo.row] != net.node_lane[coo.col])
    predecessors: dict[int, set[int]] = {}
    for src, dst in zip(coo.row[link], coo.col[link]):
        predecessors.setdefault(int(dst), set()).add(int(net.node_lane[src]))
    a, b = pairs[:, 0], pairs[:, 1]
    split = np.array([
        bool(first[i] and first[j] and predecessors.get(int(i), set()) & predecessors.get(int(j), set()))
        for i, j in pairs
    ], dtype=bool)
    turn = np.abs((net.node_heading[a] - net.node_heading[b] + math.pi) % (2 * math.pi) - math.pi)
    overlap = ~split & (net.node_in_junction[a] | net.node_in_junction[b]) & (turn < OVERLAP_HEADING_RAD)
    return NodeChecks(close_same_lane, pairs[~split & ~overlap], int(split.sum()), int(overlap.sum()))
