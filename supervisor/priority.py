"""Consistent vehicle priorities: consistency graph (4.35) and Algorithm 1 (thesis sec. 4.3.4.1).

Pure functions, no I/O. The supervisor process feeds them the latest active-constraint reports
of the agents (`Diagnostics.active` / `active_gamma`) and publishes the result.

Consistency graph (4.35): C = {I, E}, E = {(i, j) | C_gamma_ij = C_gamma_ji = 0} (the inner-loop
graph uses C_ij). With exact shared information h(x_i, x_j) = h(x_j, x_i), so C_ij = 0 exactly
when C_ji = 0; with the priority-gated QPs (4.33)-(4.34) only the lower-priority vehicle of a
pair implements the row at all. An edge is therefore added when EITHER vehicle reports the
other as active (the union of the reports), and edges are undirected.

Algorithm 1 (priority assignment), as implemented:

    alpha <- copy(alpha_d)
    for each connected component G of C with at least 2 nodes:
        root <- the node of G with the largest alpha_d (a vehicle id)
        SORTING_DFS(G, root, alpha)
    return alpha

    SORTING_DFS(G, root, alpha):   repeat a DFS from root until a pass swaps nothing
        VISIT(u): mark u; for v in sorted(neighbours(u)) not yet marked:
                      if alpha_v > alpha_u: swap(alpha_u, alpha_v)
                      VISIT(v)

The DFS tree does not depend on alpha (neighbours are visited in increasing id), so the repeated
passes are a bubble sort along the tree paths and terminate. Afterwards alpha strictly decreases
along every root -> leaf path of the DFS tree, the root keeps the component maximum and alpha
restricted to each component is a permutation of alpha_d there (priorities stay unique).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from shoal.errors import ScenarioError

ConsistencyGraph = dict[int, set[int]]  # vehicle id -> ids it shares an active barrier with


def desired_priorities(scenario: Mapping[str, Any]) -> dict[int, int]:
    """Vehicle id -> desired priority (key `priority`, default the id); must be distinct."""
    out: dict[int, int] = {}
    for i, v in enumerate(scenario["vehicles"]):
        prio = v.get("priority", v["id"])
        if isinstance(prio, bool) or not isinstance(prio, int):
            raise ScenarioError(f"vehicles[{i}].priority", f"expected an integer, got {prio!r}")
        if prio in out.values():
            raise ScenarioError(f"vehicles[{i}].priority",
                                f"priority {prio} is used twice (priorities must be distinct)")
        out[v["id"]] = prio
    return out


def consistency_graph(reports: Mapping[int, Iterable[int]],
                      nodes: Iterable[int] = ()) -> ConsistencyGraph:
    """Undirected consistency graph (4.35) from per-vehicle active-constraint reports.

    `reports[i]` holds the neighbour ids j for which vehicle i found C_ij = 0 or C_gamma_ij = 0
    (pass the union of `active` and `active_gamma`, or one of them for the graph of one loop).
    Every reporting vehicle, every reported id and every id in `nodes` is a node; self-reports
    are ignored. Edges are the union of the reports (see the module docstring).
    """
    graph: ConsistencyGraph = {int(i): set() for i in nodes}
    for i, active in reports.items():
        graph.setdefault(int(i), set())
        for j in active:
            j = int(j)
            if j == i:
                continue
            graph[int(i)].add(j)
            graph.setdefault(j, set()).add(int(i))
    return graph


def connected_components(graph: Mapping[int, Iterable[int]]) -> list[list[int]]:
    """Connected components of an undirected graph, each sorted, in order of smallest id."""
    seen: set[int] = set()
    components: list[list[int]] = []
    for start in sorted(graph):
        if start in seen:
            continue
        stack, comp = [start], []
        seen.add(start)
        while stack:
            u = stack.pop()
            comp.append(u)
            for v in graph.get(u, ()):
                if v not in seen:
                    seen.add(v)
                    stack.append(v)
        components.append(sorted(comp))
    return components


def sorting_dfs(graph: Mapping[int, Iterable[int]], root: int, alpha: dict[int, int]) -> None:
    """Sorting DFS of Algorithm 1, in place on `alpha`: repeat DFS passes from `root`, swapping
    a child's priority with its parent's when the child's is larger, until a pass swaps nothing."""
    neighbours = {u: sorted(vs) for u, vs in graph.items()}
    while True:
        swapped = False
        visited = {root}
        # iterative DFS keeping, per frame, the node and the position in its neighbour list
        stack: list[tuple[int, int]] = [(root, 0)]
        while stack:
            u, k = stack[-1]
            nbrs = neighbours.get(u, [])
            if k >= len(nbrs):
                stack.pop()
                continue
            stack[-1] = (u, k + 1)
            v = nbrs[k]
            if v in visited:
                continue
            visited.add(v)
            if alpha[v] > alpha[u]:
                alpha[u], alpha[v] = alpha[v], alpha[u]
                swapped = True
            stack.append((v, 0))
        if not swapped:
            return


def consistent_priorities(desired: Mapping[int, int],
                          graph: Mapping[int, Iterable[int]]) -> dict[int, int]:
    """Algorithm 1: consistent priorities from the desired ones `desired` (vehicle id ->
    priority, larger = higher, all distinct) and a consistency graph. Returns a new dict with
    the same keys; graph nodes without a desired priority are ignored. Raises ValueError when
    desired priorities are not distinct."""
    if len(set(desired.values())) != len(desired):
        raise ValueError(f"desired priorities must be distinct, got {dict(desired)}")
    alpha = {int(i): int(a) for i, a in desired.items()}
    known = {u: {v for v in vs if v in alpha} for u, vs in graph.items() if u in alpha}
    for comp in connected_components(known):
        if len(comp) < 2:
            continue
        root = max(comp, key=lambda i: alpha[i])
        sorting_dfs(known, root, alpha)
    return alpha
