"""Turn a scenario's controller and path sections into the core's law functions.

The in-process simulator and every robot process build their laws here, so both run the
same mathematics from the same file.
"""

from __future__ import annotations

from gcf_mesh.core.control import (
    LeaderLaw,
    TrackingLaw,
    create_circle_path,
    create_gcf_law,
    create_kanayama_law,
    create_line_path,
    create_waypoint_path,
)
from gcf_mesh.scenario import CirclePath, GoalPath, LinePath, Scenario, WaypointPath

__all__ = ["build_leader_law", "build_tracking_law"]


def build_tracking_law(scenario: Scenario) -> TrackingLaw:
    """The followers' tracking law (GCF Eq. 28 or Kanayama) with the scenario's gains."""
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
