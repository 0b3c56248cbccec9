"""The communication graph as lists, in plain Python: the spanning-tree search of
:class:`~gcf_mesh.core.topology.Topology`, and whom one robot hears under Eq. 15, which a
robot process needs without building (or importing numpy for) the whole matrix.
:func:`~gcf_mesh.core.topology.grouped_adjacency` stays the reference; a unit test holds
:func:`grouped_neighbours` to its rows.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["grouped_neighbours", "spanning_roots"]


def grouped_neighbours(
    groups: Sequence[Sequence[int]], group_leaders: Sequence[int], path_leader: int, i: int
) -> list[int]:
    """The indices robot ``i`` hears, ascending, in the graph of
    :func:`~gcf_mesh.core.topology.grouped_adjacency` with the same arguments (row ``i`` of
    that matrix): every other member of a group it is in, every other group leader if it is
    one, nobody if it is the path leader."""
    if i == path_leader:
        return []
    heard: set[int] = set()
    for members in (*groups, group_leaders):
        if i in members:
            heard.update(members)
    heard.discard(i)
    return sorted(heard)


def spanning_roots(successors: Sequence[Sequence[int]]) -> list[int]:
    """The roots of a directed graph's spanning trees (the nodes that reach every node),
    ascending, in time linear in nodes and edges.

    ``successors[j]`` lists the nodes ``j``'s information reaches directly (``j -> i``).
    The last node a depth-first search over the whole graph finishes lies in a source
    component of the graph's condensation; if that node reaches everything, the roots are
    exactly the nodes that reach it (found by one search over the reversed edges); if not,
    no node reaches everything.
    """
    n = len(successors)
    if n == 0:
        return []
    candidate = _last_finished(successors)
    if len(bfs_edges(successors, candidate)) != n - 1:
        return []
    predecessors: list[list[int]] = [[] for _ in range(n)]
    for j, targets in enumerate(successors):
        for i in targets:
            predecessors[i].append(j)
    reach = {candidate}
    frontier = [candidate]
    while frontier:
        nxt = [j for i in frontier for j in predecessors[i] if j not in reach]
        reach.update(nxt)
        frontier = nxt
    return sorted(reach)


def _last_finished(successors: Sequence[Sequence[int]]) -> int:
    """The node a depth-first search over every node finishes last (iterative: a chain of
    10^5 robots must not hit Python's recursion limit)."""
    n = len(successors)
    seen = [False] * n
    last = 0
    for start in range(n):
        if seen[start]:
            continue
        seen[start] = True
        stack = [(start, iter(successors[start]))]
        while stack:
            node, it = stack[-1]
            for nxt in it:
                if not seen[nxt]:
                    seen[nxt] = True
                    stack.append((nxt, iter(successors[nxt])))
                    break
            else:
                stack.pop()
                last = node
    return last


def bfs_edges(successors: Sequence[Sequence[int]], root: int) -> list[tuple[int, int]]:
    """Edges ``(from, to)`` of the breadth-first tree from ``root``, in visiting order."""
    seen = {root}
    edges: list[tuple[int, int]] = []
    frontier = [root]
    while frontier:
        nxt = []
        for j in frontier:
            for i in successors[j]:
                if i not in seen:
                    seen.add(i)
                    edges.append((j, i))
                    nxt.append(i)
        frontier = nxt
    return edges
