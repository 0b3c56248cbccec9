"""PFC, the paper's comparison method (its reference [2]): Xu, Tao, Xu and Xie, "Practical
Formation Control for Multiple Anonymous Robots System with Unknown Nonlinear Disturbances",
Appl. Sci. 2021, 11(19), 9170 (restated in ``docs/model.md``, section 6).

Point robots on a ring (each hears the robot ahead and the robot behind, Eq. 1-2), in polar
coordinates about a target ``c``: radius ``r_i`` and polar angle ``theta_i``. Two critically
damped loops (Eq. 16 and 24/27):

    r_i''        = -k_r (r_i - R_i) - 2 sqrt(k_r) r_i'
    Delta_alpha_i = (a*_{i-} alpha+_i - a*_i alpha-_i) / (a*_{i-} + a*_i)
    theta_i''    = k_theta Delta_alpha_i + 2 sqrt(k_theta) Delta_alpha_i'

where ``alpha+_i`` is the counter-clockwise angle from robot ``i`` to the one ahead,
``alpha-_i`` from the one behind to ``i``, and ``a*`` the desired gaps (summing to 2 pi).
With its neighbours still, a robot's ``Delta_alpha_i`` obeys exactly the critically damped
``Delta_alpha'' = -k_theta Delta_alpha - 2 sqrt(k_theta) Delta_alpha'`` (the paper's Eq. 27).

Decisions where the reference leaves room:

* The desired point velocity is ``u = v_c + (r' + dt r'') e_r + r (theta' + dt theta'') e_theta``
  from the *measured* ``r'`` and ``theta'`` (no internal integrator that could wind up when
  the unicycle saturates). On our unicycles it is tracked through the off-axis point,
  ``v = cos(th) u_x + sin(th) u_y``, ``omega = (-sin(th) u_x + cos(th) u_y) / d``, then
  saturated to the same limits GCF's followers have.
* The spiral formation (Sec. 4.2, "derived from Archimedean spiral antennas"): ring gaps
  ``a*_i = 2 pi / N`` and radii on one turn of ``r = r0 + growth * phi``,
  ``R_i = r0 + growth * 2 pi i / N``, in the robots' initial counter-clockwise order.
* Formation error, comparable to GCF's ``e_f`` in metres:
  ``e_i = sqrt((r_i - R_i)^2 + (R_i Delta_alpha_i)^2)``; the same tolerance applies.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.core.kinematics import point_velocity

__all__ = [
    "PfcLaw",
    "alpha_errors",
    "create_pfc_law",
    "pfc_error",
    "polar",
    "ring_adjacency",
    "ring_order",
    "ring_point_velocity",
    "spiral_layout",
    "unicycle_inputs",
]

FloatArray = NDArray[np.float64]

PfcLaw = Callable[..., tuple[FloatArray, FloatArray]]
"""``law(r, r_dot, dalpha, dalpha_dot, radii) -> (r_ddot, theta_ddot)``, all ``(N,)``."""

TWO_PI = 2.0 * math.pi


def spiral_layout(n: int, r0: float, growth: float) -> tuple[FloatArray, FloatArray]:
    """Radii ``R`` ``(n,)`` [m] and ring gaps ``a*`` ``(n,)`` [rad] of the spiral formation."""
    if n < 2:
        raise ValueError(f"a ring needs at least 2 robots, got {n}")
    if not (r0 > 0 and growth >= 0):
        raise ValueError(f"spiral needs r0 > 0 and growth >= 0, got {r0}, {growth}")
    phi = TWO_PI * np.arange(n) / n
    return r0 + growth * phi, np.full(n, TWO_PI / n)


def polar(points: FloatArray, target: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Radius ``(N,)`` [m] and polar angle ``(N,)`` [rad] of points ``(N, 2)`` about ``target``."""
    rel = points - np.asarray(target, dtype=float).reshape(1, 2)
    return np.hypot(rel[:, 0], rel[:, 1]), np.arctan2(rel[:, 1], rel[:, 0])


def ring_order(points: FloatArray, target: FloatArray) -> NDArray[np.intp]:
    """Robot indices in counter-clockwise order about ``target`` (the ring, Definition 1)."""
    _, theta = polar(points, target)
    return np.argsort(theta, kind="stable").astype(np.intp)


def ring_adjacency(order: NDArray[np.intp]) -> FloatArray:
    """Adjacency ``(N, N)`` of the ring ``order``: each robot hears the one ahead and the
    one behind (``A[i, j] = 1`` when ``i`` hears ``j``)."""
    n = len(order)
    a = np.zeros((n, n))
    for p, i in enumerate(order):
        a[i, order[(p + 1) % n]] = 1.0
        a[i, order[(p - 1) % n]] = 1.0
    return a


def alpha_errors(
    theta: FloatArray, theta_dot: FloatArray, gaps: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``Delta_alpha`` (Eq. 23), its rate, and ``alpha+``, for robots in ring order.

    ``theta``, ``theta_dot`` ``(N,)`` polar angles [rad] and rates [rad/s]; ``gaps`` ``(N,)``
    the desired ``a*`` (robot ``i`` to robot ``i + 1``).
    """
    ahead = np.roll(theta, -1)
    alpha_plus = np.mod(ahead - theta, TWO_PI)
    alpha_minus = np.roll(alpha_plus, 1)
    gap_behind = np.roll(gaps, 1)
    s = gap_behind + gaps
    rate_plus = np.roll(theta_dot, -1) - theta_dot
    rate_minus = np.roll(rate_plus, 1)
    dalpha = (gap_behind * alpha_plus - gaps * alpha_minus) / s
    dalpha_dot = (gap_behind * rate_plus - gaps * rate_minus) / s
    return dalpha, dalpha_dot, alpha_plus


def create_pfc_law(k_r: float, k_theta: float) -> PfcLaw:
    """The two critically damped loops with gains ``k_r``, ``k_theta`` > 0 (paper: 1, 1)."""
    for name, value in (("k_r", k_r), ("k_theta", k_theta)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"gain {name} must be a finite number > 0, got {value}")
    c_r, c_t = 2.0 * math.sqrt(k_r), 2.0 * math.sqrt(k_theta)

    def law(
        r: FloatArray,
        r_dot: FloatArray,
        dalpha: FloatArray,
        dalpha_dot: FloatArray,
        radii: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        return -k_r * (r - radii) - c_r * r_dot, k_theta * dalpha + c_t * dalpha_dot

    return law


def unicycle_inputs(heading: FloatArray, u: FloatArray, d: float) -> FloatArray:
    """Inputs ``(2, N)`` whose off-axis point moves at ``u`` ``(N, 2)`` (before saturation)."""
    if d <= 0:
        raise ValueError("tracking a point velocity needs an axle offset d > 0")
    c, s = np.cos(heading), np.sin(heading)
    return np.vstack((c * u[:, 0] + s * u[:, 1], (-s * u[:, 0] + c * u[:, 1]) / d))


def pfc_error(r: FloatArray, radii: FloatArray, dalpha: FloatArray) -> FloatArray:
    """``e_i = sqrt((r_i - R_i)^2 + (R_i Delta_alpha_i)^2)`` [m], ``(N,)``."""
    return np.hypot(r - radii, radii * dalpha)


def ring_point_velocity(
    law: PfcLaw,
    poses: FloatArray,
    inputs: FloatArray,
    centre: FloatArray,
    centre_velocity: FloatArray,
    radii: FloatArray,
    gaps: FloatArray,
    d: float,
    dt: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """One PFC control step for robots in ring order: the desired point velocity ``u``
    ``(N, 2)`` [m/s], the radii ``r`` ``(N,)`` [m] and ``Delta_alpha`` ``(N,)`` [rad].

    ``poses`` ``(3, N)`` and the ``inputs`` ``(2, N)`` being applied give the measured polar
    rates of the off-axis points; ``centre`` ``(2,)`` moves at ``centre_velocity``. Robot
    ``i``'s result depends only on robots ``i - 1``, ``i``, ``i + 1`` (its ring neighbours),
    so a robot process computes its own with the 3-robot ring (behind, self, ahead).
    """
    r, theta = polar(poses[:2].T, centre)
    vel = point_velocity(poses[2], inputs[0], inputs[1], d).T - centre_velocity
    e_r = np.column_stack((np.cos(theta), np.sin(theta)))
    e_t = np.column_stack((-np.sin(theta), np.cos(theta)))
    r_dot = (vel * e_r).sum(axis=1)
    theta_dot = (vel * e_t).sum(axis=1) / np.maximum(r, 1e-9)
    dalpha, dalpha_dot, _ = alpha_errors(theta, theta_dot, gaps)
    r_dd, th_dd = law(r, r_dot, dalpha, dalpha_dot, radii)
    u = (
        centre_velocity
        + (r_dot + dt * r_dd)[:, None] * e_r
        + (r * (theta_dot + dt * th_dd))[:, None] * e_t
    )
    return u, r, dalpha
