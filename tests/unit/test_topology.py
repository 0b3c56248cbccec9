"""Communication graphs (Eq. 1-7, 15-16): degrees, Laplacian, spanning trees, grouping.

Convention under test: A[i, j] = 1 when robot i hears robot j (information j -> i).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcf_mesh.core.topology import Topology, flat_adjacency, grouped_adjacency, spanning_roots

# Eq. 16: row i lists whom robot i hears; robot 5 (index 4) hears nobody.
EQ16 = [
    [0, 1, 1, 1, 1],
    [0, 0, 0, 0, 1],
    [0, 0, 0, 1, 1],
    [0, 0, 1, 0, 1],
    [0, 0, 0, 0, 0],
]

# Eq. 3's 6-node example.
EQ3 = [
    [0, 0, 0, 0, 0, 0],
    [1, 0, 0, 0, 0, 1],
    [1, 1, 0, 0, 0, 0],
    [0, 1, 0, 0, 0, 0],
    [0, 0, 1, 0, 0, 0],
    [0, 0, 0, 1, 1, 0],
]


def reaches_all(edges: list[tuple[int, int]], root: int, n: int) -> bool:
    seen = {root}
    frontier = [root]
    while frontier:
        u = frontier.pop()
        for a, b in edges:
            if a == u and b not in seen:
                seen.add(b)
                frontier.append(b)
    return len(seen) == n


# --------------------------------------------------------------------------- Eq. 16


def test_eq16_degrees() -> None:
    t = Topology.from_matrix(EQ16)
    assert t.size == 5
    # Row sums: 4, 1, 2, 2, 0.
    np.testing.assert_array_equal(t.in_degrees, [4, 1, 2, 2, 0])
    # Column sums: col 0 = 0; col 1 = row 0 only = 1; col 2 = rows 0, 3 = 2;
    # col 3 = rows 0, 2 = 2; col 4 = rows 0..3 = 4.
    np.testing.assert_array_equal(t.out_degrees, [0, 1, 2, 2, 4])


def test_eq16_degree_matrix_and_laplacian_exact() -> None:
    t = Topology.from_matrix(EQ16)
    np.testing.assert_array_equal(t.degree_matrix, np.diag([4.0, 1.0, 2.0, 2.0, 0.0]))
    # L = D - A, written out by hand.
    expected_l = np.array(
        [
            [4, -1, -1, -1, -1],
            [0, 1, 0, 0, -1],
            [0, 0, 2, -1, -1],
            [0, 0, -1, 2, -1],
            [0, 0, 0, 0, 0],
        ],
        dtype=float,
    )
    np.testing.assert_array_equal(t.laplacian, expected_l)
    np.testing.assert_array_equal(t.laplacian.sum(axis=1), np.zeros(5))


def test_eq16_leader_roots_and_spanning_tree() -> None:
    t = Topology.from_matrix(EQ16)
    assert t.leader() == 4  # robot 5, out-degree 4
    assert t.has_spanning_tree()
    # Robot 5 is heard (directly) by 0..3. Nobody else reaches 4 (it hears nobody).
    assert t.roots() == [4]
    edges = t.spanning_tree()
    assert len(edges) == 4  # a tree on 5 nodes has 4 edges
    # 4 reaches every robot directly, so a breadth-first tree is the star out of 4.
    assert all(u == 4 for u, _ in edges)
    assert sorted(v for _, v in edges) == [0, 1, 2, 3]
    # Every tree edge u -> v is a real information flow: v hears u, A[v, u] = 1.
    assert all(EQ16[v][u] == 1 for u, v in edges)
    assert t.neighbours(0) == [1, 2, 3, 4]
    assert t.neighbours(4) == []


def test_eq16_eigenvalues() -> None:
    # Order the nodes (0 | 1 | 2, 3 | 4): L is then block upper triangular, since
    # node 0 is heard by nobody (column 0 zero off the diagonal), node 1 hears only 4,
    # nodes 2, 3 hear each other and 4, and node 4 hears nobody (row 4 zero). The
    # eigenvalues are those of the diagonal blocks: [4], [1], [[2, -1], [-1, 2]] and [0].
    # The 2x2 block has trace 4 and determinant 3: lambda^2 - 4 lambda + 3 = 0 -> 1, 3.
    # So spec(L) = {0, 1, 1, 3, 4}.
    ev = Topology.from_matrix(EQ16).eigenvalues()
    assert ev.shape == (5,)
    np.testing.assert_allclose(ev.real, [0, 1, 1, 3, 4], atol=1e-9)
    np.testing.assert_allclose(ev.imag, 0, atol=1e-9)


def test_eq16_consensus_weights_all_on_leader() -> None:
    # Row 4 of L is zero, so e_4^T L = 0: p = e_4 (sum 1). 0 is simple (spanning tree),
    # so p is unique: the consensus value is robot 5's initial state.
    p = Topology.from_matrix(EQ16).consensus_weights()
    np.testing.assert_allclose(p, [0, 0, 0, 0, 1], atol=1e-12)


# --------------------------------------------------------------------------- Eq. 3


def test_eq3_example_degree_matrix_and_laplacian() -> None:
    t = Topology.from_matrix(EQ3)
    # Row sums: 0, 2, 2, 1, 1, 2.
    np.testing.assert_array_equal(t.degree_matrix, np.diag([0.0, 2, 2, 1, 1, 2]))
    expected_l = np.array(
        [
            [0, 0, 0, 0, 0, 0],
            [-1, 2, 0, 0, 0, -1],
            [-1, -1, 2, 0, 0, 0],
            [0, -1, 0, 1, 0, 0],
            [0, 0, -1, 0, 1, 0],
            [0, 0, 0, -1, -1, 2],
        ],
        dtype=float,
    )
    np.testing.assert_array_equal(t.laplacian, expected_l)
    np.testing.assert_array_equal(t.laplacian @ np.ones(6), np.zeros(6))
    # Column sums: col 0: rows 1, 2 -> 2; col 1: rows 2, 3 -> 2; col 2: row 4 -> 1;
    # col 3: row 5 -> 1; col 4: row 5 -> 1; col 5: row 1 -> 1.
    np.testing.assert_array_equal(t.out_degrees, [2, 2, 1, 1, 1, 1])
    assert t.leader() == 0  # tie 0/1 at out-degree 2 goes to the lowest index


def test_eq3_example_spanning_tree_rooted_at_0() -> None:
    # Flows: 0 -> 1, 0 -> 2, 1 -> 2, 1 -> 3, 2 -> 4, 3 -> 5, 4 -> 5, 5 -> 1.
    # From 0: {1, 2} then {3, 4} then {5}: 0 reaches all. Nobody reaches 0 (row 0 zero).
    t = Topology.from_matrix(EQ3)
    assert t.roots() == [0]
    edges = t.spanning_tree()
    assert len(edges) == 5
    assert all(EQ3[v][u] == 1 for u, v in edges)
    assert sorted(v for _, v in edges) == [1, 2, 3, 4, 5]
    assert reaches_all(edges, 0, 6)
    # Row 0 of L is zero -> p = e_0.
    np.testing.assert_allclose(t.consensus_weights(), [1, 0, 0, 0, 0, 0], atol=1e-12)


# --------------------------------------------------------------------------- spanning trees


def test_two_disconnected_pairs_have_no_spanning_tree() -> None:
    # 0 <-> 1 and 2 <-> 3, no link between the pairs.
    a = [[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 0]]
    t = Topology.from_matrix(a)
    assert not t.has_spanning_tree()
    assert t.roots() == []
    with pytest.raises(ValueError, match="spanning tree"):
        t.spanning_tree()
    with pytest.raises(ValueError, match="spanning tree"):
        t.consensus_weights()
    # L has the eigenvalue 0 twice (one per pair): [[1, -1], [-1, 1]] has spectrum {0, 2}.
    np.testing.assert_allclose(t.eigenvalues().real, [0, 0, 2, 2], atol=1e-12)


def test_two_robots_hearing_nobody_means_no_root() -> None:
    # Robots 0 and 1 hear nobody; 2 hears both. 0 cannot reach 1 and 1 cannot reach 0,
    # and a root must reach both, so there is no spanning tree.
    a = [[0, 0, 0], [0, 0, 0], [1, 1, 0]]
    t = Topology.from_matrix(a)
    assert not t.has_spanning_tree()
    assert t.roots() == []
    with pytest.raises(ValueError, match="no directed spanning tree"):
        t.spanning_tree()


def test_directed_ring_every_node_is_a_root() -> None:
    # i hears i - 1 (mod 5): 0 -> 1 -> 2 -> 3 -> 4 -> 0.
    n = 5
    a = np.zeros((n, n))
    for i in range(n):
        a[i, (i - 1) % n] = 1
    t = Topology(a)
    assert t.has_spanning_tree()
    assert t.roots() == [0, 1, 2, 3, 4]
    # Tree from the first root 0 is the path 0 -> 1 -> 2 -> 3 -> 4.
    assert t.spanning_tree() == [(0, 1), (1, 2), (2, 3), (3, 4)]
    # L is circulant; e^T L = 0 for the all-ones row vector (column sums 1 - 1 = 0):
    # p = 1/5 each.
    np.testing.assert_allclose(t.consensus_weights(), np.full(n, 0.2), atol=1e-12)
    # Eigenvalues of a directed ring: 1 - exp(-2 pi i k / 5), k = 0..4.
    ev = t.eigenvalues()
    expected = [
        1 - complex(math.cos(2 * math.pi * k / n), -math.sin(2 * math.pi * k / n)) for k in range(n)
    ]
    np.testing.assert_allclose(sorted(ev.real), sorted(e.real for e in expected), atol=1e-9)
    np.testing.assert_allclose(sorted(ev.imag), sorted(e.imag for e in expected), atol=1e-9)


def test_single_robot_and_empty_graph() -> None:
    one = Topology.from_matrix([[0]])
    assert one.has_spanning_tree()
    assert one.roots() == [0]
    assert one.spanning_tree() == []
    empty = Topology(np.zeros((0, 0)))
    assert empty.size == 0
    assert not empty.has_spanning_tree()


def test_adjacency_is_read_only_copy() -> None:
    src = np.array(EQ16, dtype=float)
    t = Topology(src)
    src[0, 1] = 0.0  # mutating the source must not change the topology
    assert t.adjacency[0, 1] == 1.0
    with pytest.raises(ValueError):
        t.adjacency[0, 1] = 5.0


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("matrix", "match"),
    [
        (np.zeros((2, 3)), "square"),
        (np.zeros(4), "square"),
        (np.zeros((2, 2, 2)), "square"),
        ([[0, -1], [1, 0]], "finite and >= 0"),
        ([[0, math.nan], [1, 0]], "finite and >= 0"),
        ([[0, math.inf], [1, 0]], "finite and >= 0"),
        ([[1, 0], [1, 0]], "self loops"),
        ([[0, 1, 0], [1, 0.5, 0], [0, 1, 0]], "self loops"),
    ],
)
def test_constructor_rejects_bad_matrices(matrix: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Topology(np.asarray(matrix, dtype=float))
    with pytest.raises(ValueError, match=match):
        Topology.from_matrix(matrix)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- grouping

GROUPS = [[0, 1, 2], [3, 4, 5], [6, 7, 8]]
LEADERS = [0, 3, 6]


def test_grouped_adjacency_three_groups_of_three() -> None:
    a = grouped_adjacency(GROUPS, LEADERS, 0, 9)
    assert a.shape == (9, 9)
    hears = {i: set(np.flatnonzero(a[i]).tolist()) for i in range(9)}
    # Followers hear exactly their group mates.
    assert hears[1] == {0, 2}
    assert hears[2] == {0, 1}
    assert hears[4] == {3, 5}
    assert hears[5] == {3, 4}
    assert hears[7] == {6, 8}
    assert hears[8] == {6, 7}
    # Group leaders hear their group plus the other group leaders.
    assert hears[3] == {4, 5, 0, 6}
    assert hears[6] == {7, 8, 0, 3}
    # The path leader hears nobody.
    assert hears[0] == set()
    np.testing.assert_array_equal(a[0], np.zeros(9))
    # Entries are 0/1.
    assert set(np.unique(a).tolist()) <= {0.0, 1.0}


def test_grouped_adjacency_has_spanning_tree_rooted_at_path_leader() -> None:
    # 0 -> {1, 2, 3, 6}, 3 -> {4, 5}, 6 -> {7, 8}: 0 reaches all 9. 0 hears nobody, so
    # nobody else reaches 0 and 0 is the only root.
    t = Topology(grouped_adjacency(GROUPS, LEADERS, 0, 9))
    assert t.has_spanning_tree()
    assert t.roots() == [0]
    edges = t.spanning_tree()
    assert len(edges) == 8
    assert reaches_all(edges, 0, 9)
    # Max in-degree 4 (the group leaders 3 and 6), bounded by group size + leaders - 2.
    assert t.in_degrees.max() == 4
    np.testing.assert_allclose(t.consensus_weights(), np.eye(9)[0], atol=1e-12)


def test_flat_adjacency_every_follower_hears_all_others() -> None:
    n = 9
    a = flat_adjacency(list(range(n)), 0, n)
    np.testing.assert_array_equal(a[0], np.zeros(n))
    for i in range(1, n):
        assert a[i].sum() == n - 1
        assert a[i, i] == 0
    t = Topology(a)
    assert t.roots() == [0]
    # The flat leader-follower graph loads each follower with N - 1 = 8 links, twice the
    # grouped graph's worst case of 4.
    assert t.in_degrees.max() == 8


def test_flat_adjacency_with_leader_not_at_zero() -> None:
    a = flat_adjacency([0, 1, 2, 3], 2, 4)
    np.testing.assert_array_equal(a[2], np.zeros(4))
    expected = np.ones((4, 4)) - np.eye(4)
    expected[2] = 0
    np.testing.assert_array_equal(a, expected)
    assert Topology(a).roots() == [2]


# --------------------------------------------------------------------------- linear time


def _brute_roots(a: np.ndarray) -> list[int]:
    """Every node's own breadth-first search (the quadratic definition)."""
    n = a.shape[0]
    out = []
    for root in range(n):
        seen, frontier = {root}, [root]
        while frontier:
            frontier = [i for j in frontier for i in np.flatnonzero(a[:, j]) if i not in seen]
            seen.update(frontier)
        if len(seen) == n:
            out.append(root)
    return out


def test_roots_equal_the_definition_on_random_graphs() -> None:
    rng = np.random.default_rng(10)
    for _ in range(400):
        n = int(rng.integers(1, 12))
        a = (rng.random((n, n)) < rng.uniform(0.05, 0.6)).astype(float)
        np.fill_diagonal(a, 0.0)
        t = Topology(a)
        assert t.roots() == _brute_roots(a)
        if t.roots():
            edges = t.spanning_tree()
            assert len(edges) == n - 1 and reaches_all(edges, t.roots()[0], n)
            assert all(a[v, u] > 0 for u, v in edges)


def test_grouped_adjacency_equals_its_definition() -> None:
    rng = np.random.default_rng(11)
    for _ in range(50):
        n = int(rng.integers(2, 30))
        order = rng.permutation(n).tolist()
        cuts = sorted(rng.choice(np.arange(1, n), size=min(3, n - 1), replace=False).tolist())
        groups = [g for g in np.split(np.array(order), cuts) if len(g)]
        leaders = [int(g[0]) for g in groups]
        expected = np.zeros((n, n))
        for members in [*groups, leaders]:
            for i in members:
                for j in members:
                    if i != j:
                        expected[i, j] = 1.0
        expected[leaders[0], :] = 0.0
        np.testing.assert_array_equal(
            grouped_adjacency([g.tolist() for g in groups], leaders, leaders[0], n), expected
        )


N_LARGE = 200_000


@pytest.mark.timeout(120)
def test_spanning_roots_are_linear_in_the_graph() -> None:
    """200,000 robots: a per-node search (the old check, N^2: 4 * 10^10 steps, hours)
    could not finish under the timeout; the linear one takes about a second per graph."""
    chain = [[j + 1] for j in range(N_LARGE - 1)] + [[]]  # 0 -> 1 -> ... -> N-1
    assert spanning_roots(chain) == [0]
    ring = [[(j + 1) % N_LARGE] for j in range(N_LARGE)]  # every node is a root
    assert spanning_roots(ring) == list(range(N_LARGE))
    # Grouped as Eq. 15 (followers hearing only their leader, to keep it small): the path
    # leader 0 hears nobody; 400 group leaders hear each other and their 499 followers.
    size = 500
    leaders = list(range(0, N_LARGE, size))
    succ: list[list[int]] = [[] for _ in range(N_LARGE)]
    for g in leaders:
        succ[g] += [h for h in leaders if h not in (g, 0)] + list(range(g + 1, g + size))
        for f in range(g + 1, g + size):
            if g != 0:
                succ[f].append(g)
    assert spanning_roots(succ) == [0]
    split = [*chain[: N_LARGE // 2 - 1], [], *chain[N_LARGE // 2 :]]  # two halves: no root
    assert spanning_roots(split) == []


def test_a_scenario_of_the_most_robots_validates() -> None:
    """MAX_ROBOTS in one flat group (10^6 edges) loads, its spanning tree checked."""
    from gcf_mesh.generate import generated_scenario
    from gcf_mesh.limits import MAX_ROBOTS

    s = generated_scenario(MAX_ROBOTS, group_size=MAX_ROBOTS, duration=1.0, mode="flat")
    assert len(s.robots) == MAX_ROBOTS and s.topology.roots() == [s.index(s.path_leader)]
