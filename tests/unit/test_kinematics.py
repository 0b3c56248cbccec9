"""Eq. 19 kinematics: angle wrapping, rates, RK4 against closed forms, limits, shape checks.

Every expected value is computed by hand (the computation is in a comment next to it) or by
an independent closed form / textbook scheme written in this file, never by the module.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcf_mesh.core.kinematics import (
    as_inputs,
    as_poses,
    point_velocity,
    pose_rates,
    rk4_step,
    saturate,
    wrap_angle,
)

PI = math.pi


# --------------------------------------------------------------------------- wrap_angle


@pytest.mark.parametrize(
    ("angle", "expected"),
    [
        (0.0, 0.0),
        (1.0, 1.0),
        (-1.0, -1.0),
        (PI, PI),  # +pi is inside (-pi, pi]: unchanged
        (-PI, PI),  # -pi is outside: -pi + 2pi = pi
        (3 * PI, PI),  # 3pi - 2pi = pi
        (-3 * PI, PI),  # -3pi + 4pi = pi
        (5 * PI, PI),  # 5pi - 4pi = pi
        (2 * PI, 0.0),  # 2pi - 2pi = 0
        (-2 * PI, 0.0),
        (PI / 2 + 2 * PI, PI / 2),
        (-PI / 2 - 4 * PI, -PI / 2),
        (1.5 * PI, -0.5 * PI),  # 3pi/2 - 2pi = -pi/2
        (-1.5 * PI, 0.5 * PI),  # -3pi/2 + 2pi = pi/2
    ],
)
def test_wrap_angle_hand_values(angle: float, expected: float) -> None:
    assert float(wrap_angle(angle)) == pytest.approx(expected, abs=1e-12)


def test_wrap_angle_pi_stays_plus_pi_exactly() -> None:
    # The interval is half open at -pi: both +pi and -pi must come back as +pi, bit for bit.
    assert float(wrap_angle(PI)) == PI
    assert float(wrap_angle(-PI)) == PI


def test_wrap_angle_large_values() -> None:
    # 1e6 / (2 pi) = 159154.94..., so the nearest multiple is 159155 * 2pi and
    # 1e6 - 159155 * 2pi = -0.3575641670...; float error of the product is ~1e-10.
    assert float(wrap_angle(1e6)) == pytest.approx(1e6 - 159155 * 2 * PI, abs=1e-8)
    assert float(wrap_angle(-1e6)) == pytest.approx(-(1e6 - 159155 * 2 * PI), abs=1e-8)
    # 1000 pi + 0.25 -> 0.25 (1000 pi is 500 full turns); float error ~ 1000 * 4e-16.
    assert float(wrap_angle(1000 * PI + 0.25)) == pytest.approx(0.25, abs=1e-9)
    # 1001 pi + 0.25 -> -pi + 0.25 (odd multiple of pi moves to the other side).
    assert float(wrap_angle(1001 * PI + 0.25)) == pytest.approx(-PI + 0.25, abs=1e-9)


def test_wrap_angle_vectorised_range_and_congruence() -> None:
    rng = np.random.default_rng(1)
    a = rng.uniform(-50.0, 50.0, size=1000)
    w = wrap_angle(a)
    assert w.shape == a.shape
    assert np.all(w > -PI)
    assert np.all(w <= PI)
    # w differs from a by a whole number of turns.
    turns = (a - w) / (2 * PI)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)


def test_wrap_angle_just_above_pi_stays_in_half_open_interval() -> None:
    # a = pi + 1 ulp is congruent to -pi + 1 ulp, but whatever the rounding, the result
    # must lie in (-pi, pi]; exactly -pi is never allowed.
    a = np.nextafter(PI, 4.0)
    w = float(wrap_angle(a))
    assert -PI < w <= PI


# --------------------------------------------------------------------------- rates


@pytest.mark.parametrize(
    ("theta", "v", "omega", "d", "xdot", "ydot"),
    [
        # theta = pi/2: cos = 0, sin = 1 -> xdot = -d*omega, ydot = v
        (PI / 2, 1.0, 2.0, 0.01, -0.02, 1.0),
        (PI / 2, 1.0, 2.0, 0.5, -1.0, 1.0),
        # theta = 0: xdot = v, ydot = d*omega
        (0.0, 0.3, -1.0, 0.01, 0.3, -0.01),
        (0.0, 0.3, -1.0, 0.5, 0.3, -0.5),
        # theta = pi: cos = -1, sin = 0 -> xdot = -v, ydot = -d*omega
        (PI, 1.0, 2.0, 0.01, -1.0, -0.02),
        # theta = pi/4, v = sqrt2: v cos = v sin = 1; d*omega*sin = d*omega*cos = 0.5/sqrt2
        (PI / 4, math.sqrt(2), 1.0, 0.5, 1 - 0.5 / math.sqrt(2), 1 + 0.5 / math.sqrt(2)),
        # theta = -pi/2: cos = 0, sin = -1 -> xdot = d*omega, ydot = -v
        (-PI / 2, 0.7, 0.4, 0.5, 0.2, -0.7),
    ],
)
def test_pose_rates_and_point_velocity_hand_values(
    theta: float, v: float, omega: float, d: float, xdot: float, ydot: float
) -> None:
    poses = np.array([[3.0], [-2.0], [theta]])
    inputs = np.array([[v], [omega]])
    rates = pose_rates(poses, inputs, d)
    assert rates.shape == (3, 1)
    np.testing.assert_allclose(rates[:, 0], [xdot, ydot, omega], atol=1e-12)
    vel = point_velocity(theta, v, omega, d)
    np.testing.assert_allclose(vel, [xdot, ydot], atol=1e-12)


def test_pose_rates_vectorised_with_per_robot_d() -> None:
    # Robot 0: theta = pi/2, v = 1, omega = 2, d = 0.01 -> (-0.02, 1, 2)
    # Robot 1: theta = 0,    v = 2, omega = 1, d = 0.5  -> (2, 0.5, 1)
    # Robot 2: theta = pi,   v = 1, omega = 0, d = 0.5  -> (-1, 0, 0)
    poses = np.array([[0.0, 1.0, 2.0], [0.0, 1.0, 2.0], [PI / 2, 0.0, PI]])
    inputs = np.array([[1.0, 2.0, 1.0], [2.0, 1.0, 0.0]])
    d = np.array([0.01, 0.5, 0.5])
    expected = np.array([[-0.02, 2.0, -1.0], [1.0, 0.5, 0.0], [2.0, 1.0, 0.0]])
    np.testing.assert_allclose(pose_rates(poses, inputs, d), expected, atol=1e-12)
    np.testing.assert_allclose(
        point_velocity(poses[2], inputs[0], inputs[1], d), expected[:2], atol=1e-12
    )


# --------------------------------------------------------------------------- closed forms


def closed_form(
    pose0: np.ndarray, v: np.ndarray, omega: np.ndarray, d: np.ndarray, t: float
) -> np.ndarray:
    """Exact pose at time t under constant (v, omega), shape (3, N).

    The axle centre c = p - d (cos th, sin th) obeys c' = v (cos th, sin th) with
    th(t) = th0 + omega t, so for omega != 0 it runs on a circle of radius v/omega:
        c(t) = c0 + (v/omega) (sin th - sin th0, cos th0 - cos th)
    and for omega = 0 on the straight line c(t) = c0 + v t (cos th0, sin th0).
    Then p(t) = c(t) + d (cos th, sin th).
    """
    x0, y0, th0 = pose0
    th = th0 + omega * t
    cx0 = x0 - d * np.cos(th0)
    cy0 = y0 - d * np.sin(th0)
    turning = omega != 0
    w = np.where(turning, omega, 1.0)
    cx = np.where(turning, cx0 + v / w * (np.sin(th) - np.sin(th0)), cx0 + v * t * np.cos(th0))
    cy = np.where(turning, cy0 + v / w * (np.cos(th0) - np.cos(th)), cy0 + v * t * np.sin(th0))
    return np.stack((cx + d * np.cos(th), cy + d * np.sin(th), th))


def integrate(
    pose0: np.ndarray, inputs: np.ndarray, d: np.ndarray | float, dt: float, steps: int
) -> list[np.ndarray]:
    out = [pose0]
    p = pose0
    for _ in range(steps):
        p = rk4_step(p, inputs, d, dt)
        out.append(p)
    return out


def assert_pose_close(actual: np.ndarray, expected: np.ndarray, pos_tol: float) -> None:
    np.testing.assert_allclose(actual[:2], expected[:2], rtol=0, atol=pos_tol)
    # Headings: compare modulo 2 pi (rk4_step wraps, the closed form does not).
    dth = np.angle(np.exp(1j * (actual[2] - expected[2])))
    np.testing.assert_allclose(dth, 0.0, atol=1e-9)
    assert np.all(actual[2] > -PI) and np.all(actual[2] <= PI)


# RK4 error budget. The heading is linear in t, so RK4's stages sit at the exact headings
# and each step is Simpson's rule on f(t) = v cos th(t) - d omega sin th(t) (same for y).
# Simpson's error per step is dt^5/2880 * max|f''''| with |f''''| <= omega^4 (|v| + d|omega|),
# so over T = 10 s (200 steps of dt = 0.05): |err| <= T dt^4 / 2880 * omega^4 (|v| + d|omega|)
#   = 10 * 6.25e-6 / 2880 * ... = 2.17e-8 * omega^4 (|v| + d|omega|).
# For |omega| <= 1.5, |v| <= 1, d <= 0.5: 2.17e-8 * 5.06 * 1.75 = 1.9e-7 per coordinate,
# 2.7e-7 m in the plane; the 1e-6 m tolerance is above that with margin, and any real defect
# (wrong stage weights, Euler, a missing d term) would be off by >> 1e-3 m.
POS_TOL = 1e-6


@pytest.mark.parametrize("d", [0.01, 0.5])
def test_constant_inputs_follow_closed_form_circle(d: float) -> None:
    pose0 = np.array([[1.0], [-2.0], [0.3]])
    v, omega = np.array([1.0]), np.array([0.5])
    inputs = np.stack((v, omega))
    dt, steps = 0.05, 200  # 10 s
    traj = integrate(pose0, inputs, d, dt, steps)
    for k in (1, 20, 63, 100, 157, 200):
        t = k * dt
        assert_pose_close(traj[k], closed_form(pose0, v, omega, np.array([d]), t), POS_TOL)
    # The axle centre stays on the circle of radius v/omega = 2 m about
    # c0 + (v/omega)(-sin th0, cos th0) (the centre of curvature, to the left).
    c0 = pose0[:2, 0] - d * np.array([math.cos(0.3), math.sin(0.3)])
    centre = c0 + 2.0 * np.array([-math.sin(0.3), math.cos(0.3)])
    for p in traj[::25]:
        axle = p[:2, 0] - d * np.array([math.cos(p[2, 0]), math.sin(p[2, 0])])
        assert math.dist(axle, centre) == pytest.approx(2.0, abs=POS_TOL)


def test_full_turn_returns_to_start() -> None:
    # omega = 2 pi / 10 rad/s: after 10 s the robot has turned exactly once and is back
    # where it started (v = 1, radius 10/(2 pi) = 1.59 m). Bound: omega^4 = 1.56,
    # 2.17e-8 * 1.56 * (1 + 0.5 * 0.63) = 4.5e-8.
    pose0 = np.array([[0.5], [0.25], [-2.0]])
    inputs = np.array([[1.0], [2 * PI / 10]])
    traj = integrate(pose0, inputs, 0.5, 0.05, 200)
    assert_pose_close(traj[-1], pose0, POS_TOL)


def test_omega_zero_is_an_exact_straight_line() -> None:
    # omega = 0: heading fixed, p(t) = p0 + v t (cos th0, sin th0), no truncation error at
    # all (every stage has the same rate), so only round-off remains: 1e-12 m.
    th0 = 0.7
    pose0 = np.array([[1.0], [2.0], [th0]])
    inputs = np.array([[0.8], [0.0]])
    traj = integrate(pose0, inputs, 0.01, 0.05, 200)
    for k in (1, 50, 200):
        t = k * 0.05
        expected = [1.0 + 0.8 * t * math.cos(th0), 2.0 + 0.8 * t * math.sin(th0)]
        np.testing.assert_allclose(traj[k][:2, 0], expected, rtol=0, atol=1e-12)
        assert traj[k][2, 0] == pytest.approx(th0, abs=1e-15)
    # t = 10: 8 m along heading 0.7.
    np.testing.assert_allclose(
        traj[-1][:2, 0], [1.0 + 8 * math.cos(0.7), 2.0 + 8 * math.sin(0.7)], atol=1e-12
    )


def test_vectorised_batch_each_robot_matches_its_own_closed_form() -> None:
    # N = 7 robots, each with its own pose, inputs and d; |omega| <= 1.5, |v| <= 1,
    # d <= 0.5, so the error bound above (2.7e-7 m) applies to every one.
    pose0 = np.array(
        [
            [0.0, 1.0, -2.0, 3.0, 0.5, -1.5, 10.0],
            [0.0, -1.0, 2.0, 0.5, -3.0, 4.0, -10.0],
            [0.0, PI / 2, -PI / 2, PI, 3.0, -3.0, 1.0],
        ]
    )
    v = np.array([1.0, 0.5, -0.7, 0.0, 1.0, 0.3, 0.9])
    omega = np.array([0.2, -1.5, 1.0, 0.8, 0.0, -0.4, 1.2])
    d = np.array([0.01, 0.5, 0.01, 0.5, 0.2, 0.01, 0.5])
    inputs = np.stack((v, omega))
    traj = integrate(pose0, inputs, d, 0.05, 200)
    for k in (10, 77, 140, 200):
        assert_pose_close(traj[k], closed_form(pose0, v, omega, d, k * 0.05), POS_TOL)
    # Robot 3 has v = 0: it spins in place about its axle centre, which must not move.
    axle0 = pose0[:2, 3] - 0.5 * np.array([math.cos(PI), math.sin(PI)])
    th = traj[-1][2, 3]
    axle = traj[-1][:2, 3] - 0.5 * np.array([math.cos(th), math.sin(th)])
    np.testing.assert_allclose(axle, axle0, atol=1e-12)


# --------------------------------------------------------------------------- textbook RK4


def textbook_rk4(poses: np.ndarray, inputs: np.ndarray, d: np.ndarray, dt: float) -> np.ndarray:
    """The classic 4-stage scheme, y' = f(y), with f = pose_rates (Eq. 19)."""
    k1 = pose_rates(poses, inputs, d)
    k2 = pose_rates(poses + 0.5 * dt * k1, inputs, d)
    k3 = pose_rates(poses + 0.5 * dt * k2, inputs, d)
    k4 = pose_rates(poses + dt * k3, inputs, d)
    return poses + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_rk4_step_equals_textbook_rk4(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 11
    poses = np.stack(
        (
            rng.uniform(-20, 20, n),
            rng.uniform(-20, 20, n),
            rng.uniform(-PI, PI, n),
        )
    )
    inputs = np.stack((rng.uniform(-2, 2, n), rng.uniform(-3, 3, n)))
    d = rng.uniform(0.0, 1.0, n)
    dt = float(rng.uniform(0.001, 0.5))
    ours = rk4_step(poses, inputs, d, dt)
    ref = textbook_rk4(poses, inputs, d, dt)
    np.testing.assert_allclose(ours[:2], ref[:2], rtol=0, atol=1e-12)
    # The textbook heading is unwrapped; rk4_step wraps it to (-pi, pi].
    np.testing.assert_allclose(np.angle(np.exp(1j * (ours[2] - ref[2]))), 0.0, atol=1e-12)
    assert np.all(ours[2] > -PI) and np.all(ours[2] <= PI)
    # Scalar d gives the same as an array of equal entries.
    scalar_d = rk4_step(poses, inputs, 0.01, dt)
    ref_d = textbook_rk4(poses, inputs, np.full(n, 0.01), dt)
    np.testing.assert_allclose(scalar_d[:2], ref_d[:2], rtol=0, atol=1e-12)


def test_rk4_step_does_not_modify_its_input() -> None:
    poses = np.array([[1.0, 2.0], [3.0, 4.0], [0.1, 3.0]])
    before = poses.copy()
    rk4_step(poses, np.array([[1.0, 1.0], [1.0, 1.0]]), 0.01, 0.1)
    np.testing.assert_array_equal(poses, before)


def test_rk4_step_wraps_heading_across_pi() -> None:
    # theta = 3.1, omega = 1, dt = 0.1: 3.2 > pi wraps to 3.2 - 2 pi = -3.0832
    poses = np.array([[0.0], [0.0], [3.1]])
    out = rk4_step(poses, np.array([[0.0], [1.0]]), 0.01, 0.1)
    assert out[2, 0] == pytest.approx(3.2 - 2 * PI, abs=1e-12)


# --------------------------------------------------------------------------- saturate


def test_saturate_with_per_robot_limits() -> None:
    inputs = np.array([[2.0, -3.0, 0.5, -0.5], [0.5, -0.1, -1.0, 0.0]])
    v_max = np.array([1.0, 2.0, 1.0, 0.25])
    omega_max = np.array([0.2, 0.2, 0.5, 0.1])
    # v:  2 -> 1, -3 -> -2, 0.5 stays (|0.5| <= 1), -0.5 -> -0.25
    # w:  0.5 -> 0.2, -0.1 stays, -1 -> -0.5, 0 stays
    expected = np.array([[1.0, -2.0, 0.5, -0.25], [0.2, -0.1, -0.5, 0.0]])
    np.testing.assert_array_equal(saturate(inputs, v_max, omega_max), expected)


def test_saturate_with_scalar_limits() -> None:
    # Paper's leader limits: v_max = 1 m/s, omega_max = 0.2 rad/s.
    inputs = np.array([[2.0, -3.0, 0.5], [0.5, -0.1, -1.0]])
    expected = np.array([[1.0, -1.0, 0.5], [0.2, -0.1, -0.2]])
    out = saturate(inputs, 1.0, 0.2)
    np.testing.assert_array_equal(out, expected)
    assert out.shape == (2, 3)
    # Signs preserved: every clipped value has the sign of its input.
    assert np.all(np.sign(out) == np.sign(inputs))


def test_saturate_does_not_modify_its_input() -> None:
    inputs = np.array([[5.0], [5.0]])
    saturate(inputs, 1.0, 1.0)
    np.testing.assert_array_equal(inputs, [[5.0], [5.0]])


# --------------------------------------------------------------------------- shapes


def test_as_poses_accepts_3_by_n_and_returns_float() -> None:
    p = as_poses([[1, 2], [3, 4], [0, 1]])
    assert p.shape == (3, 2)
    assert p.dtype == np.float64
    assert as_poses(np.zeros((3, 0))).shape == (3, 0)


@pytest.mark.parametrize("shape", [(3,), (2, 4), (4, 3), (3, 4, 1), ()])
def test_as_poses_rejects_wrong_shapes(shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match=r"poses must have shape \(3, N\)"):
        as_poses(np.zeros(shape))


def test_as_inputs_accepts_2_by_n_and_returns_float() -> None:
    u = as_inputs([[1, 2, 3], [4, 5, 6]], 3)
    assert u.shape == (2, 3)
    assert u.dtype == np.float64


@pytest.mark.parametrize("shape", [(2, 4), (2, 2), (3, 3), (2,), (2, 3, 1), (3, 2)])
def test_as_inputs_rejects_wrong_shapes(shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match=r"inputs must have shape \(2, 3\)"):
        as_inputs(np.zeros(shape), 3)
