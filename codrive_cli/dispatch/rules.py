"""Rule-based baselines of the paper (§VI-B) and the optimal batch assignment.

All policies read the (F, U) distance matrix of the context; unreachable pairs (np.inf) are never assigned.
Ties break by lower index, so every policy is deterministic.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from codrive_cli.dispatch.base import Decision, DispatchContext
from codrive_cli.dispatch.registry import register


def _greedy_global(distance: np.ndarray, rows_allowed: np.ndarray, cols_allowed: np.ndarray) -> list[tuple[int, int]]:
    """Repeatedly take the closest remaining (row, col) pair: Distance First on matrix indices.

    One sort of the finite candidate pairs by (distance, row, col), then a single pass: the same pairs as
    repeated global argmins (which break ties by lower flat index), in O(P log P) for P candidates.
    """
    rows, cols = np.nonzero(np.isfinite(distance) & rows_allowed[:, None] & cols_allowed[None, :])
    order = np.lexsort((cols, rows, distance[rows, cols]))
    taken_rows, taken_cols = np.zeros(distance.shape[0], bool), np.zeros(distance.shape[1], bool)
    pairs = []
    for i, j in zip(rows[order].tolist(), cols[order].tolist()):
        if not (taken_rows[i] or taken_cols[j]):
            taken_rows[i] = taken_cols[j] = True
            pairs.append((i, j))
    return pairs


def _ordered_nearest(distance: np.ndarray, order: np.ndarray, by_row: bool,
                     taken_rows: np.ndarray, taken_cols: np.ndarray) -> list[tuple[int, int]]:
    """Visit rows (vehicles) or columns (requests) in `order`; each takes its nearest untaken partner."""
    pairs = []
    for k in order:
        line = distance[k, :] if by_row else distance[:, k]
        taken = taken_cols if by_row else taken_rows
        candidates = np.where(taken, np.inf, line)
        if not candidates.size:
            break
        best = int(np.argmin(candidates))
        if not np.isfinite(candidates[best]):
            continue
        i, j = (k, best) if by_row else (best, k)
        pairs.append((i, j))
        taken_rows[i] = taken_cols[j] = True
    return pairs


def _decision(ctx: DispatchContext, index_pairs, policy: str) -> Decision:
    pairs = tuple((int(ctx.free_ids[i]), int(ctx.request_ids[j])) for i, j in index_pairs)
    return Decision(pairs=pairs, policy=policy)


def _stable_desc(values: np.ndarray) -> np.ndarray:
    return np.argsort(-values, kind="stable")


class DistanceFirst:
    """Ascending closest vehicle-request pairs from the distance matrix."""

    name, default_distance = "distance_first", "euclidean"

    def decide(self, ctx: DispatchContext) -> Decision:
        F, U = ctx.distance.shape
        return _decision(ctx, _greedy_global(ctx.distance, np.ones(F, bool), np.ones(U, bool)), self.name)


class IdleFirst:
    """Vehicles idle longest go first, each to its nearest request."""

    name, default_distance = "idle_first", "euclidean"

    def decide(self, ctx: DispatchContext) -> Decision:
        F, U = ctx.distance.shape
        pairs = _ordered_nearest(ctx.distance, _stable_desc(ctx.free_idle_s), True, np.zeros(F, bool), np.zeros(U, bool))
        return _decision(ctx, pairs, self.name)


class FirstComeFirstServed:
    """Longest-waiting requests first, each to its nearest free vehicle."""

    name, default_distance = "fcfs", "euclidean"

    def decide(self, ctx: DispatchContext) -> Decision:
        F, U = ctx.distance.shape
        pairs = _ordered_nearest(ctx.distance, _stable_desc(ctx.request_wait_s), False, np.zeros(F, bool), np.zeros(U, bool))
        return _decision(ctx, pairs, self.name)


class MixedFirst:
    """Distance First, except that requests waiting longer than T_max first take their closest vehicle."""

    name, default_distance = "mixed_first", "euclidean"

    def decide(self, ctx: DispatchContext) -> Decision:
        F, U = ctx.distance.shape
        taken_rows, taken_cols = np.zeros(F, bool), np.zeros(U, bool)
        overdue = np.flatnonzero(ctx.request_wait_s > ctx.max_wait_s)
        overdue = overdue[_stable_desc(ctx.request_wait_s[overdue])]
        pairs = _ordered_nearest(ctx.distance, overdue, False, taken_rows, taken_cols)
        pairs += _greedy_global(ctx.distance, ~taken_rows, ~taken_cols)
        return _decision(ctx, pairs, self.name)


class OptimalAssignment:
    """Batch minimum-total-distance matching (Hungarian), on road-network distance by default."""

    name, default_distance = "optimal", "road"

    def decide(self, ctx: DispatchContext) -> Decision:
        d = ctx.distance
        finite = np.isfinite(d)
        if not finite.any():
            return Decision(pairs=(), policy=self.name)
        # linear_sum_assignment rejects infeasible rows: price unreachable pairs above any feasible total.
        big = float(d[finite].sum() + 1.0) * 10.0
        rows, cols = linear_sum_assignment(np.where(finite, d, big))
        keep = finite[rows, cols]
        return _decision(ctx, list(zip(rows[keep], cols[keep])), self.name)


POLICIES = {cls.name: cls for cls in (DistanceFirst, IdleFirst, FirstComeFirstServed, MixedFirst, OptimalAssignment)}

for _name, _cls in POLICIES.items():
    register(_name)(lambda scenario, run_dir, _cls=_cls: _cls())
