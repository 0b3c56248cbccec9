"""Separation-bearing ("l-psi") leader following of Desai, Ostrowski and Kumar (2001).

A follower keeps a separation ``l`` [m] and a bearing ``psi`` [rad] to its leader,
measured from the leader's *axle centre* to the follower's off-axis point (the point ``d``
ahead of its axle that this project's poses describe, Eq. 19), with ``psi`` in the leader's
frame::

    P_F = p_L + l e(theta_L + psi),      gamma = theta_L + psi - theta_F

Their kinematics (``docs/model.md``, section 7, derives them)::

    l'   = v_F cos gamma + d omega_F sin gamma - v_L cos psi
    psi' = (v_L sin psi - v_F sin gamma + d omega_F cos gamma - l omega_L) / l

Input-output linearisation asks for ``l' = a1 (l_d - l)`` and ``psi' = a2 (psi_d - psi)``;
the system is linear in ``(v_F, omega_F)`` with determinant ``d``, so (``d > 0``)::

    rho     = a1 (l_d - l) + v_L cos psi
    sigma   = a2 l (psi_d - psi) - v_L sin psi + l omega_L
    v_F     = rho cos gamma - sigma sin gamma
    omega_F = (rho sin gamma + sigma cos gamma) / d

which is Desai's controller without its division by ``cos gamma``. ``psi_d - psi`` is
wrapped to (-pi, pi], so a follower never turns the long way round its leader.

The desired ``(l_d, psi_d)`` come from the same slots as GCF's (:mod:`gcf_mesh.core.formations`):
a follower whose slot is ``s`` ahead-left of its leader's point in the leader's frame wants
its point at ``P_L + R(theta_L) s``, which is ``p_L + R(theta_L) (s + (d, 0))``
(:func:`slot_separation_bearing`). Unlike GCF, the slot turns with the *leader's body*
heading, not with a rigid formation frame: on a curve a follower's target differs from the
rigid formation's by the leader's heading relative to the formation, which the true-slot
``e_f`` of :mod:`gcf_mesh.core.metrics` measures as it is.

Shapes: poses ``(3, N)``, inputs ``(2, N)``, everything else ``(N,)`` (one entry per
leader-follower pair); angles in radians, lengths in metres.
:func:`gcf_mesh.core.scalar.lpsi_inputs` is one pair's inputs in plain floats (a robot
process's fast path), equal to :func:`lpsi_inputs` to rounding (a unit test holds it to
1e-12).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcf_mesh.core.kinematics import wrap_angle
from gcf_mesh.core.scalar import MIN_SEPARATION

__all__ = [
    "lpsi_inputs",
    "lpsi_rates",
    "lpsi_value",
    "separation_bearing",
    "slot_separation_bearing",
]

FloatArray = NDArray[np.float64]


def separation_bearing(
    leader: ArrayLike, follower: ArrayLike, d: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(l, psi, gamma)`` ``(N,)`` of each follower pose to its leader's pose (both
    ``(3, N)``, off-axis points as the plant publishes them)."""
    lead = np.asarray(leader, dtype=float)
    fol = np.asarray(follower, dtype=float)
    th_l = lead[2]
    dx = fol[0] - (lead[0] - d * np.cos(th_l))
    dy = fol[1] - (lead[1] - d * np.sin(th_l))
    psi = wrap_angle(np.arctan2(dy, dx) - th_l)
    gamma = wrap_angle(th_l + psi - fol[2])
    return np.hypot(dx, dy), psi, gamma


def slot_separation_bearing(slots: ArrayLike, d: float) -> tuple[FloatArray, FloatArray]:
    """``(l_d, psi_d)`` ``(N,)`` of followers whose slots ``(N, 2)`` [m] are relative to their
    leader's point in the leader's frame (x ahead, y left)."""
    s = np.asarray(slots, dtype=float).reshape(-1, 2)
    return np.hypot(s[:, 0] + d, s[:, 1]), np.arctan2(s[:, 1], s[:, 0] + d)


def lpsi_inputs(
    leader: ArrayLike,
    leader_inputs: ArrayLike,
    follower: ArrayLike,
    l_d: ArrayLike,
    psi_d: ArrayLike,
    a1: float,
    a2: float,
    d: float,
) -> FloatArray:
    """Follower inputs ``(2, N)`` ``(v, omega)`` (unsaturated) that make ``l`` and ``psi``
    obey ``l' = a1 (l_d - l)``, ``psi' = a2 (psi_d - psi)`` given the leader's inputs."""
    if d <= 0.0:
        raise ValueError(f"l-psi needs the off-axis distance d > 0, got {d}")
    u_l = np.asarray(leader_inputs, dtype=float)
    v_l, w_l = u_l[0], u_l[1]
    sep, psi, gamma = separation_bearing(leader, follower, d)
    bearing_error = np.where(sep > MIN_SEPARATION, wrap_angle(np.asarray(psi_d) - psi), 0.0)
    rho = a1 * (np.asarray(l_d) - sep) + v_l * np.cos(psi)
    sigma = a2 * sep * bearing_error - v_l * np.sin(psi) + sep * w_l
    c, s = np.cos(gamma), np.sin(gamma)
    return np.vstack((rho * c - sigma * s, (rho * s + sigma * c) / d))


def lpsi_rates(
    leader: ArrayLike,
    leader_inputs: ArrayLike,
    follower: ArrayLike,
    follower_inputs: ArrayLike,
    d: float,
) -> tuple[FloatArray, FloatArray]:
    """``(l', psi')`` ``(N,)`` of the pairs under the given inputs (the kinematics above):
    what a test checks the controller against, and a reader of the law can inspect."""
    u_l = np.asarray(leader_inputs, dtype=float)
    u_f = np.asarray(follower_inputs, dtype=float)
    sep, psi, gamma = separation_bearing(leader, follower, d)
    v_l, w_l, v_f, w_f = u_l[0], u_l[1], u_f[0], u_f[1]
    dl = v_f * np.cos(gamma) + d * w_f * np.sin(gamma) - v_l * np.cos(psi)
    dpsi = (v_l * np.sin(psi) - v_f * np.sin(gamma) + d * w_f * np.cos(gamma) - sep * w_l) / sep
    return dl, dpsi


def lpsi_value(
    leader: ArrayLike, follower: ArrayLike, l_d: ArrayLike, psi_d: ArrayLike, d: float
) -> FloatArray:
    """The law's Lyapunov candidate ``V = (l - l_d)^2 / 2 + l_d^2 wrap(psi - psi_d)^2 / 2``
    [m^2] ``(N,)``: under the linearised dynamics ``V' = -a1 (l - l_d)^2 - a2 l_d^2
    (psi - psi_d)^2 <= 0``, so a sampled increase is saturation, delay or the zero-order
    hold at work."""
    sep, psi, _ = separation_bearing(leader, follower, d)
    ld = np.asarray(l_d, dtype=float)
    bearing = wrap_angle(psi - np.asarray(psi_d, dtype=float))
    return 0.5 * (sep - ld) ** 2 + 0.5 * ld**2 * bearing**2
