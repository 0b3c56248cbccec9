"""What the laws of the leader-follower formation task (GCF, Kanayama, l-psi) run in a
robot process, shared: the path leader's law (Eq. 14) from the scenario's ``leader.path``
and its tick. Plain Python (a robot process imports this and must not need numpy); the
measurement they share is :mod:`gcf_mesh.laws.slots`.

The in-process simulators and every robot process build the path law here, so both run the
same mathematics from the same file.
"""

from __future__ import annotations

from gcf_mesh.core import scalar
from gcf_mesh.core.paths import (
    LeaderLaw,
    create_circle_path,
    create_line_path,
    create_waypoint_path,
)
from gcf_mesh.laws.base import Pose, Tick
from gcf_mesh.scenario import CirclePath, GoalPath, LinePath, Scenario, WaypointPath

__all__ = ["build_leader_law", "leader_of", "path_leader_tick"]


def build_leader_law(scenario: Scenario) -> LeaderLaw:
    """A fresh path law for the path leader (waypoint laws keep state: one per run), from
    the scenario's :attr:`~gcf_mesh.scenario.Scenario.path_index` on (0 but after a
    failover: where the lost leader was on the path)."""
    p, index = scenario.path, scenario.path_index
    if isinstance(p, CirclePath):
        return create_circle_path(p.v, p.omega)
    if isinstance(p, LinePath):
        return create_line_path(p.v)
    if isinstance(p, GoalPath):
        return create_waypoint_path([p.point], p.m, p.k, p.k_heading, p.tolerance, index=index)
    if not isinstance(p, WaypointPath):
        raise TypeError(f"unknown leader path {p!r}")
    return create_waypoint_path(
        list(p.points), p.m, p.k, p.k_heading, p.tolerance, p.loop, index=index
    )


def leader_of(s: Scenario, robot_id: int) -> int:
    """The robot ``robot_id`` follows: its group leader, or the path leader for a group
    leader (the path leader follows its path)."""
    leader = s.group_of(robot_id).leader
    return s.path_leader if leader == robot_id else leader


def path_leader_tick(path: LeaderLaw, pose: Pose, now: float, v_max: float, w_max: float) -> Tick:
    """The path leader's tick in a robot process: its path law (Eq. 14), saturated; it
    publishes its own heading and command as the formation frame, its position as its
    reference."""
    v, w = path(pose, now)
    u = (scalar.clip(float(v), v_max), scalar.clip(float(w), w_max))
    return u, (pose[2], u[0], u[1]), (pose[0], pose[1])
