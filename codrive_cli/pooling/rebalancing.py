"""Idle rebalancing: send idle vehicles toward cells where predicted demand exceeds supply (min-cost transport LP).

The map is cut into square cells. Predicted demand per cell is its recent request arrival rate (or a given rate)
times a horizon; a cell's surplus is its idle vehicles beyond its predicted demand, its deficit the predicted
demand its idle vehicles do not cover. The moves solve

    min  sum_ij cost_ij f_ij   s.t.  sum_j f_ij <= surplus_i,  sum_i f_ij <= deficit_j,
                                    sum_ij f_ij = min(sum surplus, sum deficit),  f >= 0

with scipy.optimize.linprog (HiGHS). The constraint matrix is a transportation matrix (totally unimodular) and
the data are integers, so the simplex vertex is integral: whole vehicles. MATSim DRT's default strategy is the
same min-cost flow toward demand targets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog


@dataclass(frozen=True)
class CellGrid:
    """Square cells of cell_m [m] from origin (x0, y0) [m]; shape (nx, ny); cell id = ix * ny + iy."""

    origin: tuple[float, float]
    cell_m: float
    shape: tuple[int, int]

    @classmethod
    def covering(cls, bounds: tuple[float, float, float, float], cell_m: float) -> "CellGrid":
        """Cells over (xmin, ymin, xmax, ymax) [m]."""
        if not cell_m > 0:
            raise ValueError(f"cell_m must be positive, got {cell_m}")
        x0, y0, x1, y1 = bounds
        return cls((float(x0), float(y0)), float(cell_m),
                   (max(1, math.ceil((x1 - x0) / cell_m + 1e-9)), max(1, math.ceil((y1 - y0) / cell_m + 1e-9))))

    @property
    def size(self) -> int:
        return self.shape[0] * self.shape[1]

    def cell_of(self, xy: np.ndarray) -> np.ndarray:
        """(N,) cell ids of points (N, 2) [m]; points outside are clipped to the border cells."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        ix = np.clip(((xy[:, 0] - self.origin[0]) // self.cell_m).astype(np.int64), 0, self.shape[0] - 1)
        iy = np.clip(((xy[:, 1] - self.origin[1]) // self.cell_m).astype(np.int64), 0, self.shape[1] - 1)
        return ix * self.shape[1] + iy

    def centres(self) -> np.ndarray:
        """(C, 2) cell centres [m], by cell id."""
        ix, iy = np.divmod(np.arange(self.size), self.shape[1])
        return np.column_stack([self.origin[0] + (ix + 0.5) * self.cell_m, self.origin[1] + (iy + 0.5) * self.cell_m])


def arrival_rates(grid: CellGrid, request_xy: np.ndarray, request_t: np.ndarray, now: float,
                  window_s: float) -> np.ndarray:
    """(C,) requests per second per cell over the last window_s [s] before now [s] (origins (N, 2) [m])."""
    t = np.asarray(request_t, float).reshape(-1)
    recent = (t > now - window_s) & (t <= now)
    counts = np.bincount(grid.cell_of(np.asarray(request_xy).reshape(-1, 2)[recent]), minlength=grid.size)
    return counts / float(window_s)


@dataclass(frozen=True)
class RebalancingPlan:
    """flows: (C, C) int vehicles sent from cell i to cell j; moves: (m, 2) (idle index, target cell) pairs;
    surplus, deficit: (C,) int; cost: LP objective (sum of cost over moves)."""

    flows: np.ndarray
    moves: np.ndarray
    surplus: np.ndarray
    deficit: np.ndarray
    cost: float


def transport(surplus: np.ndarray, deficit: np.ndarray, cost: np.ndarray) -> np.ndarray:
    """(C, C) integer min-cost flows moving min(sum surplus, sum deficit) units; cost (C, C) per unit."""
    surplus = np.asarray(surplus, np.int64)
    deficit = np.asarray(deficit, np.int64)
    C = len(surplus)
    flows = np.zeros((C, C), np.int64)
    src, dst = np.flatnonzero(surplus > 0), np.flatnonzero(deficit > 0)
    amount = int(min(surplus.sum(), deficit.sum()))
    if amount == 0:
        return flows
    S, D = len(src), len(dst)
    c = np.asarray(cost, float)[np.ix_(src, dst)].ravel()
    rows_out = sp.kron(sp.identity(S), np.ones((1, D)))   # sum_j f_ij <= surplus_i
    rows_in = sp.kron(np.ones((1, S)), sp.identity(D))    # sum_i f_ij <= deficit_j
    res = linprog(c, A_ub=sp.vstack([rows_out, rows_in]).tocsr(), b_ub=np.r_[surplus[src], deficit[dst]],
                  A_eq=np.ones((1, S * D)), b_eq=[amount], bounds=(0, None), method="highs")
    if res.status != 0:
        raise RuntimeError(f"rebalancing LP failed: {res.message}")
    flows[np.ix_(src, dst)] = np.rint(res.x).astype(np.int64).reshape(S, D)
    return flows


def plan_rebalancing(grid: CellGrid, idle_xy: np.ndarray, predicted_demand: np.ndarray,
                     cost: np.ndarray | None = None, speed_mps: float = 10.0) -> RebalancingPlan:
    """Moves of idle vehicles (N, 2) [m] toward cells whose predicted demand (C,) [requests] exceeds supply.

    cost: (C, C) cost per vehicle moved [s]; default straight-line time between cell centres at speed_mps.
    Within a cell, the vehicles nearest the target cell's centre go first (ties by index).
    """
    idle_xy = np.asarray(idle_xy, float).reshape(-1, 2)
    cells = grid.cell_of(idle_xy)
    supply = np.bincount(cells, minlength=grid.size)
    need = np.ceil(np.asarray(predicted_demand, float) - 1e-9).astype(np.int64)
    surplus = np.maximum(supply - need, 0)
    deficit = np.maximum(need - supply, 0)
    centres = grid.centres()
    if cost is None:
        cost = np.hypot(*(centres[:, None, :] - centres[None, :, :]).transpose(2, 0, 1)) / speed_mps
    flows = transport(surplus, deficit, cost)
    moves = []
    for i, j in zip(*np.nonzero(flows)):
        members = np.flatnonzero(cells == i)
        taken = {m for m, _ in moves}
        members = np.array([m for m in members if m not in taken], np.int64)
        gap = np.hypot(*(idle_xy[members] - centres[j]).T)
        for m in members[np.lexsort((members, gap))][:flows[i, j]]:
            moves.append((int(m), int(j)))
    return RebalancingPlan(flows, np.array(moves, np.int64).reshape(-1, 2), surplus, deficit,
                           float((flows * np.asarray(cost)).sum()))
