"""Turn a scenario's controller and path sections into the core's law functions.

The in-process simulator and every robot process build their laws here, so both run the
same mathematics from the same file. The numpy tracking laws are imported only when built
(the simulator's); a robot process builds its path law, which is plain Python, and the
scalar tracking law of :mod:`gcf_mesh.nodes.controllers`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from gcf_mesh.core.paths import (
    LeaderLaw,
    create_circle_path,
    create_line_path,
    create_waypoint_path,
)
from gcf_mesh.scenario import CirclePath, GoalPath, LinePath, Scenario, WaypointPath

if TYPE_CHECKING:
    from gcf_mesh.core.control import TrackingLaw

__all__ = ["build_leader_law", "build_tracking_law"]


def build_tracking_law(scenario: Scenario) -> TrackingLaw:
    """The followers' tracking law (GCF Eq. 28 or Kanayama) with the scenario's gains."""
    from gcf_mesh.core.control import create_gcf_law, create_kanayama_law

    c = scenario.controller
    if c.law == "gcf":
        return create_gcf_law(c.k_x, c.k_y, c.k_theta, c.k_a, c.k_b, scenario.d)
    return create_kanayama_law(c.k_x, c.k_y, c.k_theta)


def build_leader_law(scenario: Scenario) -> LeaderLaw:
    """A fresh path law for the path leader (waypoint laws keep state: one per run)."""
    p = scenario.path
    if isinstance(p, CirclePath):
        return create_circle_path(p.v, p.omega)
    if isinstance(p, LinePath):
        return create_line_path(p.v)
    if isinstance(p, GoalPath):
        return create_waypoint_path([p.point], p.m, p.k, p.k_heading, p.tolerance)
    if not isinstance(p, WaypointPath):
        raise TypeError(f"unknown leader path {p!r}")
    return create_waypoint_path(list(p.points), p.m, p.k, p.k_heading, p.tolerance, p.loop)
