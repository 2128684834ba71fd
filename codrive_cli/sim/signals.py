"""Demand-actuated two-phase signals over junction admission (`junctions.control: signals`).

Why. Admission alone (sim/junctions.py) serves conflicting passages first come first served. Under load almost
every vehicle has waited longer than `reserve_after_s`, so the order alternates between crossing streams vehicle by
vehicle and every switch costs a whole crossing from rest: on `city-1000` queues at the stop lines grew until the
district stood. Real junctions at that load are signalled: a green phase lets a whole axis discharge in platoons,
both directions at once, and switches rarely.

Phases. Each junction's approaches fall into two phases by the axis of their entry heading: theta_ref is the
junction's principal axis (the mean of the quadrupled headings of the lanes entering it, so that the four arms of
a cross all agree), and an approach with heading theta is in phase round((theta - theta_ref) / (pi / 2)) mod 2.
Phase 0 is green first.

Actuation, at every re-plan and per junction with vehicles asking: the green phase stays green for at least
`min_green_s`; after that it goes red as soon as vehicles of the other phase ask and none of its own do (gap out),
and at the latest after `max_green_s` while the other phase waits. Nothing else changes: an approach on red is
refused (a stop line, met at the comfortable deceleration since vehicles ask from beyond their braking distance)
and holds back nobody; a green one still passes every admission check (a left turn yields to the oncoming stream,
nobody enters a blocked exit). So no clearance interval is needed: the new phase's vehicles enter only when the
admitted ones of the old phase are clear of their paths in time, as between any two admissions.
"""

from __future__ import annotations

import math

import numpy as np

PHASES = 2


def junction_axes(labels: np.ndarray, graph, node_heading: np.ndarray) -> np.ndarray:
    """(J,) principal axis [rad] of each junction, from the headings of the lane nodes entering it.

    labels: (P,) junction id per node (-1 outside); graph: (P, P) csr lane graph; node_heading: (P,) [rad].
    Quadrupled angles are averaged, so perpendicular and opposite arms agree; a junction without entries gets 0.
    """
    n_junctions = int(labels.max(initial=-1)) + 1
    coo = graph.tocoo()
    entering = (labels[coo.col] >= 0) & (labels[coo.row] < 0)
    nodes = coo.col[entering]
    z = np.exp(4j * node_heading[nodes])
    total = (np.bincount(labels[nodes], weights=z.real, minlength=n_junctions)
             + 1j * np.bincount(labels[nodes], weights=z.imag, minlength=n_junctions))
    return np.angle(total) / 4.0


def approach_phase(heading: float, axis: float) -> int:
    """The phase (0 or 1) of an approach entering with `heading` [rad] a junction with principal `axis` [rad]."""
    return int(round((heading - axis) / (0.5 * math.pi))) % PHASES


class SignalTimer:
    """Green phase per junction, actuated by the phases of the vehicles asking there (module docstring)."""

    def __init__(self, axes: np.ndarray, min_green_s: float, max_green_s: float):
        self.axes = axes
        self.min_green_s, self.max_green_s = min_green_s, max_green_s
        self.green = np.zeros(len(axes), dtype=np.int64)
        self.green_since = np.zeros(len(axes))
        self.switches = 0

    def phase(self, junction: int, heading: float) -> int:
        return approach_phase(heading, self.axes[junction])

    def update(self, junction: int, asking_phases: set[int], t: float) -> int:
        """The green phase of `junction` at time t [s], given the phases of the vehicles asking there now."""
        green = int(self.green[junction])
        waiting = any(p != green for p in asking_phases)
        held_for = t - self.green_since[junction]
        if waiting and (held_for >= self.max_green_s or (held_for >= self.min_green_s
                                                         and green not in asking_phases)):
            green = (green + 1) % PHASES
            self.green[junction], self.green_since[junction] = green, t
            self.switches += 1
        return green
