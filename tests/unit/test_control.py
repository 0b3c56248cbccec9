"""Control laws against hand-computed values and the sign conventions of Eq. 24 and Eq. 28."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcf_mesh.core.control import (
    Reference,
    consensus_reference,
    create_circle_path,
    create_gcf_law,
    create_kanayama_law,
    create_waypoint_path,
    extrapolate,
    follower_inputs,
    slot_velocity,
    tracking_error,
    virtual_leader,
)
from gcf_mesh.core.kinematics import point_velocity
from gcf_mesh.core.metrics import true_reference

GCF = create_gcf_law(k_x=1.5, k_y=2.0, k_theta=0.5, k_a=0.4, k_b=0.6, d=0.01)
KAN = create_kanayama_law(k_x=1.5, k_y=2.0, k_theta=0.5)


def col(*values: float) -> np.ndarray:
    return np.array(values, dtype=float).reshape(-1, 1)


def test_error_transform_eq24_hand_values() -> None:
    # Follower at (1, 1) facing +y; virtual 2 m further along +y: straight ahead, x_e = 2.
    e = tracking_error(col(1, 1, math.pi / 2), col(1, 3, math.pi / 2 + 0.1))
    assert e[:, 0] == pytest.approx([2.0, 0.0, 0.1])
    # Follower at the origin facing 45 deg; virtual at (1, 0) heading 0:
    # x_e = cos45 * 1, y_e = -sin45 * 1, theta_e = -pi/4.
    e = tracking_error(col(0, 0, math.pi / 4), col(1, 0, 0))
    assert e[:, 0] == pytest.approx([math.sqrt(0.5), -math.sqrt(0.5), -math.pi / 4])


def test_error_heading_is_wrapped() -> None:
    e = tracking_error(col(0, 0, 3.0), col(0, 0, -3.0))
    assert e[2, 0] == pytest.approx(2 * math.pi - 6.0)


def test_gcf_law_eq28_hand_value() -> None:
    # x_e = 0.5, y_e = -0.2, theta_e = 0.1, v_v = 1, omega_v = 0.2, d = 0.01:
    # omega = 0.2 + 1*2*0.4*(-0.2 + 0.01 sin 0.1 + 0.5*0.1) + (0.6/0.4) sin 0.1 = 0.2305486
    # v = cos 0.1 + 1.5 (0.5 - 0.01 (1 - cos 0.1)) - 0.5 * 0.1 * omega         = 1.7334021
    u = GCF(col(0.5, -0.2, 0.1), np.array([1.0]), np.array([0.2]))
    assert u[1, 0] == pytest.approx(0.2305486, abs=1e-6)
    assert u[0, 0] == pytest.approx(1.7334021, abs=1e-6)


def test_kanayama_hand_value() -> None:
    # v = cos 0.1 + 1.5*0.5 = 1.7450042; omega = 0.2 + 1*(2*(-0.2) + 0.5 sin 0.1) = -0.1500833
    u = KAN(col(0.5, -0.2, 0.1), np.array([1.0]), np.array([0.2]))
    assert u[:, 0] == pytest.approx([1.7450042, -0.1500833], abs=1e-6)


@pytest.mark.parametrize("law", [GCF, KAN], ids=["gcf", "kanayama"])
def test_zero_error_gives_feedforward(law) -> None:  # type: ignore[no-untyped-def]
    u = law(col(0, 0, 0), np.array([0.8]), np.array([-0.1]))
    assert u[:, 0] == pytest.approx([0.8, -0.1])


@pytest.mark.parametrize("law", [GCF, KAN], ids=["gcf", "kanayama"])
def test_follower_behind_its_slot_speeds_up(law) -> None:  # type: ignore[no-untyped-def]
    # Slot 1 m straight ahead of the follower, both heading 0, reference speed 1 m/s.
    ref = Reference(np.array([[1.0, 0.0]]), np.array([[1.0, 0.0]]), col(0, 1, 0))
    u, err = follower_inputs(col(0, 0, 0), ref, law, d=0.01)
    assert err[0, 0] == pytest.approx(1.0)
    assert u[0, 0] > 1.0


@pytest.mark.parametrize("law", [GCF, KAN], ids=["gcf", "kanayama"])
def test_follower_left_of_its_slot_turns_right(law) -> None:  # type: ignore[no-untyped-def]
    ref = Reference(np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]]), col(0, 1, 0))
    u, err = follower_inputs(col(0, 0.5, 0), ref, law, d=0.01)
    assert err[1, 0] == pytest.approx(-0.5)
    assert u[1, 0] < 0.0


@pytest.mark.parametrize("law", [GCF, KAN], ids=["gcf", "kanayama"])
def test_follower_heading_left_of_reference_turns_right(law) -> None:  # type: ignore[no-untyped-def]
    ref = Reference(np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]]), col(0, 1, 0))
    u, _ = follower_inputs(col(0, 0, 0.3), ref, law, d=0.01)
    assert u[1, 0] < 0.0


def test_gcf_gain_validation() -> None:
    with pytest.raises(ValueError, match="k_a \\+ k_b"):
        create_gcf_law(1, 1, 1, 0.5, 0.6, 0.01)
    with pytest.raises(ValueError, match="k_x"):
        create_gcf_law(0, 1, 1, 0.5, 0.5, 0.01)
    with pytest.raises(ValueError, match="k_theta"):
        create_kanayama_law(1, 1, float("nan"))


def test_virtual_leader_reproduces_reference_velocity() -> None:
    rng = np.random.default_rng(3)
    m, d = 50, 0.2
    theta = rng.uniform(-math.pi, math.pi, m)
    vel = rng.normal(size=(m, 2))
    turn = rng.normal(scale=0.3, size=m)
    ref = Reference(rng.normal(size=(m, 2)), vel, np.vstack((theta, np.ones(m), turn)))
    poses, v_v, w_v = virtual_leader(ref, d)
    ok = np.hypot(vel[:, 0], vel[:, 1]) > abs(d * turn)  # feasible references
    assert np.allclose(point_velocity(poses[2], v_v, w_v, d).T[ok], vel[ok], atol=1e-12)
    assert np.allclose(poses[:2].T, ref.points)
    # A reference moving against the formation heading is tracked in reverse.
    against = np.cos(np.arctan2(vel[:, 1], vel[:, 0]) - theta) < 0
    assert np.array_equal(v_v < 0, against)


def test_virtual_leader_straight_motion_is_eq20() -> None:
    # Going straight, the virtual leader's heading is the leader's (Eq. 20: theta_d = theta_L).
    ref = Reference(np.array([[3.0, 4.0]]), np.array([[0.0, 1.0]]), col(math.pi / 2, 1, 0))
    poses, v_v, w_v = virtual_leader(ref, 0.01)
    assert poses[:, 0] == pytest.approx([3.0, 4.0, math.pi / 2])
    assert (v_v[0], w_v[0]) == pytest.approx((1.0, 0.0))


def test_virtual_leader_at_rest_takes_formation_heading() -> None:
    ref = Reference(np.array([[0.0, 0.0]]), np.zeros((1, 2)), col(1.2, 0, 0))
    poses, v_v, _ = virtual_leader(ref, 0.01)
    assert poses[2, 0] == pytest.approx(1.2)
    assert v_v[0] == 0.0


def test_slot_velocity_of_rigid_turn() -> None:
    # Frame heading 0, v_F = 1, omega_F = 0.5, d = 0: a slot 2 m to the left moves at
    # 1 - 0.5*2 = 0 along x; a slot 2 m ahead moves (1, 0.5*2) = (1, 1).
    v = slot_velocity(
        np.array([[0.0, 0.0], [1.0, 1.0], [0.5, 0.5]]), np.array([[0.0, 2.0], [2.0, 0.0]]), d=0.0
    )
    assert v == pytest.approx(np.array([[0.0, 0.0], [1.0, 1.0]]))


def test_consensus_of_sources_at_their_slots_is_the_own_slot() -> None:
    # Leader at (1, 2) heading 90 deg; two neighbours exactly at their slots; robot's slot
    # (-1, 0.5) in the frame = world (1 - 0.5, 2 - 1) = (0.5, 1).
    theta = math.pi / 2
    slots = np.array([[0.0, 0.0], [-2.0, 0.0], [0.0, 1.0]])
    world = np.array([[1.0 - s[1], 2.0 + s[0]] for s in slots])
    frames = np.tile(col(theta, 1.0, 0.0), (1, 3))
    ref = consensus_reference(np.ones((1, 3)), world, slots, frames, np.array([[-1.0, 0.5]]), 0.01)
    assert ref.points[0] == pytest.approx([0.5, 1.0])
    assert ref.frames[:, 0] == pytest.approx([theta, 1.0, 0.0])


def test_consensus_averages_disagreeing_neighbours() -> None:
    # Heading 0. Neighbour A at (0, 0) with slot (0, 0); B at (2, 0) with slot (-1, 0).
    # Own slot (-1, 1): A says (-1, 1), B says (2, 1); mean (0.5, 1).
    ref = consensus_reference(
        np.ones((1, 2)),
        np.array([[0.0, 0.0], [2.0, 0.0]]),
        np.array([[0.0, 0.0], [-1.0, 0.0]]),
        np.zeros((3, 2)),
        np.array([[-1.0, 1.0]]),
        0.01,
    )
    assert ref.points[0] == pytest.approx([0.5, 1.0])


def test_consensus_circular_mean_of_headings() -> None:
    frames = np.array([[math.pi - 0.1, -math.pi + 0.1], [0, 0], [0, 0]])
    ref = consensus_reference(
        np.ones((1, 2)), np.zeros((2, 2)), np.zeros((2, 2)), frames, np.zeros((1, 2)), 0.0
    )
    assert abs(math.remainder(ref.frames[0, 0] - math.pi, 2 * math.pi)) < 1e-12


def test_consensus_needs_a_neighbour() -> None:
    with pytest.raises(ValueError, match="neighbour"):
        consensus_reference(
            np.zeros((1, 2)),
            np.zeros((2, 2)),
            np.zeros((2, 2)),
            np.zeros((3, 2)),
            np.zeros((1, 2)),
            0.0,
        )


def test_leader_only_consensus_equals_true_reference() -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        pose = rng.normal(size=3)
        u = rng.normal(size=2)
        slots = rng.normal(size=(4, 2))
        a = consensus_reference(
            np.ones((4, 1)),
            pose[None, :2],
            np.zeros((1, 2)),
            np.array([[pose[2]], [u[0]], [u[1]]]),
            slots,
            0.05,
        )
        b = true_reference(np.tile(pose[:, None], (1, 4)), np.tile(u[:, None], (1, 4)), slots, 0.05)
        assert np.allclose(a.points, b.points) and np.allclose(a.velocities, b.velocities)


def test_extrapolate_constant_velocity() -> None:
    pts, fr = extrapolate(
        np.array([[0.0, 1.0]]), np.array([[2.0, -1.0]]), col(0.1, 1.0, 0.5), np.array([0.2])
    )
    assert pts[0] == pytest.approx([0.4, 0.8])
    assert fr[:, 0] == pytest.approx([0.2, 1.0, 0.5])


def test_circle_path_is_constant() -> None:
    path = create_circle_path(1.0, 0.2)
    assert path(np.zeros(3), 0.0) == (1.0, 0.2)
    assert path(np.array([5.0, 5.0, 1.0]), 9.0) == (1.0, 0.2)


def test_waypoint_path_turns_towards_target_then_stops() -> None:
    path = create_waypoint_path(
        [(0.0, 10.0), (10.0, 10.0)], m=0.2, k=0.1, k_heading=1.0, tolerance=0.5
    )
    # Facing +x with the target straight to the left: turn left, do not drive (cos 90 = 0).
    v, w = path(np.array([0.0, 0.0, 0.0]), 0.0)
    assert v == pytest.approx(0.0, abs=1e-12)
    assert w == pytest.approx(math.pi / 2)
    # Facing it, 10 m away: v = m + k D = 1.2, no turn.
    v, w = path(np.array([0.0, 0.0, math.pi / 2]), 0.0)
    assert (v, w) == pytest.approx((1.2, 0.0))
    # Within tolerance of the first point: the second, 9.9 m straight ahead, is the target.
    v, w = path(np.array([0.1, 10.0, 0.0]), 1.0)
    assert (v, w) == pytest.approx((0.2 + 0.1 * 9.9, 0.0))
    # At the last point it stops.
    assert path(np.array([10.0, 10.0, 0.0]), 2.0) == (0.0, 0.0)


def test_looped_waypoints_all_within_tolerance_stop_instead_of_spinning() -> None:
    path = create_waypoint_path(
        [(0.0, 0.0), (0.05, 0.0)], m=0.2, k=0.1, k_heading=1.0, tolerance=0.1, loop=True
    )
    assert path(np.zeros(3), 0.0) == (0.0, 0.0)
