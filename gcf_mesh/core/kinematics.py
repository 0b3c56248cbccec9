"""Nonholonomic kinematics of the off-axis point (Eq. 19), integration and input limits.

The tracked point ``(x, y)`` lies a distance ``d`` [m] ahead of the wheel-axle centre, so

    x' = v cos(theta) - d omega sin(theta)
    y' = v sin(theta) + d omega cos(theta)
    theta' = omega

Poses are ``(3, N)`` arrays, inputs ``(2, N)`` arrays (see :mod:`gcf_mesh.core`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "as_inputs",
    "as_poses",
    "point_velocity",
    "pose_rates",
    "rk4_step",
    "saturate",
    "wrap_angle",
]

FloatArray = NDArray[np.float64]


def wrap_angle(angle: ArrayLike) -> FloatArray:
    """Wrap angles [rad] to the interval (-pi, pi]."""
    a = np.asarray(angle, dtype=float)
    # pi - mod(pi - a, 2 pi) lies in (-pi, pi] and keeps +pi as +pi, except that mod can
    # round a tiny negative argument up to 2 pi; fold that one case back.
    w = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    return np.where(w <= -np.pi, w + 2.0 * np.pi, w)


def as_poses(poses: ArrayLike) -> FloatArray:
    """Return ``poses`` as a float ``(3, N)`` array, raising ``ValueError`` on another shape."""
    p = np.asarray(poses, dtype=float)
    if p.ndim != 2 or p.shape[0] != 3:
        raise ValueError(f"poses must have shape (3, N), got {p.shape}")
    return p


def as_inputs(inputs: ArrayLike, n: int) -> FloatArray:
    """Return ``inputs`` as a float ``(2, n)`` array, raising ``ValueError`` on another shape."""
    u = np.asarray(inputs, dtype=float)
    if u.shape != (2, n):
        raise ValueError(f"inputs must have shape (2, {n}), got {u.shape}")
    return u


def point_velocity(theta: ArrayLike, v: ArrayLike, omega: ArrayLike, d: ArrayLike) -> FloatArray:
    """Velocity ``(2, N)`` [m/s] of the off-axis point for inputs ``v``, ``omega``."""
    th = np.asarray(theta, dtype=float)
    c, s = np.cos(th), np.sin(th)
    dw = np.multiply(d, omega)
    out = np.empty((2, *c.shape))
    out[0] = v * c - dw * s
    out[1] = v * s + dw * c
    return out


def pose_rates(poses: FloatArray, inputs: FloatArray, d: FloatArray | float) -> FloatArray:
    """Right-hand side of Eq. 19: ``(3, N)`` pose derivatives for ``(2, N)`` inputs."""
    out = np.empty_like(poses)
    out[:2] = point_velocity(poses[2], inputs[0], inputs[1], d)
    out[2] = inputs[1]
    return out


def rk4_step(poses: FloatArray, inputs: FloatArray, d: FloatArray | float, dt: float) -> FloatArray:
    """Advance ``poses`` by ``dt`` [s] with classic fixed-step RK4, inputs held constant.

    Eq. 19's right-hand side depends on the heading alone and the heading rate is the
    constant ``omega``, so RK4's two midpoint stages coincide (``k2 == k3``) and its stages
    sit at the exact headings ``theta + omega * dt * (0, 1/2, 1)``: the step is evaluated
    that way, three rate evaluations instead of four, with the same result as the textbook
    scheme (a unit test checks both against each other and against the closed-form arc).
    Headings are wrapped to (-pi, pi] on return.
    """
    v, omega = inputs[0], inputs[1]
    theta = poses[2]
    stages = theta + _RK4_STAGES * (dt * omega)  # (3, N) headings at 0, dt/2, dt
    c, s = np.cos(stages), np.sin(stages)
    dw = np.multiply(d, omega)
    out = np.empty_like(poses)
    out[0] = poses[0] + (dt / 6.0) * (_RK4_WEIGHTS @ (v * c - dw * s))
    out[1] = poses[1] + (dt / 6.0) * (_RK4_WEIGHTS @ (v * s + dw * c))
    out[2] = wrap_angle(stages[2])
    return out


_RK4_STAGES = np.array([[0.0], [0.5], [1.0]])
_RK4_WEIGHTS = np.array([1.0, 4.0, 1.0])


def saturate(inputs: FloatArray, v_max: ArrayLike, omega_max: ArrayLike) -> FloatArray:
    """Clip each robot's ``v`` to ``[-v_max, v_max]`` and ``omega`` to ``[-omega_max, omega_max]``.

    ``v_max`` [m/s] and ``omega_max`` [rad/s] are scalars or length-N arrays.
    """
    vm = np.asarray(v_max, dtype=float)
    wm = np.asarray(omega_max, dtype=float)
    return np.stack((np.clip(inputs[0], -vm, vm), np.clip(inputs[1], -wm, wm)))
