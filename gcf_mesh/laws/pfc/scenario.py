"""PFC scenario files: the same robots, time, convergence, network and clock sections as GCF
scenarios (see :mod:`gcf_mesh.scenario`), and a ``pfc`` section instead of groups, leader,
topology and controller::

    pfc:
      target: [0.0, 0.0]            # m, the point the ring forms around
      target_velocity: [0.0, 0.0]   # m/s
      k_r: 1.0                      # radial gain (the reference's value)
      k_theta: 1.0                  # angular gain
      spiral: {r0: 2.0, growth: 0.5}  # R_i = r0 + growth * 2 pi i / N, gaps 2 pi / N
      max_age: 0.5                  # s, oldest pose or neighbour state a robot uses

The communication graph is the ring (each robot hears the one ahead and the one behind, in
counter-clockwise order about the target at the start), so ``network.links`` may name only
ring edges and plant links.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

from gcf_mesh import limits as lim
from gcf_mesh.errors import ScenarioError
from gcf_mesh.fields import Fields
from gcf_mesh.scenario import (
    RELATIVE_SLACK,
    ControllerSpec,
    Robot,
    RunSpec,
    read_clock,
    read_feasibility,
    read_max_age,
    read_network,
    read_run_head,
)

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

__all__ = ["PfcScenario", "parse_pfc"]


@dataclass(frozen=True, eq=False)
class PfcScenario(RunSpec):
    """A validated PFC scenario; ``order`` is the ring (robot indices, counter-clockwise
    about the target at the start), ``radii`` [m] and ``gaps`` [rad] in ring order.

    PFC runs the numpy core, so parsing one imports numpy; this module does not at import
    (a GCF robot process imports it to tell the laws apart)."""

    target: tuple[float, float]
    target_velocity: tuple[float, float]
    k_r: float
    k_theta: float
    order: NDArray[np.intp]
    radii: NDArray[np.float64]
    gaps: NDArray[np.float64]

    @cached_property
    def adjacency(self) -> NDArray[np.float64]:
        """The ring's graph (:func:`~gcf_mesh.core.pfc.ring_adjacency`), read-only."""
        from gcf_mesh.core.pfc import ring_adjacency

        a = ring_adjacency(self.order)
        a.setflags(write=False)
        return a

    def ring_position(self, robot_id: int) -> int:
        """Where robot ``robot_id`` is on the ring (an index into ``order``)."""
        import numpy as np

        return int(np.flatnonzero(self.order == self.index(robot_id))[0])

    def ring_neighbours(self, robot_id: int) -> tuple[int, int]:
        """Ids of the robots behind and ahead of ``robot_id`` (the same one on a 2-ring)."""
        p, n = self.ring_position(robot_id), len(self.robots)
        return (
            self.robots[int(self.order[(p - 1) % n])].id,
            self.robots[int(self.order[(p + 1) % n])].id,
        )

    def centre(self, t: float) -> NDArray[np.float64]:
        """The target point ``(2,)`` [m] at time ``t`` [s]."""
        import numpy as np

        return np.array(self.target) + np.array(self.target_velocity) * t


def parse_pfc(data: Any, text: str, source: str) -> PfcScenario:
    """The PFC scenario of ``data`` (the YAML ``text``, parsed)."""
    return _parse_pfc(Fields(source, "", data), text)


def _parse_pfc(top: Fields, text: str) -> PfcScenario:
    import numpy as np

    from gcf_mesh.core.pfc import ring_adjacency, ring_order, spiral_layout

    source = top.source
    head = read_run_head(top, min_d=lim.MIN_PFC_AXLE_OFFSET)
    dt, duration, robots = head.dt, head.duration, head.robots
    if len(robots) < 2:
        raise top.error("robots", "a PFC ring needs at least 2 robots")
    pfc = top.node("pfc")
    tx, ty = pfc.vector("target", 2, limit=lim.MAX_COORDINATE)
    vx, vy = pfc.vector("target_velocity", 2, [0.0, 0.0], limit=lim.MAX_SPEED)
    k_r = pfc.number("k_r", 1.0, gt=0, le=lim.MAX_GAIN)
    k_theta = pfc.number("k_theta", 1.0, gt=0, le=lim.MAX_GAIN)
    spiral = pfc.node("spiral")
    r0 = spiral.number("r0", gt=0, le=lim.MAX_COORDINATE)
    growth = spiral.number("growth", ge=0, le=lim.MAX_COORDINATE)
    spiral.done()
    max_age = read_max_age(pfc, dt)
    # The ring's outermost target point over the whole run, inside the wire's coordinates.
    reach = max(abs(tx), abs(ty)) + math.hypot(vx, vy) * duration + r0 + 2 * math.pi * growth
    if reach > lim.MAX_COORDINATE:
        raise pfc.error(
            "spiral",
            f"the ring's targets could lie {reach:.3g} m from the origin within the run "
            f"(target, its velocity over time.duration, r0 + 2 pi growth); expected at most "
            f"{lim.MAX_COORDINATE:g} m",
        )
    pfc.done()
    starts = np.array([r.pose[:2] for r in robots])
    if np.any(np.hypot(*(starts - np.array([tx, ty])).T) < 1e-9):
        raise ScenarioError(
            source, "robots", "a robot starts on the target: its angle is undefined"
        )
    order = ring_order(starts, np.array([tx, ty]))
    adjacency = ring_adjacency(order)
    ids = {r.id for r in robots}
    index = {r.id: i for i, r in enumerate(robots)}
    try:
        network = read_network(top, ids, lambda i, j: bool(adjacency[i, j] != 0), index)
    except ValueError as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError(source, "network", str(exc)) from None
    clock = read_clock(top, dt)
    feasibility = read_feasibility(top)
    top.done()
    warnings = _ring_feasible(source, robots, (vx, vy), feasibility)
    radii, gaps = spiral_layout(len(robots), r0, growth)
    return PfcScenario(
        **head.spec_fields(source, text, network, clock, feasibility),
        target=(tx, ty),
        target_velocity=(vx, vy),
        k_r=k_r,
        k_theta=k_theta,
        order=order,
        radii=radii,
        gaps=gaps,
        controller=ControllerSpec(law="pfc", max_age=max_age),
        warnings=warnings,
    )


def _ring_feasible(
    source: str,
    robots: Sequence[Robot],
    velocity: tuple[float, float],
    feasibility: str,
) -> tuple[str, ...]:
    """The ring's feasibility (README, *Scenario files*: ``feasibility``): on its circle a
    robot's target moves with the target, the ring at rest about it (the gaps settled), so
    holding it needs the target's speed and no turn; a robot slower than that is refused
    (``error``) or noted (``warn``)."""
    from gcf_mesh.core.feasibility import slot_demands

    need = slot_demands([(0.0, 0.0)], [(math.hypot(*velocity), 0.0)], 0.0)[0][0]
    slow = [r for r in robots if need > r.v_max * (1.0 + RELATIVE_SLACK)]
    if not slow:
        return ()
    worst = min(slow, key=lambda r: (r.v_max, r.id))
    message = (
        f"robot {worst.id}'s place on the ring moves with the target at {need:.3g} m/s, but "
        f"its v_max is {worst.v_max:g} m/s ({len(slow)} of {len(robots)} robots are that "
        "slow): it cannot keep its place, so the ring cannot converge"
    )
    if feasibility == "error":
        raise ScenarioError(
            source,
            "pfc.target_velocity",
            f"{message}; expected a target speed of at most {worst.v_max:g} m/s, a v_max of "
            "at least the target's speed, or `feasibility: warn` to run it anyway, saturated",
        )
    return (f"pfc.target_velocity: {message}; feasibility: warn, so it runs saturated",)
