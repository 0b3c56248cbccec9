"""What the laws of the leader-follower formation task (GCF, Kanayama, l-psi) run in a
robot process, shared: the path leader's law (Eq. 14) from the scenario's ``leader.path``
and its tick, and the controller every such law's robot is (:class:`FormationController`:
the leader's branch, the limits, the slot; a law writes its followers' tick). Plain Python
(a robot process imports this and must not need numpy); the measurement they share is
:mod:`gcf_mesh.laws.slots`.

The in-process simulators and every robot process build the path law here, so both run the
same mathematics from the same file.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import TypeVar

from gcf_mesh.core import scalar
from gcf_mesh.core.paths import (
    LeaderLaw,
    create_circle_path,
    create_line_path,
    create_waypoint_path,
)
from gcf_mesh.core.paths import path_index as path_law_index
from gcf_mesh.laws.base import Controller, Inputs, Pose, Tick
from gcf_mesh.messages import RobotState
from gcf_mesh.scenario import CirclePath, GoalPath, LinePath, RunSpec, Scenario, WaypointPath

__all__ = ["FormationController", "build_leader_law", "leader_of", "path_leader_tick"]

C = TypeVar("C", bound="FormationController")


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


class FormationController(ABC):
    """One robot of a formation law, in plain floats: the path leader follows its path
    (:func:`path_leader_tick`), every other robot runs the law's :meth:`follower_tick`.

    Attributes: ``slot`` (its slot in the formation frame [m]), ``is_leader``, ``v_max``
    [m/s] and ``w_max`` [rad/s] (its limits, which its command is clipped to), ``d`` (the
    scenario's look-ahead [m]) and ``path`` (the path law, used by the path leader)."""

    def __init__(self, s: Scenario, robot_id: int, path: LeaderLaw | None = None) -> None:
        x, y = s.slots[robot_id]
        self.slot = (float(x), float(y))
        self.is_leader = robot_id == s.path_leader
        robot = s.robots[s.index(robot_id)]
        self.v_max, self.w_max = float(robot.v_max), float(robot.omega_max)
        self.d = float(s.d)
        # A path law may keep state (waypoints): one that is running is carried over.
        self.path = path if path is not None else build_leader_law(s)

    @property
    def path_index(self) -> int:
        """The path law's state this robot publishes (:func:`~gcf_mesh.core.paths.
        path_index`; 0 for a follower)."""
        return path_law_index(self.path) if self.is_leader else 0

    def tick(
        self, pose: Pose, applied: Inputs, fresh: Sequence[RobotState], now: float
    ) -> Tick | None:
        if self.is_leader:
            return path_leader_tick(self.path, pose, now, self.v_max, self.w_max)
        return self.follower_tick(pose, fresh, now)

    @abstractmethod
    def follower_tick(self, pose: Pose, fresh: Sequence[RobotState], now: float) -> Tick | None:
        """A follower's command, frame and reference from ``fresh`` states at ``now`` [s];
        None when it cannot act (it brakes)."""

    @classmethod
    def for_robot(cls: type[C], s: RunSpec, robot_id: int, previous: Controller | None) -> C:
        """Robot ``robot_id``'s controller (``previous``: the one it replaces when the
        membership changes). A running path law carries on; a successor (a follower before)
        builds its own from the scenario's ``path_index``: where the lost leader left it."""
        if not isinstance(s, Scenario):
            raise TypeError(f"a {cls.__name__} needs a formation scenario")
        path = previous.path if isinstance(previous, cls) and previous.is_leader else None
        return cls(s, robot_id, path)
