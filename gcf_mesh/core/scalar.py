"""One robot's control tick in plain Python floats: the fast path of a robot process.

The numpy functions of :mod:`gcf_mesh.core.control` and :mod:`gcf_mesh.core.kinematics`
are the reference: they work on arrays of any number of robots, and the in-process
simulator runs them. A robot process computes for one robot, where numpy's per-call overhead
(microseconds per operation on arrays of one or a handful of elements) is most of the cost.
The functions here compute the same mathematics for one robot with the :mod:`math` module,
operation for operation in the reference's order, so that they agree with it to rounding
(a unit test holds them to ``1e-12`` on random inputs); where the reference is
ill-conditioned (a consensus of opposite headings, a reference at the threshold of being at
rest) both are equally arbitrary.

Like the rest of the core: pure, no I/O, no clock. Units: positions [m], angles [rad],
speeds [m/s], turn rates [rad/s], times [s]; a pose is ``(x, y, theta)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from gcf_mesh.core.gains import check_gcf_gains, check_kanayama_gains

__all__ = [
    "MIN_SEPARATION",
    "Frame",
    "Pose",
    "ScalarLaw",
    "Source",
    "clip",
    "consensus_reference",
    "extrapolate_source",
    "follower_inputs",
    "lpsi_inputs",
    "lpsi_slot",
    "point_velocity",
    "rk4_pose",
    "saturate",
    "scalar_gcf_law",
    "scalar_kanayama_law",
    "slot_velocity",
    "tracking_error",
    "virtual_leader",
    "wrap_angle",
]

Pose = tuple[float, float, float]
"""``(x [m], y [m], theta [rad])``."""

Frame = tuple[float, float, float]
"""A formation-frame estimate ``(theta_F [rad], v_F [m/s], omega_F [rad/s])``."""

Source = tuple[float, float, float, float, float, float, float, float]
"""One neighbour in the consensus: ``(a_ij, x_j [m], y_j [m], s_jx [m], s_jy [m],
theta_Fj [rad], v_Fj [m/s], omega_Fj [rad/s])``: its weight, its point ``x_j`` (already
extrapolated to now), its slot and its formation-frame estimate (likewise)."""

ScalarLaw = Callable[[float, float, float, float, float], tuple[float, float]]
"""``law(x_e [m], y_e [m], theta_e [rad], v_v [m/s], omega_v [rad/s]) -> (v, omega)``,
unsaturated: :data:`gcf_mesh.core.control.TrackingLaw` for one robot."""

_PI = math.pi
_TWO_PI = 2.0 * math.pi


def wrap_angle(angle: float) -> float:
    """``angle`` [rad] wrapped to (-pi, pi], as :func:`gcf_mesh.core.kinematics.wrap_angle`
    (``pi - mod(pi - a, 2 pi)``, the one case where ``mod`` rounds up to ``2 pi`` folded
    back)."""
    w = _PI - (_PI - angle) % _TWO_PI
    return w + _TWO_PI if w <= -_PI else w


def clip(value: float, bound: float) -> float:
    """``value`` clipped to ``[-bound, bound]`` (``bound >= 0``); NaN stays NaN, as with
    ``np.clip``."""
    if value < -bound:
        return -bound
    if value > bound:
        return bound
    return value


def saturate(v: float, omega: float, v_max: float, omega_max: float) -> tuple[float, float]:
    """``v`` [m/s] clipped to ``+-v_max`` and ``omega`` [rad/s] to ``+-omega_max``
    (:func:`gcf_mesh.core.kinematics.saturate`)."""
    return clip(v, v_max), clip(omega, omega_max)


def point_velocity(theta: float, v: float, omega: float, d: float) -> tuple[float, float]:
    """Velocity [m/s] of the point ``d`` [m] ahead of the axle of a unicycle at heading
    ``theta`` [rad] driven at ``v`` [m/s], ``omega`` [rad/s] (Eq. 19)."""
    c, s = math.cos(theta), math.sin(theta)
    dw = d * omega
    return v * c - dw * s, v * s + dw * c


def rk4_pose(x: float, y: float, theta: float, v: float, omega: float, d: float, dt: float) -> Pose:
    """One pose advanced ``dt`` [s] by RK4 with ``(v, omega)`` held constant, heading
    wrapped: :func:`gcf_mesh.core.kinematics.rk4_step` for one robot (stages at the exact
    headings ``theta + omega dt (0, 1/2, 1)``, weights 1, 4, 1)."""
    step = dt * omega
    t0, t1, t2 = theta + 0.0 * step, theta + 0.5 * step, theta + 1.0 * step
    c0, c1, c2 = math.cos(t0), math.cos(t1), math.cos(t2)
    s0, s1, s2 = math.sin(t0), math.sin(t1), math.sin(t2)
    dw = d * omega
    h = dt / 6.0
    x1 = x + h * ((v * c0 - dw * s0) + 4.0 * (v * c1 - dw * s1) + (v * c2 - dw * s2))
    y1 = y + h * ((v * s0 + dw * c0) + 4.0 * (v * s1 + dw * c1) + (v * s2 + dw * c2))
    return x1, y1, wrap_angle(t2)


def slot_velocity(frame: Frame, slot_x: float, slot_y: float, d: float) -> tuple[float, float]:
    """Velocity [m/s] of a slot ``(slot_x, slot_y)`` [m] under rigid motion of the formation
    frame ``frame`` (its origin the path leader's off-axis point, ``d`` [m] ahead of its
    axle): :func:`gcf_mesh.core.control.slot_velocity` for one slot."""
    theta, speed, turn = frame
    c, s = math.cos(theta), math.sin(theta)
    rx = c * slot_x - s * slot_y
    ry = s * slot_x + c * slot_y
    dw = d * turn
    return (speed * c - dw * s) - turn * ry, (speed * s + dw * c) + turn * rx


def extrapolate_source(
    x: float, y: float, vx: float, vy: float, frame: Frame, age: float
) -> tuple[float, float, Frame]:
    """A sender's point ``(x, y)`` [m] and frame ``age`` [s] ahead, at constant velocity
    ``(vx, vy)`` [m/s] and constant frame turn rate (:func:`gcf_mesh.core.control.
    extrapolate` for one sender)."""
    theta, speed, turn = frame
    return x + vx * age, y + vy * age, (wrap_angle(theta + turn * age), speed, turn)


def consensus_reference(
    sources: Sequence[Source], own_x: float, own_y: float, d: float
) -> tuple[float, float, float, float, Frame]:
    """The consensus reference of one follower whose slot is ``(own_x, own_y)`` [m] (Eq. 13
    on unicycles, :func:`gcf_mesh.core.control.consensus_reference` for ``M = 1``).

    Returns its reference point ``(x, y)`` [m], that point's velocity ``(vx, vy)`` [m/s]
    and the follower's formation-frame estimate (the weighted circular mean of the sources'
    headings, the weighted means of their speeds and turn rates). ``ValueError`` if the
    weights (``>= 0``) do not have a positive sum.
    """
    deg = sin_sum = cos_sum = speed_sum = turn_sum = 0.0
    px = py = sx = sy = 0.0
    for a, x, y, slot_x, slot_y, theta, speed, turn in sources:
        deg += a
        sin_sum += a * math.sin(theta)
        cos_sum += a * math.cos(theta)
        speed_sum += a * speed
        turn_sum += a * turn
        px += a * x
        py += a * y
        sx += a * slot_x
        sy += a * slot_y
    if deg <= 0:
        raise ValueError("every follower needs at least one neighbour with positive weight")
    theta = math.atan2(sin_sum, cos_sum)
    frame = (theta, speed_sum / deg, turn_sum / deg)
    dx, dy = own_x - sx / deg, own_y - sy / deg
    c, s = math.cos(theta), math.sin(theta)
    ref_x = px / deg + (c * dx - s * dy)
    ref_y = py / deg + (s * dx + c * dy)
    vx, vy = slot_velocity(frame, own_x, own_y, d)
    return ref_x, ref_y, vx, vy, frame


def virtual_leader(
    x: float, y: float, vx: float, vy: float, theta_f: float, turn: float, d: float
) -> tuple[Pose, float, float]:
    """The virtual leader (Eq. 21) of a reference at ``(x, y)`` [m] moving at ``(vx, vy)``
    [m/s] in a frame of heading ``theta_f`` [rad] turning at ``turn`` [rad/s]: its pose,
    ``v_v`` [m/s] and ``omega_v`` [rad/s] (:func:`gcf_mesh.core.control.virtual_leader`
    for one reference: tracked in reverse when moving against ``theta_f``, heading
    ``theta_f`` at rest)."""
    speed2 = vx * vx + vy * vy
    dw = d * turn
    if speed2 < 1e-12:
        return (x, y, wrap_angle(theta_f)), 0.0, turn
    v_abs = math.sqrt(max(speed2 - dw * dw, 0.0))
    course = math.atan2(vy, vx)
    v_v = v_abs if math.cos(course - theta_f) >= 0.0 else -v_abs
    return (x, y, wrap_angle(course - math.atan2(dw, v_v))), v_v, turn


def tracking_error(follower: Pose, virtual: Pose) -> Pose:
    """Eq. 24: ``virtual``'s pose in ``follower``'s frame, ``(x_e ahead [m], y_e left [m],
    theta_e [rad] wrapped to (-pi, pi])`` (:func:`gcf_mesh.core.control.tracking_error`)."""
    x, y, theta = follower
    c, s = math.cos(theta), math.sin(theta)
    dx = virtual[0] - x
    dy = virtual[1] - y
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(virtual[2] - theta)


def scalar_gcf_law(
    k_x: float, k_y: float, k_theta: float, k_a: float, k_b: float, d: float
) -> ScalarLaw:
    """Eq. 28 for one robot, :func:`gcf_mesh.core.control.create_gcf_law`'s formula (and
    its checks of the gains: ``ValueError`` likewise)."""
    check_gcf_gains(k_x, k_y, k_theta, k_a, k_b, d)  # the reference's checks of the gains
    ratio = k_b / k_a

    def law(x_e: float, y_e: float, th_e: float, v_v: float, omega_v: float) -> tuple[float, float]:
        sin_e, cos_e = math.sin(th_e), math.cos(th_e)
        # Grouped as in the reference: ((v_v * k_y) * k_a) * (...).
        omega = omega_v + v_v * k_y * k_a * (y_e + d * sin_e + k_theta * th_e) + ratio * sin_e
        v = v_v * cos_e + k_x * (x_e - d * (1.0 - cos_e)) - k_theta * th_e * omega
        return v, omega

    return law


def scalar_kanayama_law(k_x: float, k_y: float, k_theta: float) -> ScalarLaw:
    """Kanayama's law for one robot, :func:`gcf_mesh.core.control.create_kanayama_law`'s
    formula (and checks)."""
    check_kanayama_gains(k_x, k_y, k_theta)

    def law(x_e: float, y_e: float, th_e: float, v_v: float, omega_v: float) -> tuple[float, float]:
        v = v_v * math.cos(th_e) + k_x * x_e
        omega = omega_v + v_v * (k_y * y_e + k_theta * math.sin(th_e))
        return v, omega

    return law


def follower_inputs(
    pose: Pose,
    sources: Sequence[Source],
    own_x: float,
    own_y: float,
    law: ScalarLaw,
    d: float,
) -> tuple[tuple[float, float], Frame, tuple[float, float]]:
    """One follower's tick, fused: the consensus reference of ``sources`` for its slot
    ``(own_x, own_y)`` [m], the virtual leader, the tracking error from ``pose`` and
    ``law``'s unsaturated inputs.

    Returns ``((v [m/s], omega [rad/s]), frame, (ref_x, ref_y) [m])``: the inputs, the
    follower's formation-frame estimate and its reference point (what it publishes).
    """
    ref_x, ref_y, vx, vy, frame = consensus_reference(sources, own_x, own_y, d)
    virtual, v_v, omega_v = virtual_leader(ref_x, ref_y, vx, vy, frame[0], frame[2], d)
    x_e, y_e, th_e = tracking_error(pose, virtual)
    return law(x_e, y_e, th_e, v_v, omega_v), frame, (ref_x, ref_y)


MIN_SEPARATION = 1e-9
"""Below this separation [m] l-psi's bearing is undefined: the bearing term is left out (the
follower's point sits on its leader's axle centre, which only a collision reaches)."""


def lpsi_slot(slot_x: float, slot_y: float, d: float) -> tuple[float, float]:
    """``(l_d [m], psi_d [rad])`` of a slot ``(slot_x, slot_y)`` [m] relative to the leader's
    point in its frame: :func:`gcf_mesh.core.lpsi.slot_separation_bearing` for one slot."""
    return math.hypot(slot_x + d, slot_y), math.atan2(slot_y, slot_x + d)


def lpsi_inputs(
    leader: tuple[float, float, float],
    leader_inputs: tuple[float, float],
    follower: tuple[float, float, float],
    l_d: float,
    psi_d: float,
    a1: float,
    a2: float,
    d: float,
) -> tuple[float, float]:
    """:func:`gcf_mesh.core.lpsi.lpsi_inputs` (Desai's separation-bearing law) for one
    leader-follower pair, in floats: ``(v, omega)`` unsaturated."""
    if d <= 0.0:
        raise ValueError(f"l-psi needs the off-axis distance d > 0, got {d}")
    xl, yl, th_l = leader
    v_l, w_l = leader_inputs
    dx = follower[0] - (xl - d * math.cos(th_l))
    dy = follower[1] - (yl - d * math.sin(th_l))
    sep = math.hypot(dx, dy)
    psi = wrap_angle(math.atan2(dy, dx) - th_l)
    gamma = wrap_angle(th_l + psi - follower[2])
    bearing_error = wrap_angle(psi_d - psi) if sep > MIN_SEPARATION else 0.0
    rho = a1 * (l_d - sep) + v_l * math.cos(psi)
    sigma = a2 * sep * bearing_error - v_l * math.sin(psi) + sep * w_l
    c, s = math.cos(gamma), math.sin(gamma)
    return rho * c - sigma * s, (rho * s + sigma * c) / d
