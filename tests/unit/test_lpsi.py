"""The l-psi law (:mod:`gcf_mesh.core.lpsi`) against what it claims, independently.

* its kinematics equal finite differences of Eq. 19's motion of the two robots;
* under its inputs the separation and bearing obey ``l' = a1 (l_d - l)`` and
  ``psi' = a2 (psi_d - psi)`` exactly (the linearisation), for any poses and leader inputs;
* closed loop, integrated finely, ``l`` and ``psi`` follow the exponential closed forms;
* a slot's ``(l_d, psi_d)`` puts the follower's point where the slot is.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from gcf_mesh.core import scalar
from gcf_mesh.core.kinematics import point_velocity, rk4_step, wrap_angle
from gcf_mesh.core.lpsi import (
    lpsi_inputs,
    lpsi_rates,
    lpsi_value,
    separation_bearing,
    slot_separation_bearing,
)

D = 0.01
coord = st.floats(-20.0, 20.0)
angle = st.floats(-math.pi, math.pi)
speed = st.floats(-2.0, 2.0)


def pose(x: float, y: float, th: float) -> np.ndarray:
    return np.array([[x], [y], [th]], dtype=float)


def test_separation_and_bearing_of_a_follower_behind_left() -> None:
    # Leader's point at (d, 0) heading +x: its axle centre is the origin.
    leader = pose(D, 0.0, 0.0)
    follower = pose(-1.0, 1.0, 0.3)
    sep, psi, gamma = separation_bearing(leader, follower, D)
    assert sep[0] == pytest.approx(math.sqrt(2.0), abs=1e-15)
    assert psi[0] == pytest.approx(3 * math.pi / 4, abs=1e-15)
    assert gamma[0] == pytest.approx(3 * math.pi / 4 - 0.3, abs=1e-15)


@settings(max_examples=200, deadline=None)
@given(coord, coord, angle, coord, coord, angle, speed, speed, speed, speed)
def test_kinematics_equal_finite_differences_of_the_motion(
    xl: float, yl: float, thl: float, xf: float, yf: float, thf: float,
    vl: float, wl: float, vf: float, wf: float,
)  -> None:  # fmt: skip
    leader, follower = pose(xl, yl, thl), pose(xf, yf, thf)
    sep, _, _ = separation_bearing(leader, follower, D)
    assume(sep[0] > 0.5)
    u_l, u_f = np.array([[vl], [wl]]), np.array([[vf], [wf]])
    h = 1e-6
    sep2, psi2, _ = separation_bearing(
        rk4_step(leader, u_l, D, h), rk4_step(follower, u_f, D, h), D
    )
    sep0, psi0, _ = separation_bearing(
        rk4_step(leader, u_l, D, -h), rk4_step(follower, u_f, D, -h), D
    )
    dl, dpsi = lpsi_rates(leader, u_l, follower, u_f, D)
    assert dl[0] == pytest.approx((sep2[0] - sep0[0]) / (2 * h), abs=1e-5)
    assert dpsi[0] == pytest.approx(float(wrap_angle(psi2[0] - psi0[0])) / (2 * h), abs=1e-5)


@settings(max_examples=300, deadline=None)
@given(
    coord, coord, angle, coord, coord, angle, speed, speed,
    st.floats(0.0, 5.0), angle, st.floats(0.1, 5.0), st.floats(0.1, 5.0),
)  # fmt: skip
def test_inputs_linearise_separation_and_bearing(
    xl: float, yl: float, thl: float, xf: float, yf: float, thf: float, vl: float, wl: float,
    l_d: float, psi_d: float, a1: float, a2: float,
) -> None:  # fmt: skip
    leader, follower = pose(xl, yl, thl), pose(xf, yf, thf)
    sep, psi, _ = separation_bearing(leader, follower, D)
    assume(sep[0] > 1e-3)
    u_l = np.array([[vl], [wl]])
    u_f = lpsi_inputs(leader, u_l, follower, [l_d], [psi_d], a1, a2, D)
    dl, dpsi = lpsi_rates(leader, u_l, follower, u_f, D)
    scale = 1.0 + float(np.abs(u_f).max()) * D / sep[0]
    assert dl[0] == pytest.approx(a1 * (l_d - sep[0]), abs=1e-9 * scale)
    assert dpsi[0] == pytest.approx(a2 * float(wrap_angle(psi_d - psi[0])), abs=1e-9 * scale)


def _closed_loop_error(dt: float, seconds: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Worst deviation of ``l`` [m] and ``psi`` [rad] from their exponential closed forms
    over ``seconds`` of a leader on a circle and a follower started off its slot, the law
    re-evaluated every ``dt`` (inputs held over the step); and the final poses."""
    a1, a2 = 1.5, 2.0
    leader = pose(0.0, 0.0, 0.0)
    follower = pose(-3.0, 2.0, -0.5)
    u_l = np.array([[0.5], [0.2]])
    l_d, psi_d = slot_separation_bearing([[-1.0, -1.0]], D)
    sep0, psi0, _ = separation_bearing(leader, follower, D)
    worst = 0.0
    for k in range(1, round(seconds / dt) + 1):
        u_f = lpsi_inputs(leader, u_l, follower, l_d, psi_d, a1, a2, D)
        leader, follower = rk4_step(leader, u_l, D, dt), rk4_step(follower, u_f, D, dt)
        sep, psi, _ = separation_bearing(leader, follower, D)
        decay_l, decay_psi = math.exp(-a1 * k * dt), math.exp(-a2 * k * dt)
        want_psi = psi_d + wrap_angle(psi0 - psi_d) * decay_psi
        worst = max(
            worst,
            abs(sep[0] - (l_d[0] + (sep0[0] - l_d[0]) * decay_l)),
            abs(float(wrap_angle(psi[0] - want_psi[0]))),
        )
    return worst, leader, follower


def test_closed_loop_follows_the_exponential_closed_forms() -> None:
    """The sampled loop deviates from ``l_d + (l0 - l_d) e^(-a1 t)`` (and likewise for
    psi) only by its zero-order hold: ten times finer steps, ten times less deviation (the
    first order of a held input), so the continuous loop is the closed form."""
    coarse, _, _ = _closed_loop_error(1e-3, 1.0)
    fine, _, _ = _closed_loop_error(1e-4, 1.0)
    assert coarse < 0.01
    assert 7.0 < coarse / fine < 13.0


def test_follower_ends_in_the_slot_of_its_leaders_frame() -> None:
    _, leader, follower = _closed_loop_error(1e-3, 6.0)
    th = leader[2, 0]
    slot = np.array([-1.0, -1.0])
    rotated = np.array([math.cos(th) * slot[0] - math.sin(th) * slot[1],
                        math.sin(th) * slot[0] + math.cos(th) * slot[1]])  # fmt: skip
    assert np.hypot(*(follower[:2, 0] - leader[:2, 0] - rotated)) < 1e-3


@given(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0), coord, coord, angle)
def test_slot_separation_bearing_places_the_point_on_the_slot(
    sx: float, sy: float, xl: float, yl: float, thl: float
) -> None:
    assume(math.hypot(sx + D, sy) > 1e-6)
    l_d, psi_d = slot_separation_bearing([[sx, sy]], D)
    axle = np.array([xl - D * math.cos(thl), yl - D * math.sin(thl)])
    point = axle + l_d[0] * np.array([math.cos(thl + psi_d[0]), math.sin(thl + psi_d[0])])
    want = np.array(
        [xl + math.cos(thl) * sx - math.sin(thl) * sy, yl + math.sin(thl) * sx + math.cos(thl) * sy]
    )
    assert np.allclose(point, want, atol=1e-9)


def test_bearing_error_takes_the_short_way_round() -> None:
    # Desired bearing just across the +-pi seam from the actual one: a small turn, not 2 pi.
    leader = pose(D, 0.0, 0.0)
    follower = pose(-1.0, 1e-3, math.pi)  # bearing ~ +pi - 1e-3
    psi_d = -math.pi + 1e-3
    u = lpsi_inputs(leader, np.zeros((2, 1)), follower, [1.0], [psi_d], 1.0, 1.0, D)
    _, dpsi = lpsi_rates(leader, np.zeros((2, 1)), follower, u, D)
    assert abs(dpsi[0]) < 0.01


def test_needs_a_positive_off_axis_distance() -> None:
    with pytest.raises(ValueError, match="d > 0"):
        lpsi_inputs(pose(0, 0, 0), np.zeros((2, 1)), pose(-1, 0, 0), [1.0], [math.pi], 1, 1, 0.0)


def test_point_velocity_matches_the_model_used_in_the_derivation() -> None:
    # P_F' = v e(th) + d omega n(th): the follower model the kinematics assume is Eq. 19's.
    vel = point_velocity(np.array([0.7]), np.array([1.3]), np.array([0.4]), D)
    e, n = np.array([math.cos(0.7), math.sin(0.7)]), np.array([-math.sin(0.7), math.cos(0.7)])
    assert np.allclose(vel[:, 0], 1.3 * e + D * 0.4 * n, atol=1e-15)


@settings(max_examples=300, deadline=None)
@given(
    coord, coord, angle, coord, coord, angle, speed, speed,
    st.floats(0.0, 5.0), angle, st.floats(0.1, 5.0), st.floats(0.1, 5.0),
)  # fmt: skip
def test_one_pair_in_floats_equals_the_array_law(
    xl: float, yl: float, thl: float, xf: float, yf: float, thf: float, vl: float, wl: float,
    l_d: float, psi_d: float, a1: float, a2: float,
) -> None:  # fmt: skip
    """The robot process's fast path (:func:`gcf_mesh.core.scalar.lpsi_inputs`) is the
    reference's arithmetic (:func:`lpsi_inputs`) to 1e-12, and so is its slot."""
    want = lpsi_inputs(
        pose(xl, yl, thl), np.array([[vl], [wl]]), pose(xf, yf, thf), [l_d], [psi_d], a1, a2, D
    )[:, 0]
    got = scalar.lpsi_inputs((xl, yl, thl), (vl, wl), (xf, yf, thf), l_d, psi_d, a1, a2, D)
    scale = 1.0 + float(np.abs(want).max())
    l_d1, psi_d1 = slot_separation_bearing([[xf, yf]], D)
    assert scalar.lpsi_slot(xf, yf, D) == pytest.approx((l_d1[0], psi_d1[0]), abs=1e-12)
    assert abs(got[0] - want[0]) <= 1e-12 * scale
    assert abs(got[1] - want[1]) <= 1e-12 * scale


def test_value_is_zero_on_the_slot_and_falls_under_the_law() -> None:
    leader = pose(0.0, 0.0, 0.0)
    l_d, psi_d = slot_separation_bearing([[-1.0, -1.0]], D)
    on_slot = pose(-1.0, -1.0, 0.0)
    assert lpsi_value(leader, on_slot, l_d, psi_d, D)[0] == pytest.approx(0.0, abs=1e-20)
    follower, u_l = pose(-3.0, 2.0, -0.5), np.array([[0.5], [0.2]])
    v = [lpsi_value(leader, follower, l_d, psi_d, D)[0]]
    for _ in range(200):
        u_f = lpsi_inputs(leader, u_l, follower, l_d, psi_d, 1.5, 2.0, D)
        leader, follower = rk4_step(leader, u_l, D, 1e-4), rk4_step(follower, u_f, D, 1e-4)
        v.append(lpsi_value(leader, follower, l_d, psi_d, D)[0])
    assert all(b < a for a, b in itertools.pairwise(v))
