"""Algorithm 1 (thesis sec. 4.3.4.1) and the consistency graph (4.35) on hand-made graphs."""

from __future__ import annotations

import pytest

from supervisor.priority import (
    connected_components,
    consistency_graph,
    consistent_priorities,
)


def dfs_tree_edges(graph: dict[int, set[int]], root: int) -> list[tuple[int, int]]:
    """Parent -> child edges of the DFS (neighbours in increasing id) that Algorithm 1 uses."""
    edges, seen = [], {root}

    def visit(u: int) -> None:
        for v in sorted(graph[u]):
            if v not in seen:
                seen.add(v)
                edges.append((u, v))
                visit(v)

    visit(root)
    return edges


def test_fig_4_13_three_vehicles() -> None:
    # Active C_gamma: 1 with 3, 2 with 1 (Fig. 4.13); vehicle 3 has the top desired priority.
    graph = consistency_graph({1: {3}, 2: {1}, 3: set()})
    assert graph == {1: {2, 3}, 2: {1}, 3: {1}}
    assert consistent_priorities({1: 1, 2: 2, 3: 3}, graph) == {1: 2, 2: 1, 3: 3}


def test_edge_reported_by_one_side_only_is_undirected() -> None:
    # With gated QPs only the lower-priority vehicle implements (and reports) the pair row.
    assert consistency_graph({5: {7}}) == {5: {7}, 7: {5}}
    assert consistency_graph({5: {5}}) == {5: set()}


def test_chain_is_sorted_from_the_top_priority_end() -> None:
    # Chain 1-2-3-4 with the top priority in the middle (vehicle 3).
    graph = consistency_graph({1: {2}, 2: {3}, 3: {4}})
    alpha = consistent_priorities({1: 4, 2: 1, 3: 10, 4: 2}, graph)
    # DFS from 3 visits 2 then 1, and 4: priorities decrease along 3->2->1 and 3->4.
    assert alpha[3] == 10
    assert alpha[3] > alpha[2] > alpha[1]
    assert alpha[3] > alpha[4]
    assert sorted(alpha.values()) == [1, 2, 4, 10]


def test_cycle_decreases_along_the_dfs_path() -> None:
    # Cycle 1-2-3-4-1; DFS from the top node 2 goes 2->1->4->3 (increasing-id neighbour order).
    graph = consistency_graph({1: {2}, 2: {3}, 3: {4}, 4: {1}})
    desired = {1: 1, 2: 4, 3: 3, 4: 2}
    alpha = consistent_priorities(desired, graph)
    assert dfs_tree_edges(graph, 2) == [(2, 1), (1, 4), (4, 3)]
    assert alpha == {2: 4, 1: 3, 4: 2, 3: 1}


def test_two_components_are_sorted_separately() -> None:
    graph = consistency_graph({1: {2}, 3: {4}, 4: {5}})
    desired = {1: 1, 2: 5, 3: 2, 4: 3, 5: 4, 6: 6}
    alpha = consistent_priorities(desired, graph)
    assert sorted(connected_components(graph)) == [[1, 2], [3, 4, 5]]
    # each component keeps its own set of values
    assert {alpha[1], alpha[2]} == {1, 5}
    assert {alpha[3], alpha[4], alpha[5]} == {2, 3, 4}
    # roots are the component maxima (2 and 5); values decrease away from them
    assert alpha[2] > alpha[1]
    assert alpha[5] > alpha[4] > alpha[3]
    assert alpha[6] == 6  # vehicle 6 is in no graph


def test_consistent_input_is_unchanged() -> None:
    graph = consistency_graph({1: {2, 3}, 2: {3}})  # triangle
    desired = {1: 1, 2: 2, 3: 3}
    # The DFS tree from vehicle 3 is 3->1->2, so alpha_3 > alpha_1 > alpha_2 is consistent.
    consistent = {1: 2, 2: 1, 3: 3}
    assert consistent_priorities(consistent, graph) == consistent
    assert consistent_priorities(desired, graph) == consistent
    assert consistent_priorities(desired, {}) == desired
    assert consistent_priorities(desired, consistency_graph({}, nodes=[1, 2, 3])) == desired


def test_result_decreases_along_every_tree_path_for_larger_graphs() -> None:
    # A star with a tail; desired priorities in reverse of the tree order.
    graph = consistency_graph({8: {1, 2, 3}, 3: {4}, 4: {5}})
    desired = {1: 6, 2: 5, 3: 1, 4: 2, 5: 3, 8: 4}
    alpha = consistent_priorities(desired, graph)
    root = max(graph, key=lambda i: desired[i])
    assert root == 1 and alpha[1] == 6
    for parent, child in dfs_tree_edges(graph, root):
        assert alpha[parent] > alpha[child]
    assert sorted(alpha.values()) == sorted(desired.values())


def test_duplicate_desired_priorities_are_rejected() -> None:
    with pytest.raises(ValueError, match="distinct"):
        consistent_priorities({1: 2, 2: 2}, {1: {2}, 2: {1}})
