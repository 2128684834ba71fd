"""A generated grid town: signal-free junctions, two-way roads, right-hand traffic.

Junction (row i, col j) sits at (x, y) = (j * spacing, i * spacing) in a right-handed frame [m].
The middle row and the middle column are arterials with 2 lanes per direction (other rows and columns on
request, see roads/city_district.py), all other roads have 1 lane per direction, lanes 3.5 m wide.
Each junction is a square box of half-size 12 m; inside it, cubic Bezier connectors link every incoming lane
end to the outgoing lanes: straight (lane k to lane k), right turn (outermost to outermost) and left turn
(innermost to innermost), no U-turns; where a lane would have no way on (a corner offering one turn only) it
gets that turn from its own lane. Lane changes are allowed between same-direction lanes outside junctions.

A 2 x 2 grid has only corner junctions with two arms, so without U-turns its clockwise and
anticlockwise loops are separate; with at least 3 junctions along one side the graph is strongly
connected.
"""

from __future__ import annotations

import numpy as np

from codrive_cli.roads.builder import LANE_CHANGE_AHEAD_M, LaneChangeRequests, LaneDraft, assemble, resample_polyline
from codrive_cli.roads.network import RoadNetwork

LANE_WIDTH_M = 3.5
JUNCTION_HALF_SIZE_M = 12.0
BEZIER_CIRCLE_K = 0.5523  # control-arm length / radius for a quarter circle
_BEZIER_SAMPLES = 64
_DIRECTIONS = ((1, 0), (0, 1), (-1, 0), (0, -1))  # E, N, W, S as (d_col, d_row)


def _right_normal(d: np.ndarray) -> np.ndarray:
    return np.array([d[1], -d[0]])


def _bezier(p0: np.ndarray, d0: np.ndarray, p3: np.ndarray, d3: np.ndarray) -> np.ndarray:
    """(64, 2) samples of a cubic Bezier leaving p0 along d0 and entering p3 along d3 (unit vectors)."""
    cross = d0[0] * d3[1] - d0[1] * d3[0]
    if abs(cross) < 1e-9:  # straight through
        arm0 = arm3 = np.linalg.norm(p3 - p0) / 3.0
    else:  # arms proportional to the distances to the corner where the two tangents meet
        a, b = np.linalg.solve(np.column_stack((d0, d3)), p3 - p0)
        arm0, arm3 = BEZIER_CIRCLE_K * a, BEZIER_CIRCLE_K * b
    p1, p2 = p0 + arm0 * d0, p3 - arm3 * d3
    t = np.linspace(0.0, 1.0, _BEZIER_SAMPLES)[:, None]
    return (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t**2 * p2 + t**3 * p3


def build_grid_town(
    rows: int = 4,
    cols: int = 4,
    spacing_m: float = 150.0,
    step: float = 1.0,
    name: str | None = None,
    arterial_rows: tuple[int, ...] | None = None,
    arterial_cols: tuple[int, ...] | None = None,
    arterial_lanes: int = 2,
) -> RoadNetwork:
    """Lane graph of a rows x cols grid town (rows, cols >= 2) with nodes at most `step` [m] apart.

    arterial_rows / arterial_cols: junction rows / columns whose roads have arterial_lanes lanes per direction
    (default: the middle row and the middle column); every other road has one lane per direction.
    """
    if rows < 2 or cols < 2:
        raise ValueError(f"a grid town needs at least 2 x 2 junctions, got {rows} x {cols}")
    arterial_rows = set((rows // 2,) if arterial_rows is None else arterial_rows)
    arterial_cols = set((cols // 2,) if arterial_cols is None else arterial_cols)
    half = JUNCTION_HALF_SIZE_M

    def centre(i: int, j: int) -> np.ndarray:
        return np.array([j * spacing_m, i * spacing_m], dtype=np.float64)

    def lanes_per_direction(a: tuple[int, int], b: tuple[int, int]) -> int:
        horizontal = a[0] == b[0]
        arterial = (horizontal and a[0] in arterial_rows) or (not horizontal and a[1] in arterial_cols)
        return arterial_lanes if arterial else 1

    drafts: list[LaneDraft] = []
    changes = LaneChangeRequests()
    # Directed road lanes: road_lane[(from_junction, to_junction)] = [lane index for k = 0 (innermost), 1, ...].
    road_lane: dict[tuple, list[int]] = {}
    road_id = 0
    for i in range(rows):
        for j in range(cols):
            for dj, di in ((1, 0), (0, 1)):  # each undirected road once: east and north neighbours
                a, b = (i, j), (i + di, j + dj)
                if b[0] >= rows or b[1] >= cols:
                    continue
                road_id += 1
                for sign, (u, v) in ((-1, (a, b)), (1, (b, a))):  # OpenDRIVE-like lane ids
                    d = (centre(*v) - centre(*u)) / spacing_m
                    lanes = []
                    for k in range(lanes_per_direction(u, v)):
                        offset = (k + 0.5) * LANE_WIDTH_M * _right_normal(d)
                        p0 = centre(*u) + half * d + offset
                        p1 = centre(*v) - half * d + offset
                        xy, heading, end = resample_polyline(np.vstack((p0, p1)), step)
                        lanes.append(len(drafts))
                        drafts.append(LaneDraft(xy, heading, end, LANE_WIDTH_M, False, (road_id, 0, sign * (k + 1))))
                    road_lane[(u, v)] = lanes
                    for k, lane in enumerate(lanes):  # lane changes to the same-direction neighbours
                        for other in (k - 1, k + 1):
                            if 0 <= other < len(lanes):
                                target = drafts[lanes[other]]
                                node_xy = drafts[lane].node_xy
                                n = np.flatnonzero((target.end_xy - node_xy) @ d > LANE_CHANGE_AHEAD_M)
                                goal = node_xy[n] + (other - k) * LANE_WIDTH_M * _right_normal(d)
                                changes.extend(lane, n, lanes[other], goal + LANE_CHANGE_AHEAD_M * d)

    # Junction connectors, each a one-lane road inside the junction.
    for i in range(rows):
        for j in range(cols):
            here = (i, j)
            arms = [(i + di, j + dj) for dj, di in _DIRECTIONS if 0 <= i + di < rows and 0 <= j + dj < cols]
            for src in arms:
                incoming = road_lane[(src, here)]
                d_in = (centre(*here) - centre(*src)) / spacing_m
                connectors = []  # (k_in, k_out, d_out, outgoing lanes)
                turns = []
                for dst in arms:
                    if dst == src:
                        continue  # no U-turns
                    outgoing = road_lane[(here, dst)]
                    d_out = (centre(*dst) - centre(*here)) / spacing_m
                    turn = d_in[0] * d_out[1] - d_in[1] * d_out[0]  # > 0 left, < 0 right, 0 straight
                    if turn > 0.5:
                        pairs = [(0, 0)]
                    elif turn < -0.5:
                        pairs = [(len(incoming) - 1, len(outgoing) - 1)]
                    else:
                        pairs = [(k, min(k, len(outgoing) - 1)) for k in range(len(incoming))]
                    if turn:
                        turns.append((d_out, outgoing))
                    connectors += [(k_in, k_out, d_out, outgoing) for k_in, k_out in pairs]
                # A lane with no way on (a corner with one turn only) turns from its own lane too.
                covered = {c[0] for c in connectors}
                for k in range(len(incoming)):
                    if k not in covered:
                        connectors += [(k, min(k, len(out) - 1), d_out, out) for d_out, out in turns]
                for k_in, k_out, d_out, outgoing in connectors:
                    lane_in, lane_out = incoming[k_in], outgoing[k_out]
                    curve = _bezier(drafts[lane_in].end_xy, d_in, drafts[lane_out].node_xy[0], d_out)
                    xy, heading, end = resample_polyline(curve, step)
                    road_id += 1
                    connector = len(drafts)
                    drafts.append(LaneDraft(xy, heading, end, LANE_WIDTH_M, True, (road_id, 0, -1), [lane_out]))
                    drafts[lane_in].successors.append(connector)

    label = name or f"builtin:grid-{rows}x{cols}"
    return assemble(label, drafts, changes, step)
