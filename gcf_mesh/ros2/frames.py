"""Frames of a ROS 2 base in a formation: pure functions of floats (no rclpy, no I/O).

A ROS 2 base reports (``nav_msgs/Odometry``) its **axle centre** in its **odometry frame**
(``odom``): a position [m] and an orientation quaternion, with its body-frame twist
``(v [m/s], omega [rad/s])``. The formation law tracks the point ``d`` [m] **ahead** of the
axle (Eq. 19) in the formation's **world frame**. Between the two:

1. :func:`yaw_of` takes the heading out of the quaternion (a planar base: the rotation about
   ``z``);
2. :func:`point_ahead` moves the axle centre ``d`` along the heading (the heading stays);
3. :func:`to_world` places the odometry frame in the world frame by its origin
   ``(X [m], Y [m], THETA [rad])``, the world pose of the odometry frame's origin
   (``robot --odom-origin``), or the one :func:`origin_for` finds so that the base is where
   the mesh admitted it.

Commands go the other way only in speeds: ``(v, omega)`` are body-frame, the same in every
frame, so a command needs no conversion (``geometry_msgs/Twist``: ``linear.x = v``,
``angular.z = omega``). :func:`axle_centre` and :func:`quaternion_of` are the inverses, for
tests and for a base that wants the world pose back.

Poses are ``(x, y, theta)`` tuples; headings come back wrapped to ``(-pi, pi]``.
"""

from __future__ import annotations

import math

__all__ = [
    "Pose",
    "axle_centre",
    "compose",
    "invert",
    "origin_for",
    "point_ahead",
    "quaternion_of",
    "to_odom",
    "to_world",
    "wrap",
    "yaw_of",
]

Pose = tuple[float, float, float]
"""``(x [m], y [m], theta [rad])``."""


def wrap(angle: float) -> float:
    """``angle`` [rad] wrapped to ``(-pi, pi]``."""
    w = math.remainder(angle, 2.0 * math.pi)  # in [-pi, pi]
    return math.pi if w <= -math.pi else w


def yaw_of(qx: float, qy: float, qz: float, qw: float) -> float:
    """The heading [rad] of a unit quaternion ``(x, y, z, w)`` (ZYX yaw), in ``(-pi, pi]``.

    Exact for a planar rotation ``(0, 0, sin(yaw/2), cos(yaw/2))``; for any other rotation
    the yaw of its ZYX decomposition. The quaternion need not be normalised (``atan2`` takes
    a common positive factor out); a zero one gives 0, so callers refuse those first.
    """
    # w^2 + x^2 - y^2 - z^2 rather than 1 - 2 (y^2 + z^2): equal for a unit quaternion, and
    # homogeneous, so a common factor cancels in atan2.
    return wrap(math.atan2(2.0 * (qw * qz + qx * qy), qw * qw + qx * qx - qy * qy - qz * qz))


def quaternion_of(yaw: float) -> tuple[float, float, float, float]:
    """The unit quaternion ``(x, y, z, w)`` of a rotation by ``yaw`` [rad] about ``z``."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def point_ahead(axle: Pose, d: float) -> Pose:
    """The point ``d`` [m] ahead of the axle centre ``axle`` along its heading (Eq. 19's
    tracked point), with the same heading."""
    x, y, theta = axle
    return x + d * math.cos(theta), y + d * math.sin(theta), wrap(theta)


def axle_centre(point: Pose, d: float) -> Pose:
    """The axle centre ``d`` [m] behind the tracked point ``point`` (inverse of
    :func:`point_ahead`)."""
    x, y, theta = point
    return x - d * math.cos(theta), y - d * math.sin(theta), wrap(theta)


def compose(a: Pose, b: Pose) -> Pose:
    """``a ⊕ b``: the pose ``b``, given in the frame whose pose is ``a``, in ``a``'s parent
    frame."""
    ax, ay, ath = a
    bx, by, bth = b
    c, s = math.cos(ath), math.sin(ath)
    return ax + c * bx - s * by, ay + s * bx + c * by, wrap(ath + bth)


def invert(a: Pose) -> Pose:
    """``⊖ a``: the parent frame's pose in the frame whose pose is ``a``
    (``compose(a, invert(a)) == (0, 0, 0)``)."""
    ax, ay, ath = a
    c, s = math.cos(ath), math.sin(ath)
    return -c * ax - s * ay, s * ax - c * ay, wrap(-ath)


def to_world(origin: Pose, odom: Pose) -> Pose:
    """A pose in the odometry frame, ``odom``, in the world frame where the odometry frame's
    origin is ``origin``."""
    return compose(origin, odom)


def to_odom(origin: Pose, world: Pose) -> Pose:
    """Inverse of :func:`to_world`: a world pose in the odometry frame."""
    return compose(invert(origin), world)


def origin_for(world: Pose, odom: Pose) -> Pose:
    """The odometry frame's origin that puts the pose ``odom`` (odometry frame) at ``world``
    (world frame): ``to_world(origin_for(world, odom), odom) == world``."""
    return compose(world, invert(odom))
