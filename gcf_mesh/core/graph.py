"""The communication graph as lists, in plain Python: the spanning-tree search of
:class:`~gcf_mesh.core.topology.Topology`, and whom one robot hears (Eq. 15's graphs, the
``star``, ``nearest`` and ``range`` variants), which a robot process needs without building
(or importing numpy for) the whole matrix. The matrices of
:mod:`~gcf_mesh.core.topology` are built from these lists or held to them by unit tests.
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence

__all__ = [
    "grouped_neighbours",
    "in_range",
    "nearest_graph",
    "range_connecting_radius",
    "range_graph",
    "spanning_roots",
    "star_neighbours",
]

Point = tuple[float, float]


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


def star_neighbours(path_leader: int, i: int) -> list[int]:
    """Whom robot ``i`` hears in the star: the path leader, or nobody if it is the path
    leader."""
    return [] if i == path_leader else [path_leader]


def in_range(ax: float, ay: float, bx: float, by: float, radius: float) -> bool:
    """True when the point ``(bx, by)`` lies within ``radius`` of ``(ax, ay)`` [m], the
    boundary included. Squared distances, so that the numpy twin
    (:func:`~gcf_mesh.core.topology.range_adjacency`) takes the same decision to the bit:
    a robot process and the simulator then agree on who hears whom at every tick."""
    dx, dy = bx - ax, by - ay
    return dx * dx + dy * dy <= radius * radius


def _d2(points: Sequence[Point], i: int, j: int) -> float:
    dx, dy = points[j][0] - points[i][0], points[j][1] - points[i][1]
    return dx * dx + dy * dy


def nearest_graph(
    points: Sequence[Point], k: int, root: int, keys: Sequence[int] | None = None
) -> tuple[list[list[int]], list[tuple[int, int]]]:
    """The ``nearest`` graph: whom each robot hears (ascending indices) and the edges added
    so that ``root``'s information reaches every robot.

    Parameters
    ----------
    points : ``(x, y)`` [m] of each robot (its start position).
    k : how many robots each robot hears, its ``k`` nearest (``1 <= k < len(points)``).
    root : the path leader's index; it hears nobody (its row is empty).
    keys : what breaks ties of distance (robot ids); default the indices.

    Returns
    -------
    rows : ``rows[i]`` the indices robot ``i`` hears, ascending.
    added : the edges ``(i, j)`` (``i`` hears ``j``) added to the k-nearest graph, in the
        order they were added.

    Every robot but the root hears its ``k`` nearest others (squared distance, ties to the
    lower key). Then, while some robot is not reached from the root: the robots that need
    an edge are those of the *source components* of the unreached part (strongly connected
    sets of unreached robots that no other unreached robot is heard by); each source needs
    at least one new edge and one edge into it reaches all it feeds, so adding exactly one
    per source adds the fewest edges. Of all robots in a source, the one nearest to a robot
    the root reaches hears that robot (ties: the lower key of the hearer, then of the one
    heard); this repeats, from the graph so grown, until the root reaches everyone.
    """
    n = len(points)
    if not 0 <= root < n:
        raise ValueError(f"root {root} is not a robot index of {n}")
    if n > 1 and not 1 <= k < n:
        raise ValueError(f"k must be in [1, {n - 1}], got {k}")
    key = list(keys) if keys is not None else list(range(n))
    rows: list[list[int]] = []
    for i in range(n):
        if i == root:
            rows.append([])
            continue
        near = heapq.nsmallest(k, ((_d2(points, i, j), key[j], j) for j in range(n) if j != i))
        rows.append(sorted(j for _, _, j in near))
    succ: list[list[int]] = [[] for _ in range(n)]
    for i, heard in enumerate(rows):
        for j in heard:
            succ[j].append(i)
    reached = _reach(succ, [root], set())
    # For every robot not reached: its nearest reached robot (squared distance, key, index),
    # brought up to date as the reached set grows (each robot joins it once).
    best: dict[int, tuple[float, int, int]] = {}
    fresh = list(reached)
    added: list[tuple[int, int]] = []
    while len(reached) < n:
        for u in range(n):
            if u in reached:
                continue
            for j in fresh:
                c = (_d2(points, u, j), key[j], j)
                if u not in best or c < best[u]:
                    best[u] = c
        sources = _source_members(succ, rows, reached)
        i = min(sources, key=lambda u: (best[u][0], key[u], best[u][1]))
        j = best[i][2]
        rows[i] = sorted([*rows[i], j])
        succ[j].append(i)
        added.append((i, j))
        fresh = sorted(_reach(succ, [i], reached))
        reached.update(fresh)
    return rows, added


def _reach(succ: Sequence[Sequence[int]], starts: Sequence[int], known: set[int]) -> set[int]:
    """The nodes reached from ``starts`` (themselves included) not in ``known``."""
    seen = {s for s in starts if s not in known}
    frontier = list(seen)
    while frontier:
        nxt = [v for u in frontier for v in succ[u] if v not in seen and v not in known]
        seen.update(nxt)
        frontier = list(dict.fromkeys(nxt))
    return seen


def _source_members(
    succ: Sequence[Sequence[int]], rows: Sequence[Sequence[int]], reached: set[int]
) -> list[int]:
    """The robots of the source components of the graph's unreached part (Kosaraju: a
    depth-first finishing order over the unreached robots, then components over the
    reversed edges in reverse finishing order), ascending. ``rows[i]`` lists whom ``i``
    hears, i.e. its predecessors."""
    n = len(succ)
    order: list[int] = []
    seen = set(reached)
    for start in range(n):
        if start in seen:
            continue
        seen.add(start)
        stack = [(start, iter(succ[start]))]
        while stack:
            node, it = stack[-1]
            for nxt in it:
                if nxt not in seen:
                    seen.add(nxt)
                    stack.append((nxt, iter(succ[nxt])))
                    break
            else:
                stack.pop()
                order.append(node)
    comp: dict[int, int] = {}
    for start in reversed(order):
        if start in comp:
            continue
        c = start  # a component is named by the node it was found from
        comp[start] = c
        frontier = [start]
        while frontier:
            more = [p for v in frontier for p in rows[v] if p not in reached and p not in comp]
            for p in more:
                comp[p] = c
            frontier = list(dict.fromkeys(more))
    fed = {comp[v] for v in comp for p in rows[v] if p in comp and comp[p] != comp[v]}
    return sorted(v for v in comp if comp[v] not in fed)


def range_graph(points: Sequence[Point], radius: float, root: int) -> list[list[int]]:
    """The ``range`` graph of robots at ``points`` [m]: ``rows[i]`` the indices robot ``i``
    hears, ascending, every other robot within ``radius`` [m] (:func:`in_range`); the path
    leader ``root`` hears nobody."""
    return [
        []
        if i == root
        else [j for j, (bx, by) in enumerate(points) if j != i and in_range(ax, ay, bx, by, radius)]
        for i, (ax, ay) in enumerate(points)
    ]


def range_connecting_radius(points: Sequence[Point], root: int) -> float:
    """The smallest radius [m] at which the ``range`` graph of robots at ``points`` has a
    spanning tree rooted at ``root``: followers hear each other both ways within the
    radius, so this is the longest edge of a minimum spanning tree of the positions (Prim,
    quadratic in robots)."""
    n = len(points)
    dist = [_d2(points, root, j) for j in range(n)]
    done = [False] * n
    done[root] = True
    longest = 0.0
    for _ in range(n - 1):
        u = min((j for j in range(n) if not done[j]), key=dist.__getitem__)
        longest = max(longest, dist[u])
        done[u] = True
        for j in range(n):
            if not done[j]:
                dist[j] = min(dist[j], _d2(points, u, j))
    return longest**0.5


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
