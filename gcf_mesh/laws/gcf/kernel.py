"""The network model's followers, tick by tick, compiled with numba: what
:func:`~gcf_mesh.laws.gcf.simulate._run_network_numpy` (the reference) computes, robot by
robot in machine floats.

A tick of the reference is about 150 numpy calls on arrays of a few robots; their per-call
overhead, not the arithmetic, is its cost (about 50 us a tick at 10 robots in Python floats,
150 at 100 robots in numpy). Compiled, a follower's tick costs what its arithmetic costs.
The arithmetic is the reference's, operation for operation in the order of
:mod:`gcf_mesh.core.scalar` (which a test holds to the numpy core to 1e-12): IEEE doubles,
no ``fastmath`` (no reassociation, no fused multiply-add), Python's ``%`` on floats (numba
keeps its sign rule, as ``np.mod``), so it differs from the reference by rounding only, and
tests hold it to 1e-12 on every tick.

The path leader runs first, apart: its pose, its commands and what it publishes depend on
its own links and its path law alone (it hears nobody). A path law of constant inputs (a
circle, a line) runs compiled here (:func:`leader_ticks`); one with state (a goal,
waypoints) in Python floats (:func:`~gcf_mesh.laws.gcf.simulate._leader_run`), whatever
the law. :func:`follower_ticks` then takes what the leader published. :func:`measure_ticks`
measures a run's ``e_f`` and ``V`` (:func:`gcf_mesh.laws.slots.measure_slots` with Eq. 29).

Compiled once per machine: ``cache=True`` keeps the machine code in numba's cache (next to
this file in ``__pycache__``, or in the user's cache directory when the package is installed
read-only, or in ``NUMBA_CACHE_DIR``); the first run on a fresh machine compiles it (a few
seconds), every later process loads it. ``GCF_MESH_JIT=0`` runs the numpy reference instead
(:func:`~gcf_mesh.laws.gcf.simulate.jit_enabled`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.compiled import njit

__all__ = ["follower_ticks"]

_PI = math.pi
_TWO_PI = 2.0 * math.pi

# What a published state holds (simulate._STATE_FIELDS): stamp, point (x, y), its velocity,
# frame (theta, v, omega), slot (x, y).
_FIELDS = 10


@njit
def _wrap(angle: float) -> float:  # pragma: no cover - compiled
    """:func:`gcf_mesh.core.scalar.wrap_angle`."""
    w = _PI - (_PI - angle) % _TWO_PI
    if w <= -_PI:
        w += _TWO_PI
    return w


# The helpers below are each one step of gcf_mesh.core.scalar written once for every kernel
# that takes it; numba inlines such small compiled callees (the kernels run as fast as with
# them written out: tools/bench_sim.py --against).


@njit
def _clip(value: float, bound: float) -> float:  # pragma: no cover - compiled
    """:func:`gcf_mesh.core.scalar.clip`: NaN stays NaN."""
    if value < -bound:
        return -bound
    if value > bound:
        return bound
    return value


@njit
def _usable(
    got: int, k: int, window: int, times: NDArray[np.float64], max_age: float
) -> bool:  # pragma: no cover - compiled
    """Whether the message of tick ``got`` (-1: none) a receiver holds at tick ``k`` is
    usable: within the ``window`` of ticks that can be fresh, and at most ``max_age`` [s]
    old."""
    return got >= 0 and k - got < window and times[k] - times[got] <= max_age


@njit
def _rk4_pose(
    x: float, y: float, th: float, v: float, omega: float, d: float, dt: float
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """:func:`gcf_mesh.core.scalar.rk4_pose`: the pose ``(x, y, th)`` advanced ``dt`` [s]
    by one RK4 step at ``(v, omega)``."""
    step = dt * omega
    t0, t1, t2 = th + 0.0 * step, th + 0.5 * step, th + 1.0 * step
    c0, c1, c2 = math.cos(t0), math.cos(t1), math.cos(t2)
    s0, s1, s2 = math.sin(t0), math.sin(t1), math.sin(t2)
    dw = d * omega
    h = dt / 6.0
    x = x + h * ((v * c0 - dw * s0) + 4.0 * (v * c1 - dw * s1) + (v * c2 - dw * s2))
    y = y + h * ((v * s0 + dw * c0) + 4.0 * (v * s1 + dw * c1) + (v * s2 + dw * c2))
    return x, y, _wrap(t2)


@njit
def _plant(
    x: float,
    y: float,
    th: float,
    v: float,
    omega: float,
    v_max: float,
    w_max: float,
    d: float,
    physics_dt: float,
    substeps: int,
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """The plant's tick of one robot: the command ``(v, omega)`` it holds saturated, over
    ``substeps`` RK4 steps of ``physics_dt`` [s] from the pose ``(x, y, th)``."""
    v, omega = _clip(v, v_max), _clip(omega, w_max)
    for _ in range(substeps):
        x, y, th = _rk4_pose(x, y, th, v, omega, d, physics_dt)
    return x, y, th


@njit
def _point_velocity(
    c: float, s: float, v: float, omega: float, d: float
) -> tuple[float, float]:  # pragma: no cover - compiled
    """:func:`gcf_mesh.core.scalar.point_velocity` at the heading whose cosine and sine are
    ``c``, ``s`` (its callers have them)."""
    dw = d * omega
    return v * c - dw * s, v * s + dw * c


@njit
def _slot_velocity(
    c: float, s: float, speed: float, turn: float, slot_x: float, slot_y: float, d: float
) -> tuple[float, float]:  # pragma: no cover - compiled
    """:func:`gcf_mesh.core.scalar.slot_velocity` of the slot ``(slot_x, slot_y)`` in the
    frame ``(theta, speed, turn)``, ``c``, ``s`` the cosine and sine of ``theta``."""
    vx, vy = _point_velocity(c, s, speed, turn, d)
    return vx - turn * (s * slot_x + c * slot_y), vy + turn * (c * slot_x - s * slot_y)


@njit
def _tracking_error(
    x: float, y: float, th: float, ref_x: float, ref_y: float, heading: float
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """Eq. 24 (:func:`gcf_mesh.core.scalar.tracking_error`): the virtual leader
    ``(ref_x, ref_y, heading)`` in the frame of the robot at ``(x, y, th)``."""
    c, s = math.cos(th), math.sin(th)
    dx, dy = ref_x - x, ref_y - y
    return c * dx + s * dy, -s * dx + c * dy, _wrap(heading - th)


@njit
def _publish(
    out: NDArray[np.float64],
    stamp: float,
    x: float,
    y: float,
    vx: float,
    vy: float,
    theta: float,
    speed: float,
    turn: float,
    slot_x: float,
    slot_y: float,
) -> None:  # pragma: no cover - compiled
    """Write a published state into ``out`` ``(10,)``, in simulate._STATE_FIELDS' order."""
    out[0], out[1], out[2], out[3], out[4] = stamp, x, y, vx, vy
    out[5], out[6], out[7], out[8], out[9] = theta, speed, turn, slot_x, slot_y


@njit
def _republish(
    out: NDArray[np.float64],
    before: NDArray[np.float64],
    slot_x: float,
    slot_y: float,
    by_reference: bool,
    x: float,
    y: float,
    th: float,
    d: float,
) -> None:  # pragma: no cover - compiled
    """A robot that brakes republishes its last state ``before`` into ``out``, with its
    slot ``(slot_x, slot_y)`` now: its reference point (its slot's velocity recomputed if
    the slot changed), or (``by_reference`` false) the pose ``(x, y, th)`` it believes it
    has, at rest."""
    out[:] = before
    out[8], out[9] = slot_x, slot_y
    if by_reference:
        if slot_x != before[8] or slot_y != before[9]:
            theta, speed, turn = before[5], before[6], before[7]
            c, s = math.cos(theta), math.sin(theta)
            out[3], out[4] = _slot_velocity(c, s, speed, turn, slot_x, slot_y, d)
    else:
        out[1], out[2] = x, y
        out[3], out[4] = _point_velocity(math.cos(th), math.sin(th), 0.0, 0.0, d)


@njit
def follower_ticks(
    times: NDArray[np.float64],
    start: NDArray[np.float64],
    slot_table: NDArray[np.float64],
    phase: NDArray[np.int64],
    v_max: NDArray[np.float64],
    w_max: NDArray[np.float64],
    fol: NDArray[np.int64],
    starts: NDArray[np.int64],
    send: NDArray[np.int64],
    weight: NDArray[np.float64],
    ideal: bool,
    pose_link: NDArray[np.int32],
    command_link: NDArray[np.int32],
    state_link: NDArray[np.int32],
    lead: int,
    lead_pub: NDArray[np.float64],
    gains: NDArray[np.float64],
    gcf: bool,
    by_reference: bool,
    window: int,
    substeps: int,
    out_poses: NDArray[np.float64],
    out_inputs: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled; tests compare it with the reference
    """Every follower's every tick of the network model, into ``out_poses`` ``(T, N, 3)``
    and ``out_inputs`` ``(T, N, 2)`` (the path leader's columns are the caller's).

    Parameters
    ----------
    times : (T,) tick times [s].
    start : (N, 3) start poses.
    slot_table : (P, N, 2) [m] the slots of each formation of the run; ``phase`` ``(T,)``
        the one in force at each tick (row 0: the one the robots announce on start).
    v_max, w_max : (N,) input limits [m/s], [rad/s].
    fol : (M,) the followers' indices; ``starts`` ``(M + 1,)`` each one's first edge (and
        the end); ``send`` ``(E,)``, ``weight`` ``(E,)`` each edge's sender and weight.
    ideal : an ideal network: at tick ``k`` each robot holds its pose of tick ``k``, the
        plant its command of tick ``k``, a follower its neighbours' states of tick ``k - 1``
        (the link arrays are not read). Otherwise ``pose_link``, ``command_link`` ``(N, T)``
        hold the newest pose each robot holds from the plant, and command the plant holds
        from it (the tick it was sent; -1: none), and ``state_link`` ``(E, T)`` the newest
        state each edge's follower holds from its sender.
    lead : the path leader's index; ``lead_pub`` ``(T + 1, 10)`` what it published (row 0:
        its start announcement, row ``k + 1``: at tick ``k``).
    gains : ``(d, max_age, k_x, k_y, k_theta, k_a, k_b / k_a, physics_dt, dt)`` [m, s, ...].
    gcf : Eq. 28 (else Kanayama's law); ``by_reference``: robots publish their reference
        point (else their position).
    window : ticks beyond which nothing can be fresh (simulate._fresh_window).
    substeps : RK4 steps of ``physics_dt`` a tick.
    """
    d, max_age = gains[0], gains[1]
    k_x, k_y, k_theta, k_a, ratio = gains[2], gains[3], gains[4], gains[5], gains[6]
    physics_dt, dt = gains[7], gains[8]
    ticks = times.size
    n = start.shape[0]
    ring = window + 1
    # What each robot published, by tick + 1 (row 0: its start announcement), a ring of the
    # rows that can still be fresh, as the reference keeps it.
    pub = np.empty((ring, n, _FIELDS))
    for i in range(n):
        x, y, th = start[i, 0], start[i, 1], start[i, 2]
        sx, sy = slot_table[0, i, 0], slot_table[0, i, 1]
        _publish(pub[0, i], -dt, x, y, 0.0, 0.0, th, 0.0, 0.0, sx, sy)
    pub[0, lead] = lead_pub[0]
    # A state as the followers that hold it this tick use it, extrapolated (sin and cos of
    # its heading, its point), computed by the first edge that reads it: ``seen`` is the
    # tick it was, ``fresh`` whether it is (most states are read by several followers).
    seen = np.full((ring, n), -1, dtype=np.int64)
    fresh = np.zeros((ring, n), dtype=np.bool_)
    held = np.empty((ring, n, 4))
    poses = start.copy()  # the plant's
    cmd = np.zeros((n, 2))  # each robot's last command, along which it advances its pose
    for k in range(ticks):
        t = times[k]
        slots = slot_table[phase[k]]
        now, nxt = k % ring, (k + 1) % ring
        for m in range(fol.size):
            i = fol[m]
            out_poses[k, i, 0] = poses[i, 0]
            out_poses[k, i, 1] = poses[i, 1]
            out_poses[k, i, 2] = poses[i, 2]

            # Its pose: the newest the plant sent it, advanced by its age along its last
            # command (scalar.rk4_pose).
            has_pose = False
            x = y = th = 0.0
            got = k if ideal else pose_link[i, k]
            if _usable(got, k, window, times, max_age):
                has_pose = True
                x, y, th = out_poses[got, i, 0], out_poses[got, i, 1], out_poses[got, i, 2]
                age = t - times[got]
                if age > 0:
                    x, y, th = _rk4_pose(x, y, th, cmd[i, 0], cmd[i, 1], d, age)

            acted = False
            v = w_ = 0.0
            own_x, own_y = slots[i, 0], slots[i, 1]
            if has_pose:
                # The consensus (scalar.consensus_reference) over its fresh states.
                deg = sin_sum = cos_sum = speed_sum = turn_sum = 0.0
                px = py = sx = sy = 0.0
                for e in range(starts[m], starts[m + 1]):
                    sent = k - 1 if ideal else state_link[e, k]
                    if k - sent >= window:
                        continue
                    r, j = (sent + 1) % ring, send[e]
                    if seen[r, j] != k:  # the first edge this tick to read this state
                        seen[r, j] = k
                        st = pub[r, j]
                        age = t - st[0]
                        fresh[r, j] = age <= max_age
                        if age <= max_age:  # extrapolated by its age (control.extrapolate)
                            theta = _wrap(st[5] + st[7] * age)
                            held[r, j, 0] = math.sin(theta)
                            held[r, j, 1] = math.cos(theta)
                            held[r, j, 2] = st[1] + st[3] * age
                            held[r, j, 3] = st[2] + st[4] * age
                    if fresh[r, j]:
                        a = weight[e]
                        st, ext = pub[r, j], held[r, j]
                        deg += a
                        sin_sum += a * ext[0]
                        cos_sum += a * ext[1]
                        speed_sum += a * st[6]
                        turn_sum += a * st[7]
                        px += a * ext[2]
                        py += a * ext[3]
                        sx += a * st[8]
                        sy += a * st[9]
                if deg > 0.0:
                    acted = True
                    theta = math.atan2(sin_sum, cos_sum)
                    speed, turn = speed_sum / deg, turn_sum / deg
                    dx, dy = own_x - sx / deg, own_y - sy / deg
                    c, s_ = math.cos(theta), math.sin(theta)
                    ref_x = px / deg + (c * dx - s_ * dy)
                    ref_y = py / deg + (s_ * dx + c * dy)
                    vx, vy = _slot_velocity(c, s_, speed, turn, own_x, own_y, d)
                    # The virtual leader (scalar.virtual_leader).
                    dw = d * turn
                    speed2 = vx * vx + vy * vy
                    if speed2 < 1e-12:
                        v_v = 0.0
                        virtual = _wrap(theta)
                    else:
                        v_abs = speed2 - dw * dw
                        v_abs = math.sqrt(0.0 if v_abs < 0.0 else v_abs)
                        course = math.atan2(vy, vx)
                        v_v = v_abs if math.cos(course - theta) >= 0.0 else -v_abs
                        virtual = _wrap(course - math.atan2(dw, v_v))
                    x_e, y_e, th_e = _tracking_error(x, y, th, ref_x, ref_y, virtual)
                    if gcf:  # Eq. 28 (scalar.scalar_gcf_law), grouped as there
                        sin_e, cos_e = math.sin(th_e), math.cos(th_e)
                        w_ = (
                            turn
                            + v_v * k_y * k_a * (y_e + d * sin_e + k_theta * th_e)
                            + ratio * sin_e
                        )
                        v = v_v * cos_e + k_x * (x_e - d * (1.0 - cos_e)) - k_theta * th_e * w_
                    else:  # scalar.scalar_kanayama_law
                        v = v_v * math.cos(th_e) + k_x * x_e
                        w_ = turn + v_v * (k_y * y_e + k_theta * math.sin(th_e))
                    v, w_ = _clip(v, v_max[i]), _clip(w_, w_max[i])
                    out = pub[nxt, i]
                    if by_reference:  # its reference point, moving at its slot's velocity
                        _publish(out, t, ref_x, ref_y, vx, vy, theta, speed, turn, own_x, own_y)
                    else:  # its position, moving as its inputs drive it
                        vx, vy = _point_velocity(math.cos(th), math.sin(th), v, w_, d)
                        _publish(out, t, x, y, vx, vy, theta, speed, turn, own_x, own_y)
            out_inputs[k, i, 0] = v
            out_inputs[k, i, 1] = w_
            cmd[i, 0] = v
            cmd[i, 1] = w_

            if not acted:
                # It brakes and republishes its last estimate (stamp, frame; its reference
                # point, or its pose as it believes it, or its start pose without one).
                if not has_pose:
                    x, y, th = start[i, 0], start[i, 1], start[i, 2]
                _republish(pub[nxt, i], pub[now, i], own_x, own_y, by_reference, x, y, th, d)

            # The plant: the newest command it holds, unless older than max_age.
            v = w_ = 0.0
            got = k if ideal else command_link[i, k]
            if _usable(got, k, window, times, max_age):
                v, w_ = out_inputs[got, i, 0], out_inputs[got, i, 1]
            x, y, th = poses[i, 0], poses[i, 1], poses[i, 2]
            x, y, th = _plant(x, y, th, v, w_, v_max[i], w_max[i], d, physics_dt, substeps)
            poses[i, 0], poses[i, 1], poses[i, 2] = x, y, th
        pub[nxt, lead] = lead_pub[k + 1]


@njit
def measure_ticks(
    times: NDArray[np.float64],
    poses: NDArray[np.float64],
    inputs: NDArray[np.float64],
    lead: int,
    fol: NDArray[np.int64],
    slots: NDArray[np.float64],
    gains: NDArray[np.float64],
    e_f: NDArray[np.float64],
    value: NDArray[np.float64],
    points: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled; tests compare it with the reference
    """:func:`gcf_mesh.laws.slots.measure_slots` with Eq. 29 (:func:`~gcf_mesh.laws.gcf.
    meter.paper_lyapunov`), tick by tick: each follower's ``e_f`` (Eq. 32), ``V`` and true
    slot point against the virtual leader of its true slot (:mod:`gcf_mesh.core.metrics`).

    Parameters
    ----------
    times : (T,) [s]; ``poses`` ``(T, 3, N)``, ``inputs`` ``(T, 2, N)`` as the run has them.
    lead, fol : the path leader's index; the followers' ``(M,)``, in index order.
    slots : (M, 2) [m] the followers' slots.
    gains : ``(d, k_theta, k_y)``.
    e_f, value : (T, M) written; ``points`` ``(T, M, 2)`` written.
    """
    d, k_theta, k_y = gains[0], gains[1], gains[2]
    for k in range(times.size):
        x_l, y_l, th_l = poses[k, 0, lead], poses[k, 1, lead], poses[k, 2, lead]
        v_l, w_l = inputs[k, 0, lead], inputs[k, 1, lead]
        # metrics.true_reference: the slot's point and velocity under the leader's motion.
        c, s_ = math.cos(th_l), math.sin(th_l)
        dw = d * w_l
        grow = 1.0 + math.exp(-times[k])
        for m in range(fol.size):
            i = fol[m]
            sx, sy = slots[m, 0], slots[m, 1]
            ref_x = x_l + c * sx - s_ * sy
            ref_y = y_l + s_ * sx + c * sy
            vx, vy = _slot_velocity(c, s_, v_l, w_l, sx, sy, d)
            # control.virtual_leader; not a helper shared with follower_ticks: this guard
            # takes a NaN under the root to 0, theirs (as numpy's maximum) keeps it, so on
            # NaN or infinite inputs the two differ.
            speed2 = vx * vx + vy * vy
            if speed2 < 1e-12:
                heading = _wrap(th_l)
            else:
                v_abs = speed2 - dw * dw
                v_abs = math.sqrt(v_abs if v_abs > 0.0 else 0.0)
                course = math.atan2(vy, vx)
                v_v = v_abs if math.cos(course - th_l) >= 0.0 else -v_abs
                heading = _wrap(course - math.atan2(dw, v_v))
            x, y, th = poses[k, 0, i], poses[k, 1, i], poses[k, 2, i]
            x_e, y_e, th_e = _tracking_error(x, y, th, ref_x, ref_y, heading)
            dist = math.hypot(x_e, y_e)  # metrics.formation_error
            e_f[k, m] = -dist if x_e < 0.0 else dist
            cos_e = math.cos(th_e)  # metrics.lyapunov
            a = x_e - d * (1.0 - cos_e)
            b = y_e + d * math.sin(th_e) + k_theta * th_e
            value[k, m] = grow * (0.5 * a**2 + 0.5 * b**2 + (1.0 - cos_e) / k_y)
            points[k, m, 0] = ref_x
            points[k, m, 1] = ref_y


@njit
def leader_ticks(
    times: NDArray[np.float64],
    start: NDArray[np.float64],
    slots: NDArray[np.float64],
    phase: NDArray[np.int64],
    ideal: bool,
    pose_got: NDArray[np.int32],
    command_got: NDArray[np.int32],
    command: NDArray[np.float64],
    bounds: NDArray[np.float64],
    gains: NDArray[np.float64],
    by_reference: bool,
    window: int,
    substeps: int,
    poses: NDArray[np.float64],
    inputs: NDArray[np.float64],
    pub: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled; tests compare it with the reference
    """The path leader's run under a path law of constant inputs (a circle, a line):
    :func:`~gcf_mesh.laws.gcf.simulate._leader_run` compiled.

    Parameters
    ----------
    times : (T,) [s]; ``start`` ``(3,)`` its start pose; ``slots`` ``(P, 2)`` its slot in
        each formation, ``phase`` ``(T,)`` the one in force.
    ideal : an ideal network (``pose_got``, ``command_got`` not read); otherwise they are
        ``(T,)``: the newest pose it holds, and command the plant holds from it.
    command : ``(v, omega)`` its path law's constant inputs; ``bounds`` ``(v_max, omega_max)``.
    gains : ``(d, max_age, physics_dt, dt)``.
    poses, inputs : (T, 3), (T, 2) written: its plant's poses and its commands; ``pub``
        ``(T + 1, 10)`` written: what it published (row 0: its start announcement).
    """
    d, max_age, physics_dt, dt = gains[0], gains[1], gains[2], gains[3]
    v_max, w_max = bounds[0], bounds[1]
    x, y, th = start[0], start[1], start[2]
    _publish(pub[0], -dt, x, y, 0.0, 0.0, th, 0.0, 0.0, slots[0, 0], slots[0, 1])
    cmd_v = cmd_w = 0.0
    for k in range(times.size):
        t = times[k]
        poses[k, 0], poses[k, 1], poses[k, 2] = x, y, th
        own_x, own_y = slots[phase[k], 0], slots[phase[k], 1]
        got = k if ideal else pose_got[k]
        out = pub[k + 1]
        v = w_ = 0.0
        if _usable(got, k, window, times, max_age):
            mx, my, mth = poses[got, 0], poses[got, 1], poses[got, 2]
            age = t - times[got]
            if age > 0:  # advanced along its last command
                mx, my, mth = _rk4_pose(mx, my, mth, cmd_v, cmd_w, d, age)
            v, w_ = _clip(command[0], v_max), _clip(command[1], w_max)  # its path law
            c, s_ = math.cos(mth), math.sin(mth)
            if by_reference:  # the frame (mth, v, w_)
                vx, vy = _slot_velocity(c, s_, v, w_, own_x, own_y, d)
            else:
                vx, vy = _point_velocity(c, s_, v, w_, d)
            _publish(out, t, mx, my, vx, vy, mth, v, w_, own_x, own_y)
        else:  # it brakes and republishes its last estimate, or its start pose
            _republish(out, pub[k], own_x, own_y, by_reference, start[0], start[1], start[2], d)
        inputs[k, 0], inputs[k, 1] = v, w_
        cmd_v, cmd_w = v, w_
        # The plant: the newest command it holds, unless older than max_age.
        got = k if ideal else command_got[k]
        v = w_ = 0.0
        if _usable(got, k, window, times, max_age):
            v, w_ = inputs[got, 0], inputs[got, 1]
        x, y, th = _plant(x, y, th, v, w_, v_max, w_max, d, physics_dt, substeps)
