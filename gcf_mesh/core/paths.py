"""The path leader's laws (Eq. 14): scalar functions of one pose, without numpy.

They live apart from :mod:`gcf_mesh.core.control` (which re-exports them) because a robot
process runs them as they are and must not import numpy for them (see README, *What a
robot's tick costs*); the simulator calls the same functions with a ``(3,)`` array.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Union

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

__all__ = [
    "LeaderLaw",
    "PoseLike",
    "WaypointLaw",
    "create_circle_path",
    "create_goal_path",
    "create_line_path",
    "create_waypoint_path",
    "path_index",
]

PoseLike = Union[Sequence[float], "NDArray[np.float64]"]
"""A pose ``(x [m], y [m], theta [rad])``: a tuple (a robot process) or a ``(3,)`` array
(the simulator)."""

LeaderLaw = Callable[[PoseLike, float], tuple[float, float]]
"""``path(pose, t [s]) -> (v [m/s], omega [rad/s])``, unsaturated."""


def create_circle_path(v: float, omega: float) -> LeaderLaw:
    """Constant ``v`` [m/s] and ``omega`` [rad/s]: a circle of radius ``v / omega``."""

    def path(pose: PoseLike, t: float) -> tuple[float, float]:
        return v, omega

    return path


def create_line_path(v: float) -> LeaderLaw:
    """Straight ahead at ``v`` [m/s]."""
    return create_circle_path(v, 0.0)


class WaypointLaw:
    """Eq. 14 on a unicycle through ``points`` [m] in turn (see :func:`create_waypoint_path`).

    ``index`` is the path's state: the target point now (``len(points)``: the last one was
    passed and the leader stops). It is what a path leader publishes
    (:attr:`~gcf_mesh.messages.RobotState.path_index`), so that a successor continues the
    same path from there (path-leader failover, ``docs/model.md``).
    """

    def __init__(
        self,
        points: Sequence[tuple[float, float]],
        m: float,
        k: float,
        k_heading: float,
        tolerance: float,
        loop: bool = False,
        index: int = 0,
    ) -> None:
        if not points:
            raise ValueError("a waypoint path needs at least one point")
        self.targets = [(float(x), float(y)) for x, y in points]
        self.m, self.k, self.k_heading, self.tolerance, self.loop = m, k, k_heading, tolerance, loop
        # A state from elsewhere (a former leader's) is taken inside the path's range.
        self.index = min(max(int(index), 0), len(self.targets))
        if loop and self.index == len(self.targets):
            self.index = 0

    def __call__(self, pose: PoseLike, t: float) -> tuple[float, float]:
        targets, tolerance = self.targets, self.tolerance
        # At most one pass over the targets: a loop whose targets all lie within tolerance
        # of the leader would otherwise cycle for ever.
        for _ in range(len(targets) + 1):
            i = self.index
            if i >= len(targets):
                return 0.0, 0.0
            gx, gy = targets[i]
            dx, dy = gx - float(pose[0]), gy - float(pose[1])
            dist = math.hypot(dx, dy)
            if dist >= tolerance:
                break
            self.index = 0 if (self.loop and i + 1 == len(targets)) else i + 1
        else:
            return 0.0, 0.0
        err = math.remainder(math.atan2(dy, dx) - float(pose[2]), 2.0 * math.pi)
        return (self.m + self.k * dist) * max(math.cos(err), 0.0), self.k_heading * err


def create_waypoint_path(
    points: Sequence[tuple[float, float]],
    m: float,
    k: float,
    k_heading: float,
    tolerance: float,
    loop: bool = False,
    index: int = 0,
) -> LeaderLaw:
    """Eq. 14 on a unicycle through ``points`` [m] in turn, from target ``index`` on.

    Speed ``m + k D`` with ``D`` [m] the distance to the current target point, scaled by
    ``max(cos(heading error), 0)`` so the leader turns before it drives off; turn rate
    ``k_heading * heading error``. A target is passed when ``D < tolerance``; after the last
    one the leader stops (or starts again when ``loop``). The coupling term
    ``sum a_Ni r_Ni`` of Eq. 14 is zero here: the path leader hears nobody (row 5 of Eq. 16
    is all zeros). The law keeps which target is current (:class:`WaypointLaw`), so create
    one per run.
    """
    return WaypointLaw(points, m, k, k_heading, tolerance, loop, index)


def path_index(path: LeaderLaw) -> int:
    """A path law's state as a path leader publishes it: a waypoint law's current target
    (:attr:`WaypointLaw.index`); 0 for a law without state (a circle or a line depends on
    nothing but its own constants: whoever drives it continues it from where it is)."""
    return path.index if isinstance(path, WaypointLaw) else 0


def create_goal_path(
    point: tuple[float, float],
    m: float,
    k: float,
    k_heading: float,
    tolerance: float,
    index: int = 0,
) -> LeaderLaw:
    """Eq. 14 to a single goal point: a one-point :func:`create_waypoint_path` (``index``
    1: the goal was reached)."""
    return create_waypoint_path([point], m, k, k_heading, tolerance, index=index)
