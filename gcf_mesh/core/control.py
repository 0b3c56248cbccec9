"""Control laws: consensus reference (Eq. 13), virtual leader (Eq. 20-21), tracking error
(Eq. 24), the GCF law (Eq. 28), Kanayama's law, and the leader's path laws (Eq. 14,
defined in :mod:`gcf_mesh.core.paths` without numpy and re-exported here).

Every law is a factory returning a pure function of arrays, in the style of the Robotarium
simulator's ``create_*`` controllers.

Decisions where the paper is silent or ambiguous (also in the README's model section):

* **Reference point (Eq. 13 on unicycles).** Follower ``i``'s reference is the consensus of
  what its neighbours say its slot is, ``sum_j a_ij (p_j + R(theta_F)(s_i - s_j)) / d_i``,
  with ``s`` the slots in the formation frame and ``theta_F`` the formation heading.
* **Formation frame.** The path leader's heading, speed and turn rate ``(theta_F, v_F,
  omega_F)`` spread by consensus: each robot publishes its estimate, a follower takes the
  weighted circular mean of its neighbours' headings and the mean of their rates.
* **Virtual leader.** Its point moves with the slot's velocity under rigid formation motion,
  ``pdot = v_F e(theta_F) + d omega_F e_perp(theta_F) + omega_F J R(theta_F) s_i``; its
  heading and speed are the unique unicycle inputs whose off-axis point has that velocity
  (Eq. 21), and ``omega_v = omega_F``. So when the formation turns, an outer slot's virtual
  leader is faster than the leader and an inner one slower, and a slot ahead of the turn
  centre is headed across ``theta_F``, as rigid motion demands. Eq. 20's ``theta_d =
  theta_L`` holds when the formation goes straight.
* **What is averaged** (``x_j`` of Eq. 13) is selectable, see :data:`CONSENSUS_MODES`
  (defined in :mod:`gcf_mesh.core.gains` with the laws' other parameters).
* **Neighbour states** are extrapolated to the receiver's time with the sender's velocity
  (constant-velocity prediction), which removes the bias that a delay would cause.
* **Eq. 28 signs** as restored in ``docs/model.md``: ``omega`` first, then ``v`` with
  the term ``- k_theta theta_e omega_f``. Inputs are computed unsaturated, then saturated.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.core.gains import CONSENSUS_MODES, check_gcf_gains, check_kanayama_gains
from gcf_mesh.core.kinematics import point_velocity, wrap_angle
from gcf_mesh.core.paths import (
    LeaderLaw,
    create_circle_path,
    create_goal_path,
    create_line_path,
    create_waypoint_path,
)

__all__ = [
    "CONSENSUS_MODES",
    "LeaderLaw",
    "Reference",
    "TrackingLaw",
    "consensus_reference",
    "create_circle_path",
    "create_gcf_law",
    "create_goal_path",
    "create_kanayama_law",
    "create_line_path",
    "create_waypoint_path",
    "edge_consensus_reference",
    "extrapolate",
    "follower_inputs",
    "slot_velocity",
    "tracking_error",
    "virtual_leader",
]

FloatArray = NDArray[np.float64]

TrackingLaw = Callable[[FloatArray, FloatArray, FloatArray], FloatArray]
"""``law(errors (3, M), v_v (M,), omega_v (M,)) -> inputs (2, M)``, unsaturated."""


@dataclass(frozen=True)
class Reference:
    """What ``M`` followers track: reference points ``(M, 2)`` [m], their velocities
    ``(M, 2)`` [m/s], and each follower's formation-frame estimate ``(3, M)`` (heading
    [rad], speed [m/s], turn rate [rad/s])."""

    points: FloatArray
    velocities: FloatArray
    frames: FloatArray


def _rotate(theta: FloatArray, vec: FloatArray) -> FloatArray:
    """Rotate row vectors ``(M, 2)`` by angles ``(M,)``."""
    c, s = np.cos(theta), np.sin(theta)
    return np.column_stack((c * vec[:, 0] - s * vec[:, 1], s * vec[:, 0] + c * vec[:, 1]))


def slot_velocity(frames: FloatArray, slots: FloatArray, d: float) -> FloatArray:
    """Velocity ``(K, 2)`` [m/s] of ``slots`` ``(K, 2)`` under rigid formation motion.

    ``frames`` ``(3, K)`` holds each formation-frame estimate ``(theta_F, v_F, omega_F)``;
    the frame's origin is the path leader's off-axis point, so it moves at
    ``v_F e(theta_F) + d omega_F e_perp(theta_F)``, and a slot adds ``omega_F x R(theta_F) s``.
    """
    theta, speed, turn = frames
    c, s = np.cos(theta), np.sin(theta)
    rx = c * slots[:, 0] - s * slots[:, 1]
    ry = s * slots[:, 0] + c * slots[:, 1]
    origin = point_velocity(theta, speed, turn, d)
    return np.column_stack((origin[0] - turn * ry, origin[1] + turn * rx))


def extrapolate(
    points: FloatArray, velocities: FloatArray, frames: FloatArray, age: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Predict senders' points ``(K, 2)`` and frames ``(3, K)`` ``age`` ``(K,)`` [s] ahead,
    at constant ``velocities`` ``(K, 2)`` [m/s] and constant frame turn rate."""
    fr = frames.copy()
    fr[0] = wrap_angle(frames[0] + frames[2] * age)
    return points + velocities * age[:, None], fr


def consensus_reference(
    weights: FloatArray,
    positions: FloatArray,
    slots: FloatArray,
    frames: FloatArray,
    own_slots: FloatArray,
    d: float,
) -> Reference:
    """Consensus reference of ``M`` followers from ``K`` sources (Eq. 13 on unicycles).

    Parameters
    ----------
    weights : ``(M, K)`` ``a_ij >= 0``, each row with a positive sum.
    positions : ``(K, 2)`` [m] the sources' points ``x_j`` (already extrapolated to now):
        their actual positions or their own reference points, see :data:`CONSENSUS_MODES`.
    slots : ``(K, 2)`` [m] sources' slots in the formation frame.
    frames : ``(3, K)`` sources' formation-frame estimates.
    own_slots : ``(M, 2)`` [m] the followers' own slots.
    d : [m] axle offset of the frame's origin robot.
    """
    deg = weights.sum(axis=1)
    if np.any(deg <= 0):
        raise ValueError("every follower needs at least one neighbour with positive weight")
    theta = np.arctan2(weights @ np.sin(frames[0]), weights @ np.cos(frames[0]))
    speed = (weights @ frames[1]) / deg
    turn = (weights @ frames[2]) / deg
    mean_pos = (weights @ positions) / deg[:, None]
    mean_slot = (weights @ slots) / deg[:, None]
    points = mean_pos + _rotate(theta, own_slots - mean_slot)
    own_frames = np.vstack((theta, speed, turn))
    return Reference(points, slot_velocity(own_frames, own_slots, d), own_frames)


def edge_consensus_reference(
    starts: NDArray[np.intp],
    weights: FloatArray,
    positions: FloatArray,
    slots: FloatArray,
    frames: FloatArray,
    own_slots: FloatArray,
    d: float,
) -> Reference:
    """:func:`consensus_reference` over edges: each of ``E`` edges brings one follower one
    source of its own (a state as that follower holds it), rather than every follower
    weighing the same ``K`` sources. The same sums, taken per follower over its edges.

    Parameters
    ----------
    starts : ``(M,)`` index of each follower's first edge; the edges are grouped by follower
        in follower order, and every follower has at least one.
    weights : ``(E,)`` ``a_ij >= 0`` of each edge (0: the source is not used), each
        follower's with a positive sum.
    positions : ``(E, 2)`` [m] the sources' points, already extrapolated to now.
    slots : ``(E, 2)`` [m] the sources' slots.
    frames : ``(3, E)`` the sources' formation-frame estimates.
    own_slots : ``(M, 2)`` [m] the followers' own slots.
    d : [m] axle offset of the frame's origin robot.
    """
    terms = np.empty((weights.size, 9))
    terms[:, 0] = 1.0
    terms[:, 1] = np.sin(frames[0])
    terms[:, 2] = np.cos(frames[0])
    terms[:, 3:5] = frames[1:3].T
    terms[:, 5:7] = positions
    terms[:, 7:9] = slots
    terms *= weights[:, None]
    sums = np.add.reduceat(terms, starts, axis=0)  # (M, 9): one pass over the edges
    deg = sums[:, 0]
    if np.any(deg <= 0):
        raise ValueError("every follower needs at least one neighbour with positive weight")
    theta = np.arctan2(sums[:, 1], sums[:, 2])
    speed = sums[:, 3] / deg
    turn = sums[:, 4] / deg
    mean_pos = sums[:, 5:7] / deg[:, None]
    mean_slot = sums[:, 7:9] / deg[:, None]
    points = mean_pos + _rotate(theta, own_slots - mean_slot)
    own_frames = np.vstack((theta, speed, turn))
    return Reference(points, slot_velocity(own_frames, own_slots, d), own_frames)


def virtual_leader(ref: Reference, d: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Virtual leaders (Eq. 21) that move exactly with ``ref``: poses ``(3, M)``, ``v_v``
    and ``omega_v`` ``(M,)``.

    The unicycle whose off-axis point has velocity ``pdot`` while turning at ``omega`` has
    ``v^2 = |pdot|^2 - (d omega)^2`` and heading ``atan2(pdot) - atan2(d omega, v)``. A
    reference moving against the formation heading is tracked in reverse (``v_v < 0``), so
    the virtual heading stays within 90 degrees of ``theta_F``; a reference at rest takes
    ``theta_F``.
    """
    theta_f, turn = ref.frames[0], ref.frames[2]
    vx, vy = ref.velocities[:, 0], ref.velocities[:, 1]
    speed2 = vx * vx + vy * vy
    dw = d * turn
    v_abs = np.sqrt(np.maximum(speed2 - dw * dw, 0.0))
    course = np.arctan2(vy, vx)
    forward = np.cos(course - theta_f) >= 0.0
    v_v = np.where(forward, v_abs, -v_abs)
    # R(h) (v, d omega) = pdot  =>  h = course - atan2(d omega, v), for either sign of v.
    heading = course - np.arctan2(dw, v_v)
    at_rest = speed2 < 1e-12
    heading = wrap_angle(np.where(at_rest, theta_f, heading))
    v_v = np.where(at_rest, 0.0, v_v)
    poses = np.vstack((ref.points[:, 0], ref.points[:, 1], heading))
    return poses, v_v, turn.copy()


def tracking_error(follower: FloatArray, virtual: FloatArray) -> FloatArray:
    """Eq. 24: the virtual leader's pose in each follower's frame, ``(3, M)``.

    ``x_e`` is ahead of the follower, ``y_e`` to its left, ``theta_e = theta_v - theta_f``
    wrapped to (-pi, pi].
    """
    c, s = np.cos(follower[2]), np.sin(follower[2])
    dx = virtual[0] - follower[0]
    dy = virtual[1] - follower[1]
    return np.vstack((c * dx + s * dy, -s * dx + c * dy, wrap_angle(virtual[2] - follower[2])))


def create_gcf_law(
    k_x: float, k_y: float, k_theta: float, k_a: float, k_b: float, d: float
) -> TrackingLaw:
    """The GCF tracking law, Eq. 28, signs as restored in ``docs/model.md``::

        omega_f = omega_v + v_v k_y k_a (y_e + d sin(theta_e) + k_theta theta_e)
                  + (k_b / k_a) sin(theta_e)
        v_f     = v_v cos(theta_e) + k_x (x_e - d (1 - cos(theta_e))) - k_theta theta_e omega_f

    All gains > 0 and ``k_a + k_b = 1`` (``ValueError`` otherwise); ``d`` [m] >= 0.
    """
    check_gcf_gains(k_x, k_y, k_theta, k_a, k_b, d)
    ratio = k_b / k_a

    def law(errors: FloatArray, v_v: FloatArray, omega_v: FloatArray) -> FloatArray:
        x_e, y_e, th_e = errors
        sin_e, cos_e = np.sin(th_e), np.cos(th_e)
        omega = omega_v + v_v * k_y * k_a * (y_e + d * sin_e + k_theta * th_e) + ratio * sin_e
        v = v_v * cos_e + k_x * (x_e - d * (1.0 - cos_e)) - k_theta * th_e * omega
        return np.vstack((v, omega))

    return law


def create_kanayama_law(k_x: float, k_y: float, k_theta: float) -> TrackingLaw:
    """Kanayama et al.'s tracking law, the baseline beside Eq. 28::

    v     = v_v cos(theta_e) + k_x x_e
    omega = omega_v + v_v (k_y y_e + k_theta sin(theta_e))
    """
    check_kanayama_gains(k_x, k_y, k_theta)

    def law(errors: FloatArray, v_v: FloatArray, omega_v: FloatArray) -> FloatArray:
        x_e, y_e, th_e = errors
        v = v_v * np.cos(th_e) + k_x * x_e
        omega = omega_v + v_v * (k_y * y_e + k_theta * np.sin(th_e))
        return np.vstack((v, omega))

    return law


def follower_inputs(
    poses: FloatArray, ref: Reference, law: TrackingLaw, d: float
) -> tuple[FloatArray, FloatArray]:
    """Unsaturated inputs ``(2, M)`` of followers at ``poses`` ``(3, M)`` tracking ``ref``,
    and their tracking errors ``(3, M)``."""
    virtual, v_v, omega_v = virtual_leader(ref, d)
    errors = tracking_error(poses, virtual)
    return law(errors, v_v, omega_v), errors
