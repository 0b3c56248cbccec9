"""What a ROS 2 base's odometry may say before a robot drives on it: pure checks (no rclpy).

A ``nav_msgs/Odometry`` message is taken apart by the rclpy end (:mod:`gcf_mesh.ros2.robot`)
into plain floats and judged here, once, as it arrives. One is **dropped and counted**, never
driven on, when it is

* ``nonfinite``: any number NaN or infinite;
* ``absurd``: a position beyond the wire's bounds (``|x|, |y| > MAX_COORDINATE``, e.g.
  1e308), a quaternion far from unit length (a zeroed one, garbage), or a speed or turn rate
  beyond the wire's (``MAX_SPEED``, ``MAX_TURN_RATE``);
* ``out_of_time``: its stamp more than ``ahead`` [s] after its arrival (a far-future stamp;
  clocks more than that apart must be synchronised), older than ``max_age`` [s] at arrival,
  or not newer than the last sample taken (a repeat, or out of order).

Times here are wall-clock seconds (Unix epoch): a header stamp is ROS time, which is the
wall clock unless the base runs on simulated time (then ``--odom-time arrival`` takes the
arrival instead, and the stamp is not judged).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from gcf_mesh.limits import MAX_COORDINATE, MAX_SPEED, MAX_TURN_RATE
from gcf_mesh.ros2.frames import Pose, yaw_of

__all__ = ["DROP_KINDS", "QUATERNION_SLACK", "OdomCounts", "OdomSample", "judge_odometry"]

QUATERNION_SLACK = 0.1
"""How far from 1 a quaternion's norm may be: drivers publish single-precision ones."""

Drop = Literal["nonfinite", "absurd", "out_of_time"]
DROP_KINDS: tuple[Drop, ...] = ("nonfinite", "absurd", "out_of_time")


@dataclass(frozen=True)
class OdomSample:
    """One accepted odometry sample: ``stamp`` [s, wall] of the measurement, ``arrival``
    [s, wall], the axle centre ``axle`` in the odometry frame (m, m, rad) and the body-frame
    twist ``v`` [m/s], ``omega`` [rad/s]."""

    stamp: float
    arrival: float
    axle: Pose
    v: float
    omega: float


@dataclass
class OdomCounts:
    """Odometry messages received and dropped (by kind, :data:`DROP_KINDS`)."""

    received: int = 0
    dropped: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DROP_KINDS, 0))

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())

    def line(self) -> str:
        """One line: ``R received, D dropped (a non-finite, b absurd, c out of time)``."""
        d = self.dropped
        return (
            f"{self.received} received, {self.dropped_total} dropped ({d['nonfinite']} "
            f"non-finite, {d['absurd']} absurd, {d['out_of_time']} out of time)"
        )


def judge_odometry(
    position: tuple[float, float],
    quaternion: tuple[float, float, float, float],
    twist: tuple[float, float],
    stamp: float | None,
    arrival: float,
    newest: float | None,
    max_age: float,
    ahead: float,
) -> OdomSample | Drop:
    """The sample an odometry message makes, or why it is dropped (module docstring).

    Parameters
    ----------
    position : (x, y)
        The axle centre in the odometry frame [m] (``pose.pose.position``).
    quaternion : (x, y, z, w)
        Its orientation (``pose.pose.orientation``).
    twist : (v, omega)
        ``twist.twist.linear.x`` [m/s] and ``twist.twist.angular.z`` [rad/s].
    stamp : float or None
        The header's stamp [s, wall]; None: take the arrival (a base on simulated time).
    arrival : float
        When it arrived [s, wall].
    newest : float or None
        The stamp of the last sample taken, if any.
    max_age, ahead : float
        How old [s] a sample may be at arrival, and how far [s] in the future.
    """
    numbers = (*position, *quaternion, *twist, arrival, *(() if stamp is None else (stamp,)))
    if not all(map(math.isfinite, numbers)):
        return "nonfinite"
    x, y = position
    norm = math.sqrt(sum(q * q for q in quaternion))
    v, omega = twist
    if (
        max(abs(x), abs(y)) > MAX_COORDINATE
        or abs(norm - 1.0) > QUATERNION_SLACK
        or abs(v) > MAX_SPEED
        or abs(omega) > MAX_TURN_RATE
    ):
        return "absurd"
    when = arrival if stamp is None else stamp
    if when > arrival + ahead or when < arrival - max_age:
        return "out_of_time"
    if newest is not None and when <= newest:
        return "out_of_time"
    return OdomSample(when, arrival, (x, y, yaw_of(*quaternion)), v, omega)
