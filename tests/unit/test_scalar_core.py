"""The scalar fast path (:mod:`gcf_mesh.core.scalar`) equals the numpy reference core to
1e-12 on random inputs (hypothesis): each function, and a whole follower and leader tick of
:class:`~gcf_mesh.laws.gcf.controller.GcfController` against the numpy pipeline it replaced.

Where the reference is ill-conditioned (a consensus of headings that cancel, a reference
at the threshold of being at rest or exactly across the formation heading, the square root
of a near-zero speed) both answers are equally arbitrary: such draws are assumed away."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from gcf_mesh.core import scalar
from gcf_mesh.core.control import (
    Reference,
    consensus_reference,
    create_gcf_law,
    create_kanayama_law,
    extrapolate,
    follower_inputs,
    slot_velocity,
    tracking_error,
    virtual_leader,
)
from gcf_mesh.core.kinematics import point_velocity, rk4_step, saturate, wrap_angle
from gcf_mesh.generate import generated_yaml
from gcf_mesh.laws import parse_scenario
from gcf_mesh.laws.formation import build_leader_law
from gcf_mesh.laws.gcf.controller import GcfController
from gcf_mesh.messages import RobotState

TOL = 1e-12
SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def close(a: float, b: float) -> bool:
    return abs(a - b) <= TOL * max(1.0, abs(a), abs(b))


def angle_close(a: float, b: float) -> bool:
    """Equal as angles (pi and -pi are one angle)."""
    return abs(math.remainder(a - b, 2.0 * math.pi)) <= TOL * max(1.0, abs(a), abs(b))


def all_close(a: Sequence[float], b: Sequence[float]) -> bool:
    return len(a) == len(b) and all(close(x, y) for x, y in zip(a, b, strict=True))


# Angles: anywhere, near the wrap-around points, and exactly on them.
_EDGES = [k * math.pi for k in range(-6, 7)]
angles = st.one_of(
    st.floats(-50.0, 50.0),
    st.sampled_from(_EDGES),
    st.builds(lambda e, x: e + x, st.sampled_from(_EDGES), st.floats(-1e-9, 1e-9)),
    st.sampled_from([math.nextafter(math.pi, 0.0), math.nextafter(-math.pi, 0.0), -1e-300]),
)
coords = st.floats(-1e3, 1e3)
speeds = st.one_of(st.floats(-5.0, 5.0), st.just(0.0))
turns = st.one_of(st.floats(-3.0, 3.0), st.just(0.0))
offsets = st.one_of(st.floats(0.0, 0.5), st.just(0.0))
slots = st.floats(-20.0, 20.0)
gains = st.floats(0.05, 10.0)


# --- one function at a time ------------------------------------------------------------------


@SETTINGS
@given(angles)
def test_wrap_angle(a: float) -> None:
    w = scalar.wrap_angle(a)
    assert w == float(wrap_angle(a))
    assert -math.pi < w <= math.pi


@SETTINGS
@given(st.floats(-1e3, 1e3), st.floats(0.0, 100.0), st.floats(-1e3, 1e3), st.floats(0.0, 100.0))
def test_clip_and_saturate(v: float, v_max: float, w: float, w_max: float) -> None:
    assert scalar.clip(v, v_max) == float(np.clip(v, -v_max, v_max))
    ref = saturate(np.array([[v], [w]]), v_max, w_max)[:, 0]
    assert scalar.saturate(v, w, v_max, w_max) == (float(ref[0]), float(ref[1]))


def test_clip_keeps_nan() -> None:
    assert math.isnan(scalar.clip(math.nan, 1.0))


@SETTINGS
@given(angles, speeds, turns, offsets)
def test_point_velocity(theta: float, v: float, w: float, d: float) -> None:
    ref = point_velocity(theta, v, w, d)
    assert all_close(scalar.point_velocity(theta, v, w, d), (float(ref[0]), float(ref[1])))


@SETTINGS
@given(coords, coords, angles, speeds, turns, offsets, st.floats(-0.5, 2.0))
def test_rk4_pose(x: float, y: float, th: float, v: float, w: float, d: float, dt: float) -> None:
    ref = rk4_step(np.array([[x], [y], [th]]), np.array([[v], [w]]), d, dt)[:, 0]
    got = scalar.rk4_pose(x, y, th, v, w, d, dt)
    assert close(got[0], float(ref[0])) and close(got[1], float(ref[1]))
    assert angle_close(got[2], float(ref[2]))
    assert -math.pi < got[2] <= math.pi


@SETTINGS
@given(angles, speeds, turns, slots, slots, offsets)
def test_slot_velocity(th: float, v: float, w: float, sx: float, sy: float, d: float) -> None:
    ref = slot_velocity(np.array([[th], [v], [w]]), np.array([[sx, sy]]), d)[0]
    assert all_close(scalar.slot_velocity((th, v, w), sx, sy, d), (float(ref[0]), float(ref[1])))


@SETTINGS
@given(coords, coords, speeds, speeds, angles, speeds, turns, st.floats(-1.0, 1.0))
def test_extrapolate_source(
    x: float, y: float, vx: float, vy: float, th: float, v: float, w: float, age: float
) -> None:
    points, frames = extrapolate(
        np.array([[x, y]]), np.array([[vx, vy]]), np.array([[th], [v], [w]]), np.array([age])
    )
    gx, gy, frame = scalar.extrapolate_source(x, y, vx, vy, (th, v, w), age)
    assert all_close((gx, gy), (float(points[0, 0]), float(points[0, 1])))
    assert frame[0] == float(frames[0, 0]) and frame[1:] == (v, w)


def _source() -> st.SearchStrategy[scalar.Source]:
    weight = st.one_of(st.floats(0.0, 5.0), st.just(0.0), st.just(1.0))
    return st.tuples(weight, coords, coords, slots, slots, angles, speeds, turns)


def _reference_consensus(
    sources: Sequence[scalar.Source], own: tuple[float, float], d: float
) -> Reference:
    arr = np.array(sources, dtype=float)
    return consensus_reference(
        arr[:, 0].reshape(1, -1), arr[:, 1:3], arr[:, 3:5], arr[:, 5:8].T, np.array([own]), d
    )


def _conditioned(sources: Sequence[scalar.Source]) -> bool:
    """The consensus heading is well defined: the weighted headings do not cancel."""
    deg = sum(s[0] for s in sources)
    sin_sum = sum(s[0] * math.sin(s[5]) for s in sources)
    cos_sum = sum(s[0] * math.cos(s[5]) for s in sources)
    return deg > 0 and math.hypot(sin_sum, cos_sum) > 1e-6 * deg


@SETTINGS
@given(st.lists(_source(), min_size=1, max_size=6), slots, slots, offsets)
def test_consensus_reference(sources: list[scalar.Source], ox: float, oy: float, d: float) -> None:
    assume(_conditioned(sources))
    ref = _reference_consensus(sources, (ox, oy), d)
    rx, ry, vx, vy, frame = scalar.consensus_reference(sources, ox, oy, d)
    assert all_close((rx, ry), [float(v) for v in ref.points[0]])
    assert all_close((vx, vy), [float(v) for v in ref.velocities[0]])
    assert angle_close(frame[0], float(ref.frames[0, 0]))
    assert all_close(frame[1:], [float(v) for v in ref.frames[1:, 0]])


@SETTINGS
@given(st.lists(_source(), min_size=1, max_size=4))
def test_consensus_without_weight_raises_like_the_reference(
    sources: list[scalar.Source],
) -> None:
    zero = [(0.0, *s[1:]) for s in sources]
    with pytest.raises(ValueError):
        _reference_consensus(zero, (0.0, 0.0), 0.1)
    with pytest.raises(ValueError):
        scalar.consensus_reference(zero, 0.0, 0.0, 0.1)


def _leader_conditioned(vx: float, vy: float, theta_f: float, turn: float, d: float) -> bool:
    """The virtual leader is well defined: not at the rest threshold, not exactly across
    the formation heading, not at the square root's zero."""
    speed2 = vx * vx + vy * vy
    if abs(speed2 - 1e-12) < 1e-9 * max(speed2, 1e-12):
        return False
    if speed2 < 1e-12:
        return True
    rest = speed2 - (d * turn) ** 2
    return abs(math.cos(math.atan2(vy, vx) - theta_f)) > 1e-9 and (
        rest <= -1e-9 * speed2 or rest >= 1e-6 * speed2
    )


@SETTINGS
@given(coords, coords, speeds, speeds, angles, turns, offsets)
def test_virtual_leader(
    x: float, y: float, vx: float, vy: float, theta_f: float, turn: float, d: float
) -> None:
    assume(_leader_conditioned(vx, vy, theta_f, turn, d))
    ref = Reference(np.array([[x, y]]), np.array([[vx, vy]]), np.array([[theta_f], [1.0], [turn]]))
    poses, v_v, omega_v = virtual_leader(ref, d)
    pose, gv, gw = scalar.virtual_leader(x, y, vx, vy, theta_f, turn, d)
    assert all_close(pose[:2], (float(poses[0, 0]), float(poses[1, 0])))
    assert angle_close(pose[2], float(poses[2, 0]))
    assert close(gv, float(v_v[0])) and gw == float(omega_v[0])


@SETTINGS
@given(coords, coords, angles, coords, coords, angles)
def test_tracking_error(x: float, y: float, th: float, xv: float, yv: float, thv: float) -> None:
    ref = tracking_error(np.array([[x], [y], [th]]), np.array([[xv], [yv], [thv]]))[:, 0]
    got = scalar.tracking_error((x, y, th), (xv, yv, thv))
    # Coordinates up to 1e3 apart: rounding is relative to them, not to the error.
    scale = max(1.0, abs(x), abs(y), abs(xv), abs(yv))
    assert abs(got[0] - ref[0]) <= TOL * scale and abs(got[1] - ref[1]) <= TOL * scale
    assert angle_close(got[2], float(ref[2]))


@SETTINGS
@given(
    st.tuples(st.floats(-10.0, 10.0), st.floats(-10.0, 10.0), angles),
    speeds,
    turns,
    st.tuples(gains, gains, gains, st.floats(0.01, 0.99)),
    offsets,
)
def test_laws(
    err: tuple[float, float, float],
    v_v: float,
    w_v: float,
    g: tuple[float, float, float, float],
    d: float,
) -> None:
    k_x, k_y, k_th, k_a = g
    x_e, y_e, th_e = err
    col = np.array([[x_e], [y_e], [th_e]])
    for fast, ref in (
        (
            scalar.scalar_gcf_law(k_x, k_y, k_th, k_a, 1.0 - k_a, d),
            create_gcf_law(k_x, k_y, k_th, k_a, 1.0 - k_a, d),
        ),
        (scalar.scalar_kanayama_law(k_x, k_y, k_th), create_kanayama_law(k_x, k_y, k_th)),
    ):
        u = ref(col, np.array([v_v]), np.array([w_v]))[:, 0]
        assert all_close(fast(x_e, y_e, th_e, v_v, w_v), (float(u[0]), float(u[1])))


def test_laws_check_gains_like_the_reference() -> None:
    with pytest.raises(ValueError):
        scalar.scalar_gcf_law(1.0, 1.0, 1.0, 0.5, 0.6, 0.1)
    with pytest.raises(ValueError):
        scalar.scalar_gcf_law(1.0, 1.0, 1.0, 0.5, 0.5, -0.1)
    with pytest.raises(ValueError):
        scalar.scalar_kanayama_law(1.0, 0.0, 1.0)


# --- a whole tick of GcfController against the numpy pipeline -----------------------------

SCENARIO = parse_scenario(generated_yaml(10, duration=5.0))
FOLLOWER = next(r.id for r in SCENARIO.robots if r.id != SCENARIO.path_leader)


def _reference_tick(
    ctl: GcfController,
    law: object,
    pose: tuple[float, float, float],
    fresh: Sequence[RobotState],
    now: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """What GcfController.compute did before the fast path (numpy, the core's functions)."""
    if not fresh:
        return None
    d = ctl.d
    k = len(fresh)
    frames = np.array([s.formation for s in fresh], dtype=float).T
    slot_arr = np.array([s.slot for s in fresh], dtype=float)
    if ctl.by_reference:
        points = np.array([s.reference for s in fresh], dtype=float)
        vel = slot_velocity(frames, slot_arr, d)
    else:
        poses = np.array([s.pose for s in fresh], dtype=float).T
        inputs = np.array([s.inputs for s in fresh], dtype=float).T
        points = poses[:2].T.copy()
        vel = point_velocity(poses[2], inputs[0], inputs[1], d).T
    age = np.array([now - s.stamp for s in fresh])
    points, frames = extrapolate(points, vel, frames, age)
    weights = np.array([[ctl.weights[s.robot_id] for s in fresh]]).reshape(1, k)
    own = np.array(ctl.slot).reshape(1, 2)
    ref = consensus_reference(weights, points, slot_arr, frames, own, d)
    u, _ = follower_inputs(np.array(pose).reshape(3, 1), ref, law, d)  # type: ignore[arg-type]
    u = saturate(u, ctl.v_max, ctl.w_max)[:, 0]
    return u, ref.frames[:, 0], ref.points[0]


def _state() -> st.SearchStrategy[RobotState]:
    bounded = st.floats(-math.pi, math.pi)
    return st.builds(
        lambda j, stamp, pose, inputs, ref, frame, slot: RobotState(
            j, 1, 1, stamp, 1.0, pose, inputs, ref, frame, slot, 0
        ),
        st.integers(1, 6),
        st.floats(9.0, 10.5),  # now is 10 s: ages from -0.5 to 1 s
        st.tuples(coords, coords, bounded),
        st.tuples(speeds, turns),
        st.tuples(coords, coords),
        st.tuples(bounded, speeds, turns),
        st.tuples(slots, slots),
    )


@SETTINGS
@given(
    st.lists(_state(), min_size=0, max_size=6, unique_by=lambda s: s.robot_id),
    st.lists(st.one_of(st.just(0.0), st.floats(0.0, 3.0)), min_size=6, max_size=6),
    st.tuples(coords, coords, angles),
    st.tuples(slots, slots),
    st.sampled_from(["reference", "position"]),
    st.sampled_from(["gcf", "kanayama"]),
    offsets,
    st.sampled_from([(2.0, 2.0), (1e3, 1e3), (0.1, 0.05)]),
)
def test_follower_tick_equals_the_numpy_pipeline(
    fresh: list[RobotState],
    weights: list[float],
    pose: tuple[float, float, float],
    own: tuple[float, float],
    consensus: str,
    law_name: str,
    d: float,
    limits: tuple[float, float],
) -> None:
    fresh.sort(key=lambda s: s.robot_id)
    ctl = GcfController(SCENARIO, FOLLOWER)
    ctl.weights = {j: weights[j - 1] for j in range(1, 7)}
    ctl.slot, ctl.d, ctl.by_reference = own, d, consensus == "reference"
    ctl.v_max, ctl.w_max = limits
    if law_name == "gcf":
        ctl.law = scalar.scalar_gcf_law(1.5, 2.0, 0.5, 0.4, 0.6, d)
        law = create_gcf_law(1.5, 2.0, 0.5, 0.4, 0.6, d)
    else:
        ctl.law = scalar.scalar_kanayama_law(1.5, 2.0, 0.5)
        law = create_kanayama_law(1.5, 2.0, 0.5)
    now = 10.0
    if fresh and sum(ctl.weights[s.robot_id] for s in fresh) <= 0:
        with pytest.raises(ValueError):
            _reference_tick(ctl, law, pose, fresh, now)
        with pytest.raises(ValueError):
            ctl.tick(pose, (0.0, 0.0), fresh, now)
        return
    # The sources as the fast path builds them, for the conditioning checks.
    sources = []
    for s in fresh:
        if ctl.by_reference:
            x, y = s.reference
            vx, vy = scalar.slot_velocity(s.formation, *s.slot, d)
        else:
            x, y = s.pose[:2]
            vx, vy = scalar.point_velocity(s.pose[2], *s.inputs, d)
        age = now - s.stamp
        th = scalar.wrap_angle(s.formation[0] + s.formation[2] * age)
        sources.append(
            (
                ctl.weights[s.robot_id],
                x + vx * age,
                y + vy * age,
                *s.slot,
                th,
                s.formation[1],
                s.formation[2],
            )
        )
    if fresh:
        assume(_conditioned(sources))
        _, _, rvx, rvy, frame = scalar.consensus_reference(sources, *own, d)
        assume(_leader_conditioned(rvx, rvy, frame[0], frame[2], d))
    ref = _reference_tick(ctl, law, pose, fresh, now)
    got = ctl.tick(pose, (0.0, 0.0), fresh, now)
    if ref is None:
        assert got is None
        return
    assert got is not None
    u, frame_ref, point_ref = ref
    # Inputs: rounding is relative to the coordinates they come from (errors of up to 1e3 m).
    scale = max(1.0, *(abs(c) for c in pose[:2]), *(abs(c) for s in sources for c in s[1:3]))
    assert all(abs(a - float(b)) <= TOL * scale for a, b in zip(got[0], u, strict=True))
    assert angle_close(got[1][0], float(frame_ref[0]))
    assert all_close(got[1][1:], [float(v) for v in frame_ref[1:]])
    assert all(abs(a - float(b)) <= TOL * scale for a, b in zip(got[2], point_ref, strict=True))


@SETTINGS
@given(st.tuples(coords, coords, angles), st.floats(0.0, 100.0))
def test_leader_tick_equals_the_numpy_pipeline(
    pose: tuple[float, float, float], now: float
) -> None:
    ctl = GcfController(SCENARIO, SCENARIO.path_leader)
    path = build_leader_law(SCENARIO)
    v, w = path(np.array(pose), now)
    u = saturate(np.array([[v], [w]]), ctl.v_max, ctl.w_max)[:, 0]
    got = ctl.tick(pose, (0.0, 0.0), [], now)
    assert got == ((float(u[0]), float(u[1])), (pose[2], float(u[0]), float(u[1])), pose[:2])
