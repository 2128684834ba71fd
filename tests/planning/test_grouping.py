"""Collision-risk subgraphs: union-find merging and the authors' distance rule on hand-made layouts."""

import numpy as np
import pytest

from codrive_cli.planning import PlanningProblem
from codrive_cli.planning.grouping import RuleGrouping, SingleGroup, UnionOf, components, merge_groups


def _problem(rows):
    """rows: (x, y, heading, speed) per vehicle; ids 10, 11, ..."""
    states = np.array(rows, dtype=float)
    refs = np.repeat(states[:, None, :], 21, axis=1)
    return PlanningProblem(states, refs, np.arange(10, 10 + len(rows)), 0.1)


def test_components_in_order_of_smallest_member():
    assert components(6, np.array([[3, 5], [0, 3], [2, 1]])) == [[0, 3, 5], [1, 2], [4]]
    assert components(3, np.empty((0, 2), dtype=np.int64)) == [[0], [1], [2]]


def test_merge_groups_matches_a_union_find_on_random_groups():
    rng = np.random.default_rng(4)
    for _ in range(50):
        ids = rng.permutation(40)[:rng.integers(1, 30)] + 100
        groups = [rng.choice(np.arange(95, 145), size=rng.integers(1, 5)).tolist() for _ in range(rng.integers(0, 12))]
        parent = list(range(len(ids)))          # the reference: a plain union-find over indices

        def find(a):
            while parent[a] != a:
                a = parent[a]
            return a
        index = {int(v): i for i, v in enumerate(ids)}
        for group in groups:
            members = [index[v] for v in group if v in index]
            for m in members[1:]:
                parent[max(find(m), find(members[0]))] = min(find(m), find(members[0]))
        expected: dict[int, list[int]] = {}
        for i in range(len(ids)):
            expected.setdefault(find(i), []).append(i)
        assert merge_groups(ids, groups) == sorted(expected.values())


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


def test_component_labels_number_components_as_scipy_does():
    """The union-find kernel against scipy's connected_components on random sparse graphs (labels equal)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from codrive_cli.planning.grouping import component_labels

    rng = np.random.default_rng(7)
    for _ in range(200):
        n = int(rng.integers(1, 60))
        edges = rng.integers(0, n, size=(int(rng.integers(0, 2 * n)), 2))
        count, labels = component_labels(n, edges[:, 0].copy(), edges[:, 1].copy())
        graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
        ref_count, ref = connected_components(graph, directed=False)
        assert count == ref_count
        np.testing.assert_array_equal(labels, ref)


def test_the_rule_planner_merges_its_groups_with_conflicts_as_merge_groups_does(vehicle, timing):
    """The admm planner's one-pass merge of the rule's edges and the conflict pairs gives merge_groups' lists
    (and the group of each vehicle) on random fleets with random conflicts."""
    from codrive_cli.planning import make_planner

    planner = make_planner("admm", {}, vehicle, timing)
    rng = np.random.default_rng(11)
    for _ in range(40):
        n = int(rng.integers(1, 40))
        rows = np.column_stack([rng.uniform(0, 400, n), rng.uniform(0, 400, n), rng.uniform(-3, 3, n),
                                rng.uniform(0, 10, n)])
        problem = _problem(rows)
        conflicts = np.sort(rng.integers(0, n, size=(int(rng.integers(0, 6)), 2)), axis=1).astype(np.int64)
        groups, group_of = planner._groups(problem, conflicts)
        expected = merge_groups(problem.vehicle_ids, [*RULE.groups(problem), *problem.vehicle_ids[conflicts].tolist()])
        assert groups == expected
        for g, members in enumerate(groups):
            assert (group_of[members] == g).all()


def test_interaction_blocks_carry_each_components_obstacles_once_in_order():
    """interaction_blocks against a direct construction (scipy's components of the links, each component's
    obstacles unique and ascending by a unique over rows) on random fleets."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from codrive_cli.planning.cooperative import interaction_blocks

    rng = np.random.default_rng(12)
    for _ in range(100):
        n = int(rng.integers(2, 50))
        near = np.sort(rng.integers(0, n, size=(int(rng.integers(0, 3 * n)), 2)), axis=1)
        near = near[near[:, 0] < near[:, 1]]
        moving = rng.random(n) < 0.6
        group_of = rng.integers(0, 3, n)
        groups = [np.flatnonzero(group_of == g).tolist() for g in range(3)]
        groups = [g for g in groups if g]
        group_of = np.empty(n, dtype=np.int64)
        for g, members in enumerate(groups):
            group_of[members] = g
        i, j = near[:, 0], near[:, 1]
        link = moving[i] & moving[j] & (group_of[i] == group_of[j])
        _, label = connected_components(coo_matrix((np.ones(link.sum()), (i[link], j[link])), shape=(n, n)),
                                        directed=False)
        expected = []
        for c in np.unique(label[moving]):
            members = np.flatnonzero(moving & (label == c))
            touching = near[(moving[i] ^ moving[j]) & (np.isin(i, members) | np.isin(j, members))]
            obstacles = np.unique(touching[~moving[touching]]) if len(touching) else np.zeros(0, np.int64)
            if len(members) + len(obstacles) > 1:
                expected.append(np.concatenate([members, obstacles]))
        expected = sorted(expected, key=len, reverse=True)
        blocks = interaction_blocks(groups, near, moving)
        assert len(blocks) == len(expected)
        for a, b in zip(blocks, expected):
            np.testing.assert_array_equal(a, b)
