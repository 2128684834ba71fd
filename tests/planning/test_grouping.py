"""Collision-risk subgraphs: union-find merging and the authors' distance rule on hand-made layouts."""

import numpy as np
import pytest

from codrive_cli.planning import PlanningProblem
from codrive_cli.planning.grouping import RuleGrouping, SingleGroup, UnionFind, UnionOf, merge_groups


def _problem(rows):
    """rows: (x, y, heading, speed) per vehicle; ids 10, 11, ..."""
    states = np.array(rows, dtype=float)
    refs = np.repeat(states[:, None, :], 21, axis=1)
    return PlanningProblem(states, refs, np.arange(10, 10 + len(rows)), 0.1)


def test_union_find_components():
    uf = UnionFind(6)
    uf.union(0, 3)
    uf.union(3, 5)
    uf.union(1, 2)
    assert uf.components() == [[0, 3, 5], [1, 2], [4]]


def test_merge_overlapping_groups_keeps_singletons_and_ignores_unknown_ids():
    ids = [7, 3, 9, 4, 8]
    merged = merge_groups(ids, [[3, 9], [9, 8], [99, 7], [4]])
    assert merged == [[0], [1, 2, 4], [3]]  # indices: 7 alone (99 unknown), {3, 9, 8} merged, 4 alone


RULE = RuleGrouping(horizon_s=2.0, dt=0.1, margin_m=20.0)  # reach = v * 2 s


@pytest.mark.parametrize("dx,dy,h2,linked", [
    (39.0, 0.0, 0.0, True),      # same heading: safe = max(20, 20) + 20 = 40 m
    (41.0, 0.0, 0.0, False),
    (59.0, 0.0, np.pi, True),    # opposite heading: safe = 20 + 20 + 20 = 60 m
    (61.0, 0.0, np.pi, False),
    (30.0, 29.0, np.pi / 2, True),   # crossing: Manhattan 59 < 60
    (30.0, 31.0, np.pi / 2, False),  # Manhattan 61, although the Euclidean distance is only 43 m
    (30.0, 0.0, np.pi / 4 - 0.01, True),   # just within 45 degrees: same-direction rule
    (50.0, 0.0, np.pi / 4 + 0.01, True),   # just beyond: sum rule
])
def test_rule_links_pairs_by_manhattan_distance_and_heading(dx, dy, h2, linked):
    problem = _problem([(0, 0, 0.0, 10.0), (dx, dy, h2, 10.0)])
    groups = RULE.groups(problem)
    assert (groups == [[10, 11]]) == linked
    if not linked:
        assert groups == [[10], [11]]


def test_rule_uses_the_faster_vehicle_and_floors_speed():
    assert RULE.groups(_problem([(0, 0, 0.0, 15.0), (49.0, 0, 0.0, 0.0)])) == [[10, 11]]  # max(30, 2) + 20
    assert RULE.groups(_problem([(0, 0, 0.0, 0.0), (21.0, 0, 0.0, 0.0)])) == [[10, 11]]   # floor 1 m/s: 2 + 20
    assert RULE.groups(_problem([(0, 0, 0.0, 0.0), (23.0, 0, 0.0, 0.0)])) == [[10], [11]]
    assert RULE.groups(_problem([(0, 0, 0.0, 0.0), (23.0, 0, np.pi, 0.0)])) == [[10, 11]]  # 2 + 2 + 20


def test_chains_form_one_subgraph_and_external_groupings_merge():
    problem = _problem([(0, 0, 0.0, 10.0), (35, 0, 0.0, 10.0), (70, 0, 0.0, 10.0), (500, 0, 0.0, 10.0)])
    assert RULE.groups(problem) == [[10, 11, 12], [13]]  # 0-1 and 1-2 linked, 0-2 (70 m) not: one component
    assert merge_groups(problem.vehicle_ids, SingleGroup().groups(problem)) == [[0, 1, 2, 3]]

    class Vlm:  # an external grouping, e.g. the VLM agent's answer
        def groups(self, problem):
            return [[13, 12]]

    assert merge_groups(problem.vehicle_ids, UnionOf((RULE, Vlm())).groups(problem)) == [[0, 1, 2, 3]]
    assert merge_groups(problem.vehicle_ids, Vlm().groups(problem)) == [[0], [1], [2, 3]]
