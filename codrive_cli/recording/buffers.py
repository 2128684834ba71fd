"""What the rerun recorder keeps between flushes: raw copies of the numbers each hook receives (a few us a step),
turned into arrow columns in one piece at flush time (rerun_recorder.py)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from codrive_cli.recording import geometry as geo
from codrive_cli.recording.base import StepFrame

GROUP_PALETTE = geo.pack_colors(np.array(
    [(230, 25, 75, 255), (60, 180, 75, 255), (0, 130, 200, 255), (245, 130, 48, 255), (145, 30, 180, 255),
     (70, 240, 240, 255), (240, 50, 230, 255), (210, 245, 60, 255), (250, 190, 212, 255), (0, 128, 128, 255)]))


class RouteRow(NamedTuple):
    t: float
    order: int                 # call order among steps: 2k - 1 between step k - 1 and step k, 2k for step k
    points: np.ndarray | None  # (K, 3) float32 [m]; None: the route is cleared
    color: int                 # packed RGBA


class PlanRow(NamedTuple):
    t: float
    vehicle_ids: np.ndarray    # (N,) int64
    xy: np.ndarray             # (N, H+1, 2) float32 [m] predicted positions
    groups: tuple[tuple[int, ...], ...]
    stats: dict


class SubgraphLayout(NamedTuple):
    """How one planning cycle's subgraphs are drawn."""

    colors: np.ndarray         # (N,) packed colour of each vehicle's trajectory: its subgraph's
    link_rows: list[int]       # vehicle rows of the multi-vehicle subgraphs, one subgraph after the other
    link_lengths: list[int]    # members of each multi-vehicle subgraph
    link_colors: list[int]     # packed
    labels: list[str]


def subgraph_layout(vehicle_ids: list[int], groups: tuple[tuple[int, ...], ...]) -> SubgraphLayout:
    row_of = {v: i for i, v in enumerate(vehicle_ids)}
    group_of_row = [0] * len(vehicle_ids)   # vehicles in no subgraph take the first colour
    layout = SubgraphLayout(None, [], [], [], [])
    for g, members in enumerate(groups):
        rows = [row_of[v] for v in members if v in row_of]
        for row in rows:
            group_of_row[row] = g
        if len(rows) > 1:
            layout.link_rows.extend(rows)
            layout.link_lengths.append(len(rows))
            layout.link_colors.append(int(GROUP_PALETTE[g % len(GROUP_PALETTE)]))
            layout.labels.append(f"subgraph {g}: {sorted(int(v) for v in members)}")
    return layout._replace(colors=GROUP_PALETTE[np.array(group_of_row) % len(GROUP_PALETTE)])


class FleetSteps:
    """Copies of the vehicle poses, status and step scalars of up to `capacity` consecutive steps of one fleet."""

    def __init__(self, ids: np.ndarray, first_step: int, capacity: int):
        self.source = ids                     # the array the ids came from (an identity fast path)
        self.ids = np.array(ids, dtype=np.int64)
        self.first_step = first_step          # global index of the first buffered step
        self.times: list[float] = []                          # [s]; as many as steps are buffered
        self.states = np.empty((capacity, len(self.ids), 4))  # [x m, y m, theta rad, v m/s]
        self.status = np.empty((capacity, len(self.ids)), dtype=np.int64)
        self.scalars: list[dict[str, float]] = []             # StepFrame.scalars
        self.step_index: list[int] = []                       # global log_step index of each buffered step
        self.last_status: np.ndarray | None = None            # (N,) status at the last sent step

    def holds(self, ids: np.ndarray) -> bool:
        return ids is self.source or np.array_equal(ids, self.ids)

    def add(self, frame: StepFrame, step: int) -> bool:
        """Copy one step in (the episode updates its arrays in place); True when the buffer is full."""
        k = len(self.times)
        self.step_index.append(step)
        self.states[k] = frame.states
        self.status[k] = frame.status
        self.times.append(frame.t)
        self.scalars.append(dict(frame.scalars))
        return k + 1 == len(self.states)
