"""The topology section's parameters and the checks of a graph at the start poses
(the ``nearest`` and ``range`` graphs, the explicit matrix's path leader)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from gcf_mesh import limits as lim
from gcf_mesh.core.graph import (
    nearest_graph,
    range_connecting_radius,
    range_graph,
    spanning_roots,
)
from gcf_mesh.errors import ScenarioError
from gcf_mesh.fields import (
    Fields,
)

if TYPE_CHECKING:
    pass
from gcf_mesh.scenario.model import Robot


def most_heard(rows: Sequence[Sequence[float]]) -> int:
    """The index of largest out-degree (column sum), ties to the lowest:
    :meth:`~gcf_mesh.core.topology.Topology.leader` of the matrix ``rows``."""
    n = len(rows)
    degrees = [sum(row[j] for row in rows) for j in range(n)]
    return max(range(n), key=degrees.__getitem__)


def read_topology_parameters(topo: Fields, mode: str, n: int) -> tuple[int | None, float | None]:
    """``topology.k`` (``nearest``: an integer, ``1 <= k < robots``) and
    ``topology.radius`` (``range``: (0, 10^6] m); each is required by its mode and refused
    by the others."""
    k: int | None = None
    radius: float | None = None
    if mode == "nearest":
        k = topo.integer("k", ge=1)
        if k >= n:
            raise topo.error(
                "k",
                f"expected an integer < the number of robots ({n}): each robot hears its k "
                f"nearest others, got {k}",
            )
    elif topo.has("k"):
        raise topo.error("k", f"is only allowed with mode: nearest (mode is {mode})")
    if mode == "range":
        radius = topo.number("radius", gt=0, le=lim.MAX_COORDINATE)
    elif topo.has("radius"):
        raise topo.error("radius", f"is only allowed with mode: range (mode is {mode})")
    return k, radius


def nearest_hears(
    points: Sequence[tuple[float, float]], k: int, lead: int, ids: Sequence[int]
) -> Callable[[int, int], bool]:
    """``hears(i, j)`` of the ``nearest`` graph, built when first asked (only a link
    override asks)."""
    rows: list[list[int]] = []

    def hears(i: int, j: int) -> bool:
        if not rows:
            rows.extend(nearest_graph(points, k, lead, ids)[0])
        return j in rows[i]

    return hears


def check_range_start(
    src: str,
    points: Sequence[tuple[float, float]],
    radius: float,
    lead: int,
    robots: Sequence[Robot],
) -> None:
    """Refuse a ``range`` graph without a spanning tree rooted at the path leader at the
    start poses: a robot the leader's information cannot reach at the start would be
    driven by nothing the leader says (README, *The model*)."""
    rows = range_graph(points, radius, lead)
    succ: list[list[int]] = [[] for _ in rows]
    for i, heard in enumerate(rows):
        for j in heard:
            succ[j].append(i)
    if lead in spanning_roots(succ):
        return
    seen = {lead}
    frontier = [lead]
    while frontier:
        frontier = [i for j in frontier for i in succ[j] if i not in seen]
        seen.update(frontier)
    lost = next(r.id for i, r in enumerate(robots) if i not in seen)
    need = range_connecting_radius(points, lead)
    raise ScenarioError(
        src,
        "topology.radius",
        f"at the start poses robot {lost} is not reached by the path leader "
        f"{robots[lead].id} within {radius:g} m (no directed spanning tree rooted at it); "
        f"expected a radius of at least {need:.6g} m, the smallest that connects the start",
    )
