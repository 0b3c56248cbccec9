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
    "create_circle_path",
    "create_goal_path",
    "create_line_path",
    "create_waypoint_path",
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


def create_waypoint_path(
    points: Sequence[tuple[float, float]],
    m: float,
    k: float,
    k_heading: float,
    tolerance: float,
    loop: bool = False,
) -> LeaderLaw:
    """Eq. 14 on a unicycle through ``points`` [m] in turn.

    Speed ``m + k D`` with ``D`` [m] the distance to the current target point, scaled by
    ``max(cos(heading error), 0)`` so the leader turns before it drives off; turn rate
    ``k_heading * heading error``. A target is passed when ``D < tolerance``; after the last
    one the leader stops (or starts again when ``loop``). The coupling term
    ``sum a_Ni r_Ni`` of Eq. 14 is zero here: the path leader hears nobody (row 5 of Eq. 16
    is all zeros). The closure keeps which target is current, so create one per run.
    """
    if not points:
        raise ValueError("a waypoint path needs at least one point")
    targets = [(float(x), float(y)) for x, y in points]
    state = {"index": 0}

    def path(pose: PoseLike, t: float) -> tuple[float, float]:
        # At most one pass over the targets: a loop whose targets all lie within tolerance
        # of the leader would otherwise cycle for ever.
        for _ in range(len(targets) + 1):
            i = state["index"]
            if i >= len(targets):
                return 0.0, 0.0
            gx, gy = targets[i]
            dx, dy = gx - float(pose[0]), gy - float(pose[1])
            dist = math.hypot(dx, dy)
            if dist >= tolerance:
                break
            state["index"] = 0 if (loop and i + 1 == len(targets)) else i + 1
        else:
            return 0.0, 0.0
        err = math.remainder(math.atan2(dy, dx) - float(pose[2]), 2.0 * math.pi)
        return (m + k * dist) * max(math.cos(err), 0.0), k_heading * err

    return path


def create_goal_path(
    point: tuple[float, float], m: float, k: float, k_heading: float, tolerance: float
) -> LeaderLaw:
    """Eq. 14 to a single goal point: a one-point :func:`create_waypoint_path`."""
    return create_waypoint_path([point], m, k, k_heading, tolerance)
