"""Communication graphs (Sec. 2.1 and 2.3, Eq. 1-7 and 15-16).

``A[i, j] = 1`` when information flows from robot ``j`` to robot ``i`` (row ``i`` lists whom
robot ``i`` hears). In-degree is the row sum, out-degree the column sum, ``D = diag(in)`` and
``L = D - A``. The graph has a directed spanning tree exactly when some robot's information
reaches every other robot; then 0 is a simple eigenvalue of ``L`` and consensus is reached.

The graphs a scenario's ``topology.mode`` names: Eq. 15's ``grouped`` and its ungrouped
``flat`` variant (:func:`grouped_adjacency`, :func:`flat_adjacency`), and the other graphs
"without grouping": ``star`` (:func:`star_adjacency`), ``nearest``
(:func:`nearest_adjacency`) and ``range`` (:func:`range_adjacency`, the graph of one
instant: it changes as robots move). In every one the path leader hears nobody.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcf_mesh.core.graph import bfs_edges, nearest_graph, spanning_roots

__all__ = [
    "Topology",
    "flat_adjacency",
    "grouped_adjacency",
    "nearest_adjacency",
    "range_adjacency",
    "spanning_roots",
    "star_adjacency",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Topology:
    """A directed communication graph given by its adjacency matrix ``(N, N)``.

    Raises ``ValueError`` if the matrix is not square, not finite, negative, or has
    self loops.
    """

    adjacency: FloatArray

    def __post_init__(self) -> None:
        a = np.array(self.adjacency, dtype=float)
        if a.ndim != 2 or a.shape[0] != a.shape[1]:
            raise ValueError(f"adjacency must be a square matrix, got shape {a.shape}")
        if not np.all(np.isfinite(a)) or np.any(a < 0):
            raise ValueError("adjacency entries must be finite and >= 0")
        if np.any(np.diag(a) != 0):
            raise ValueError("adjacency must have no self loops (zero diagonal)")
        a.setflags(write=False)
        object.__setattr__(self, "adjacency", a)

    @classmethod
    def from_matrix(cls, matrix: ArrayLike) -> Topology:
        """Build a topology from any nested sequence or array."""
        return cls(np.asarray(matrix, dtype=float))

    @property
    def size(self) -> int:
        """Number of robots N."""
        return int(self.adjacency.shape[0])

    @property
    def in_degrees(self) -> FloatArray:
        """In-degree of each robot (Eq. 1): how many robots it hears."""
        return self.adjacency.sum(axis=1)

    @property
    def out_degrees(self) -> FloatArray:
        """Out-degree of each robot (Eq. 2): how many robots hear it."""
        return self.adjacency.sum(axis=0)

    @property
    def degree_matrix(self) -> FloatArray:
        """``D = diag(in_degrees)``."""
        return np.diag(self.in_degrees)

    @property
    def laplacian(self) -> FloatArray:
        """Graph Laplacian ``L = D - A``; its rows sum to zero."""
        return self.degree_matrix - self.adjacency

    def eigenvalues(self) -> NDArray[np.complex128]:
        """Eigenvalues of ``L``, sorted by real part then imaginary part."""
        ev = np.linalg.eigvals(self.laplacian).astype(complex)
        return ev[np.lexsort((ev.imag.round(12), ev.real.round(12)))]

    def successors(self) -> list[list[int]]:
        """For each robot ``j``, the robots that hear it (``A[i, j] > 0``), ascending: the
        graph as adjacency lists, built in one pass over the matrix's nonzero entries."""
        # Row-major over A^T: grouped by sender j, each group sorted by receiver i.
        senders, receivers = np.nonzero(self.adjacency.T)
        ends = np.cumsum(np.bincount(senders, minlength=self.size)).tolist()
        flat = receivers.tolist()
        # [0, *ends] has one start more than there are ends: zip stops at the last end.
        return [flat[a:b] for a, b in zip([0, *ends], ends, strict=False)]

    def neighbours(self, i: int) -> list[int]:
        """Indices of the robots robot ``i`` hears."""
        return [int(j) for j in np.flatnonzero(self.adjacency[i])]

    def roots(self) -> list[int]:
        """Robots whose information reaches every other robot (roots of spanning trees),
        ascending; linear in robots and edges (:func:`spanning_roots`)."""
        return spanning_roots(self.successors())

    def has_spanning_tree(self) -> bool:
        """True when the graph contains a directed spanning tree."""
        return self.size > 0 and bool(self.roots())

    def spanning_tree(self) -> list[tuple[int, int]]:
        """Edges ``(from, to)`` of a breadth-first spanning tree from the first root,
        neighbours visited in ascending order.

        Raises ``ValueError`` when the graph has no spanning tree.
        """
        succ = self.successors()
        roots = spanning_roots(succ)
        if not roots:
            raise ValueError("the graph has no directed spanning tree")
        return bfs_edges(succ, roots[0])

    def leader(self) -> int:
        """The robot of largest out-degree (the paper's choice of leader); ties go to the
        lowest index."""
        return int(np.argmax(self.out_degrees))

    def consensus_weights(self) -> FloatArray:
        """Left null vector ``p`` of ``L`` with ``sum(p) = 1`` (Eq. 11's weights).

        Raises ``ValueError`` when 0 is not a simple eigenvalue (no spanning tree).
        """
        if not self.has_spanning_tree():
            raise ValueError("consensus weights need a directed spanning tree")
        w, vl = np.linalg.eig(self.laplacian.T)
        k = int(np.argmin(np.abs(w)))
        p = np.real(vl[:, k])
        return p / p.sum()


def grouped_adjacency(
    groups: Sequence[Sequence[int]], group_leaders: Sequence[int], path_leader: int, n: int
) -> FloatArray:
    """Block-structured adjacency of Eq. 15 (Fig. 4).

    Parameters
    ----------
    groups : member indices of each group (each includes its leader).
    group_leaders : the leader index of each group, in the order of ``groups``.
    path_leader : the index of the robot that follows the leader path; it hears nobody.
    n : number of robots N.

    Every follower hears every other member of its group; a group leader also hears the
    other group leaders. The path leader hears nobody, as robot 5 does in Eq. 16, so that
    the whole formation is driven by its path.
    """
    a = np.zeros((n, n))
    # Whole blocks at once: a flat group of 1,000 robots is a million entries.
    for members in (*groups, group_leaders):
        idx = np.asarray(members, dtype=np.intp)
        a[np.ix_(idx, idx)] = 1.0
    np.fill_diagonal(a, 0.0)
    a[path_leader, :] = 0.0
    return a


def flat_adjacency(members: Sequence[int], path_leader: int, n: int) -> FloatArray:
    """The ungrouped variant of the same robots: one group, every follower hears all others."""
    return grouped_adjacency([members], [path_leader], path_leader, n)


def star_adjacency(path_leader: int, n: int) -> FloatArray:
    """The star ``(N, N)``: every follower hears only the path leader, who hears nobody
    (``a_ij = 1`` exactly when ``j`` is the path leader and ``i`` is not)."""
    a = np.zeros((n, n))
    a[:, path_leader] = 1.0
    a[path_leader, path_leader] = 0.0
    return a


def nearest_adjacency(
    points: ArrayLike, k: int, path_leader: int, keys: Sequence[int] | None = None
) -> tuple[FloatArray, list[tuple[int, int]]]:
    """The ``nearest`` graph ``(N, N)`` of robots at ``points`` ``(N, 2)`` [m] and the edges
    ``(i, j)`` (``i`` hears ``j``) added for a spanning tree rooted at ``path_leader``: every
    follower hears its ``k`` nearest robots (ties by ``keys``, default the indices), plus
    the fewest edges, each the shortest available, that let the path leader's information
    reach everyone (the rule: :func:`~gcf_mesh.core.graph.nearest_graph`, whose lists
    robot processes use; this is their matrix)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    rows, added = nearest_graph([(float(x), float(y)) for x, y in pts], k, path_leader, keys)
    a = np.zeros((len(rows), len(rows)))
    for i, heard in enumerate(rows):
        a[i, heard] = 1.0
    return a, added


def range_adjacency(
    positions: ArrayLike, radius: float, path_leader: int, heard: ArrayLike | None = None
) -> FloatArray:
    """The ``range`` graph ``(N, N)`` at one instant: robot ``i`` hears every other robot
    within ``radius`` [m] (boundary included), the path leader nobody.

    Parameters
    ----------
    positions : ``(N, 2)`` [m] where each robot knows itself to be.
    radius : [m], > 0.
    path_leader : the path leader's index (its row is empty).
    heard : where each robot knows the others to be: ``(N, 2)`` (the same for every
        receiver: the positions their last states carried) or ``(N, N, 2)`` (``heard[i, j]``
        what robot ``i`` holds for robot ``j``); default ``positions``.

    The decision is :func:`~gcf_mesh.core.graph.in_range`'s to the bit (squared distances,
    heard minus own), so the simulator and the robot processes agree on every edge.
    """
    own = np.asarray(positions, dtype=float).reshape(-1, 2)
    n = own.shape[0]
    other = own if heard is None else np.asarray(heard, dtype=float)
    if other.ndim == 2:
        other = other[None, :, :]
    dx = other[..., 0] - own[:, 0:1]
    dy = other[..., 1] - own[:, 1:2]
    a = (dx * dx + dy * dy <= radius * radius).astype(float)
    a = np.broadcast_to(a, (n, n)).copy()
    np.fill_diagonal(a, 0.0)
    a[path_leader, :] = 0.0
    return a
