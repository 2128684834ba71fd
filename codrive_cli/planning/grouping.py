"""Collision-risk subgraphs: the authors' distance rule, external groupings, and their merge (connected components).

Rule (the authors' code; docs/planner.md): vehicles i, j are linked when their Manhattan distance is below a safe
distance,
    safe = max(v_i, v_j) * dt * T_n   if their headings differ by less than 45 degrees (same direction), else
    safe = (v_i + v_j) * dt * T_n,    with T_n = 10 T_p steps (T_p = horizon [s]; 20 steps = 2 s at dt = 0.1 s),
i.e. the distance each can cover within one horizon. We add `margin_m` (default 20 m)
because the rule compares rear-axle points while the collision model reaches ~4.7 m from the other's centre, and
speeds are floored at `min_speed` so a vehicle about to start still links to its close neighbours.
Subgraphs are the connected components. Pairs come from a k-d tree query in the L1 metric (memory linear in N).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from codrive_cli.planning.base import Grouping, PlanningProblem


@njit(cache=True)
def component_labels(n, heads, tails):
    """(count, labels (n,)) of the connected components of the undirected graph on 0..n-1 with edges
    (heads[e], tails[e]): components numbered in the order of their smallest member, as scipy's
    connected_components numbers them (union-find over the edges instead of a sparse matrix: a cycle's few
    hundred edges cost less than the matrix's construction)."""
    parent = np.arange(n)
    for e in range(heads.shape[0]):
        a = heads[e]
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        b = tails[e]
        while parent[b] != b:
            parent[b] = parent[parent[b]]
            b = parent[b]
        if a < b:
            parent[b] = a
        elif b < a:
            parent[a] = b
    labels = np.empty(n, dtype=np.int64)
    count = 0
    for i in range(n):   # a root is its component's smallest member: the roots come in the order wanted
        r = parent[i]
        while parent[r] != r:
            r = parent[r]
        if r == i:
            labels[i] = count
            count += 1
        else:
            labels[i] = labels[r]
    return count, labels


@njit(cache=True)
def component_blocks(n, near, moving, group_of):
    """The interaction components of cooperative.interaction_blocks as one array: (order (M,) int64, starts (B+1,)
    int64), block b being order[starts[b]:starts[b + 1]], its moving members ascending, then its obstacles
    ascending; blocks largest first, ties in the order of their smallest member.

    n vehicles; near: (P, 2) int64 pairs; moving: (n,) bool; group_of: (n,) int64. Two moving vehicles of one group
    in a pair are linked; an obstacle in a pair with a moving one joins that one's component. A component is a block
    when it has a moving member and a second vehicle. (The numpy form's dozen small calls per cycle cost ten times
    its arithmetic.)"""
    P = near.shape[0]
    heads = np.empty(P, np.int64)
    tails = np.empty(P, np.int64)
    links = 0
    for p in range(P):
        a, b = near[p, 0], near[p, 1]
        if moving[a] and moving[b] and group_of[a] == group_of[b]:
            heads[links] = a
            tails[links] = b
            links += 1
    count, label = component_labels(n, heads[:links], tails[:links])
    keys = np.empty(P, np.int64)   # (component, obstacle) as component * n + obstacle, sorted and unique below
    k = 0
    for p in range(P):
        a, b = near[p, 0], near[p, 1]
        if moving[a] != moving[b]:
            keys[k] = label[a] * n + b if moving[a] else label[b] * n + a
            k += 1
    keys = np.unique(keys[:k])
    members = np.zeros(count + 1, np.int64)     # per component, then turned into first positions
    obstacles = np.zeros(count + 1, np.int64)
    for v in range(n):
        if moving[v]:
            members[label[v] + 1] += 1
    for q in range(keys.shape[0]):
        obstacles[keys[q] // n + 1] += 1
    chosen = np.empty(count, np.int64)
    size = np.empty(count, np.int64)
    blocks = 0
    for c in range(count):
        m, o = members[c + 1], obstacles[c + 1]
        if m > 0 and m + o > 1:
            chosen[blocks] = c
            size[blocks] = m + o
            blocks += 1
    for c in range(count):
        members[c + 1] += members[c]
        obstacles[c + 1] += obstacles[c]
    member_rows = np.empty(members[count], np.int64)
    filled = members[:count].copy()
    for v in range(n):   # ascending: each component's members in order
        if moving[v]:
            member_rows[filled[label[v]]] = v
            filled[label[v]] += 1
    rank = np.argsort(-size[:blocks], kind="mergesort")   # stable: equal sizes keep the components' order
    starts = np.zeros(blocks + 1, np.int64)
    order = np.empty(size[:blocks].sum(), np.int64)
    at = 0
    for r in range(blocks):
        c = chosen[rank[r]]
        for q in range(members[c], members[c + 1]):
            order[at] = member_rows[q]
            at += 1
        for q in range(obstacles[c], obstacles[c + 1]):
            order[at] = keys[q] % n
            at += 1
        starts[r + 1] = at
    return order, starts


def components(n: int, edges: np.ndarray) -> list[list[int]]:
    """Connected components of the graph on 0..n-1 with edges (E, 2): lists in order of their smallest member,
    members ascending."""
    if len(edges) == 0:
        return [[i] for i in range(n)]
    return component_lists(*edge_labels(n, edges))


def edge_labels(n: int, edges: np.ndarray) -> tuple[int, np.ndarray]:
    """component_labels of the graph on 0..n-1 with edges (E, 2)."""
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    return component_labels(n, np.ascontiguousarray(edges[:, 0]), np.ascontiguousarray(edges[:, 1]))


def component_lists(count: int, labels: np.ndarray) -> list[list[int]]:
    """The members of components 0..count-1 of `labels` (n,), each list ascending."""
    out: list[list[int]] = [[] for _ in range(count)]
    for member, component in enumerate(labels.tolist()):   # plain lists: most components are singletons
        out[component].append(member)
    return out


def merge_groups(vehicle_ids: Sequence[int], groups: Iterable[Iterable[int]]) -> list[list[int]]:
    """Merge overlapping id lists (components of the graph linking each list's members); every vehicle in no list
    becomes a singleton; unknown ids ignored.

    Returns lists of indices into vehicle_ids (not ids), each ascending, ordered by their first index.
    """
    ids = np.asarray(vehicle_ids, dtype=np.int64).reshape(-1)
    if len(ids) == 0:
        return []
    order = np.argsort(ids, kind="stable")
    sorted_ids = ids[order]
    heads, tails = [], []
    for group in groups:
        group = group if isinstance(group, (list, tuple, np.ndarray)) else list(group)
        if len(group) < 2:     # a singleton links nothing (most of the rule's groups)
            continue
        members = np.asarray(group, dtype=np.int64)
        at = np.minimum(np.searchsorted(sorted_ids, members), len(ids) - 1)
        index = order[at[sorted_ids[at] == members]]
        if len(index) > 1:
            heads.append(np.full(len(index) - 1, index[0]))
            tails.append(index[1:])
    if not heads:
        return [[i] for i in range(len(ids))]
    return components(len(ids), np.stack([np.concatenate(heads), np.concatenate(tails)], axis=1))


@dataclass(frozen=True)
class RuleGrouping:
    """The authors' rule grouping (module docstring). horizon_s: T_p [s]; dt [s]."""

    horizon_s: float = 2.0
    dt: float = 0.1
    steps_per_horizon_s: float = 10.0  # T_n = 10 T_p
    margin_m: float = 20.0
    min_speed: float = 1.0  # [m/s]

    def reach(self, speed: np.ndarray) -> np.ndarray:
        """Distance [m] a vehicle at `speed` is credited with: v dt T_n."""
        return np.maximum(np.abs(speed), self.min_speed) * self.dt * self.steps_per_horizon_s * self.horizon_s

    def edges(self, problem: PlanningProblem) -> np.ndarray:
        """(E, 2) index pairs i < j linked by the rule."""
        pos = problem.states[:, :2]
        reach = self.reach(problem.states[:, 3])
        if len(pos) < 2:
            return np.empty((0, 2), dtype=np.int64)
        radius = 2.0 * reach.max() + self.margin_m
        pairs = cKDTree(pos).query_pairs(radius, p=1, output_type="ndarray")
        if len(pairs) == 0:
            return np.empty((0, 2), dtype=np.int64)
        i, j = pairs[:, 0], pairs[:, 1]
        dist = np.abs(pos[i] - pos[j]).sum(axis=1)
        dtheta = np.angle(np.exp(1j * (problem.states[i, 2] - problem.states[j, 2])))
        same = np.abs(dtheta) < np.pi / 4
        safe = np.where(same, np.maximum(reach[i], reach[j]), reach[i] + reach[j]) + self.margin_m
        keep = dist < safe
        return np.sort(pairs[keep], axis=1)

    def groups(self, problem: PlanningProblem) -> list[list[int]]:
        ids = np.asarray(problem.vehicle_ids).tolist()
        return [[ids[m] for m in comp] for comp in components(problem.size, self.edges(problem))]


@dataclass(frozen=True)
class SingleGroup:
    """Every vehicle in one subgraph (grouping `none` for the cooperative planner: no pruning)."""

    def groups(self, problem: PlanningProblem) -> list[list[int]]:
        return [[int(v) for v in problem.vehicle_ids]]


@dataclass(frozen=True)
class UnionOf:
    """Union of several groupings, e.g. the VLM's answer together with the rule as a safety net."""

    parts: tuple[Grouping, ...]

    def groups(self, problem: PlanningProblem) -> list[list[int]]:
        return [g for part in self.parts for g in part.groups(problem)]


def with_rule_net(grouping: Grouping | None, timing, enabled: bool = True) -> Grouping:
    """The planner's grouping: the rule by default; an external grouping (the VLM's) unioned with the rule as a
    safety net unless `enabled` is False (a pair the VLM leaves apart is still coupled when the rule links it)."""
    rule = RuleGrouping(horizon_s=float(timing.horizon_s), dt=float(timing.dt))
    if grouping is None:
        return rule
    if not enabled or isinstance(grouping, (RuleGrouping, SingleGroup, UnionOf)):
        return grouping
    return UnionOf((grouping, rule))


def make_grouping(name: str, timing) -> Grouping:
    """`rule` or `none` from the scenario (the VLM grouping is built by its own module and passed in)."""
    if name == "rule":
        return RuleGrouping(horizon_s=float(timing.horizon_s), dt=float(timing.dt))
    if name == "none":
        return SingleGroup()
    raise ValueError(f"grouping {name!r} is built elsewhere (vlm) or unknown; known here: rule, none")
