"""The frames of a ROS 2 base (``gcf_mesh.ros2.frames``) and the checks its odometry passes
before a robot drives on it (``gcf_mesh.ros2.odometry``): pure functions, no rclpy."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcf_mesh.core.scalar import rk4_pose
from gcf_mesh.ros2.frames import (
    axle_centre,
    compose,
    invert,
    origin_for,
    point_ahead,
    quaternion_of,
    to_odom,
    to_world,
    wrap,
    yaw_of,
)
from gcf_mesh.ros2.odometry import OdomCounts, OdomSample, judge_odometry

angles = st.floats(-20.0, 20.0)
coords = st.floats(-1e3, 1e3)
poses = st.tuples(coords, coords, angles)


def _same(a: tuple[float, float, float], b: tuple[float, float, float], tol: float = 1e-9) -> bool:
    return (
        abs(a[0] - b[0]) <= tol
        and abs(a[1] - b[1]) <= tol
        and abs(math.remainder(a[2] - b[2], 2 * math.pi)) <= tol
    )


@given(angles)
def test_wrap_is_in_minus_pi_to_pi(angle: float) -> None:
    w = wrap(angle)
    assert -math.pi < w <= math.pi
    assert math.remainder(w - angle, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_wrap_keeps_pi_and_folds_minus_pi() -> None:
    assert wrap(math.pi) == math.pi and wrap(-math.pi) == math.pi and wrap(0.0) == 0.0


@given(angles)
def test_yaw_and_quaternion_are_inverses(yaw: float) -> None:
    q = quaternion_of(yaw)
    assert math.hypot(*q) == pytest.approx(1.0)
    assert math.remainder(yaw_of(*q) - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    # Scaled (an unnormalised quaternion, as single-precision drivers send) and negated (the
    # same rotation): the same yaw.
    assert yaw_of(*(2 * c for c in q)) == pytest.approx(yaw_of(*q), abs=1e-9)
    assert math.remainder(yaw_of(*(-c for c in q)) - yaw, 2 * math.pi) == pytest.approx(
        0.0, abs=1e-9
    )


def test_yaw_of_known_quaternions() -> None:
    assert yaw_of(0, 0, 0, 1) == 0.0
    assert yaw_of(0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)) == pytest.approx(math.pi / 2)
    assert yaw_of(0, 0, 1, 0) == pytest.approx(math.pi)


@given(poses, st.floats(0.0, 1.0))
def test_point_ahead_and_axle_centre_are_inverses(
    axle: tuple[float, float, float], d: float
) -> None:
    p = point_ahead(axle, d)
    assert math.hypot(p[0] - axle[0], p[1] - axle[1]) == pytest.approx(d, abs=1e-9)
    assert _same(axle_centre(p, d), axle)


def test_point_ahead_lies_along_the_heading() -> None:
    assert point_ahead((1.0, 2.0, math.pi / 2), 0.5) == pytest.approx((1.0, 2.5, math.pi / 2))


@given(poses, poses)
def test_to_world_and_to_odom_are_inverses(
    origin: tuple[float, float, float], odom: tuple[float, float, float]
) -> None:
    world = to_world(origin, odom)
    assert _same(to_odom(origin, world), odom, 1e-6)
    assert _same(compose(origin, invert(origin)), (0.0, 0.0, 0.0), 1e-6)


@given(poses, poses)
def test_origin_for_puts_the_odometry_pose_where_asked(
    world: tuple[float, float, float], odom: tuple[float, float, float]
) -> None:
    assert _same(to_world(origin_for(world, odom), odom), world, 1e-6)


def test_to_world_rotates_then_translates() -> None:
    assert to_world((10.0, 0.0, math.pi / 2), (1.0, 0.0, 0.0)) == pytest.approx(
        (10.0, 1.0, math.pi / 2)
    )


@given(poses, poses, st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(0.0, 0.5))
def test_moving_in_the_odometry_frame_is_moving_in_the_world(
    origin: tuple[float, float, float],
    start: tuple[float, float, float],
    v: float,
    w: float,
    d: float,
) -> None:
    """Eq. 19 of the point ahead commutes with the frames: an axle centre that drives
    (v, omega) in the odometry frame puts its point ahead, in the world, where Eq. 19's RK4
    of the world's point ahead puts it (the law's model of the body holds in any frame)."""
    h = 0.05
    # The axle centre's own exact arc (a unicycle), in the odometry frame.
    x, y, th = start
    if abs(w) > 1e-9:
        moved = (
            x + v / w * (math.sin(th + w * h) - math.sin(th)),
            y - v / w * (math.cos(th + w * h) - math.cos(th)),
            th + w * h,
        )
    else:
        moved = (x + v * h * math.cos(th), y + v * h * math.sin(th), th)
    after = to_world(origin, point_ahead(moved, d))
    before = to_world(origin, point_ahead(start, d))
    predicted = rk4_pose(*before, v, w, d, h)
    assert _same(after, predicted, 1e-6)


# --- odometry ---------------------------------------------------------------------------------

GOOD = {
    "position": (1.0, 2.0),
    "quaternion": quaternion_of(0.5),
    "twist": (0.2, 0.1),
    "stamp": 100.0,
    "arrival": 100.01,
    "newest": 99.9,
    "max_age": 0.5,
    "ahead": 0.5,
}


def _judge(**changes: object) -> object:
    return judge_odometry(**{**GOOD, **changes})  # type: ignore[arg-type]


def test_good_odometry_makes_a_sample_of_the_axle_centre() -> None:
    sample = _judge()
    assert isinstance(sample, OdomSample)
    assert sample.axle == pytest.approx((1.0, 2.0, 0.5))
    assert (sample.stamp, sample.arrival, sample.v, sample.omega) == (100.0, 100.01, 0.2, 0.1)


@pytest.mark.parametrize(
    ("changes", "kind"),
    [
        ({"position": (math.nan, 2.0)}, "nonfinite"),
        ({"twist": (math.inf, 0.0)}, "nonfinite"),
        ({"quaternion": (0.0, 0.0, math.nan, 1.0)}, "nonfinite"),
        ({"stamp": math.nan}, "nonfinite"),
        ({"position": (1e308, 2.0)}, "absurd"),
        ({"position": (0.0, -2e6)}, "absurd"),
        ({"quaternion": (0.0, 0.0, 0.0, 0.0)}, "absurd"),
        ({"quaternion": (0.0, 0.0, 0.0, 2.0)}, "absurd"),
        ({"twist": (1e9, 0.0)}, "absurd"),
        ({"twist": (0.0, -1e9)}, "absurd"),
        ({"stamp": 100.0 + 86400.0}, "out_of_time"),
        ({"stamp": 100.01 - 0.6}, "out_of_time"),
        ({"newest": 100.0}, "out_of_time"),  # a repeat
        ({"newest": 100.5}, "out_of_time"),  # out of order
    ],
)
def test_bad_odometry_is_dropped_by_kind(changes: dict[str, object], kind: str) -> None:
    assert _judge(**changes) == kind


def test_a_base_on_simulated_time_takes_the_arrival() -> None:
    sample = _judge(stamp=None)
    assert isinstance(sample, OdomSample) and sample.stamp == 100.01


def test_counts_read_in_one_line() -> None:
    c = OdomCounts(received=9)
    c.dropped["nonfinite"] += 2
    c.dropped["out_of_time"] += 1
    assert c.line() == "9 received, 3 dropped (2 non-finite, 0 absurd, 1 out of time)"
