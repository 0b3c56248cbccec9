"""What a formation slot asks of its robot: the speed and turn rate a follower needs to hold
its slot while the formation moves rigidly, in plain Python (a robot process parses its
scenario, and so runs this, without numpy; a unit test holds it to the numpy virtual leader
of :mod:`gcf_mesh.core.control`).

The formation frame's origin is the path leader's off-axis point; when the leader drives at
``(v, omega)`` a slot ``s = (s_x, s_y)`` (formation frame: ``x`` forward, ``y`` left) moves
at ``pdot = v e + d omega e_perp + omega J s``, in the frame ``(v - omega s_y,
d omega + omega s_x)``. The unicycle whose off-axis point has that velocity while turning at
``omega`` (the slot's virtual leader, Eq. 21) drives at

    v_s = sqrt(|pdot|^2 - (d omega)^2) = sqrt((v - omega s_y)^2 + omega^2 s_x (s_x + 2 d))

and turns at ``omega``: what the follower must do to stay on its slot once it is there (the
steady state; catching up from elsewhere asks for more, and is allowed to saturate). On a
circle to the left (``omega > 0``) a slot on the right (``s_y < 0``) needs ``v + omega
|s_y|``: the outer slots of a wide formation need more than the leader.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["slot_demands", "slot_speed", "turn_rate_limit"]

Point = tuple[float, float]
"""``(x [m], y [m])``."""

Motion = tuple[float, float]
"""``(v [m/s], omega [rad/s])``: the path leader's inputs."""


def slot_speed(slot: Point, v: float, omega: float, d: float) -> float:
    """Forward speed ``|v_s|`` [m/s] a follower needs to hold ``slot`` [m] (formation frame)
    while the path leader drives at ``v`` [m/s], ``omega`` [rad/s] (module docstring);
    ``d`` [m] the robots' axle offset. The slot at the origin (the path leader's) gives
    ``|v|``."""
    sx, sy = slot
    along = v - omega * sy
    square = along * along + omega * omega * sx * (sx + 2.0 * d)
    # Negative only by a hair, for a slot within 2 d behind the origin (virtual_leader's max).
    return math.sqrt(max(square, 0.0))


def slot_demands(
    slots: Sequence[Point], motions: Sequence[Motion], d: float
) -> list[tuple[float, float]]:
    """What each slot asks of its robot over the leader's motions.

    Parameters
    ----------
    slots : ``(N, 2)`` [m] the robots' slots, formation frame, path leader at the origin.
    motions : ``(K, 2)`` the path leader's steady inputs ``(v [m/s], omega [rad/s])`` over
        the run (a circle or a line: one; ``K >= 1``).
    d : [m] the robots' axle offset (Eq. 19).

    Returns
    -------
    ``(N, 2)``: per slot, the largest forward speed [m/s] (:func:`slot_speed`) and the
    largest turn rate ``|omega|`` [rad/s] it needs over the motions.
    """
    if not motions:
        raise ValueError("expected at least one motion of the path leader")
    turn = max(abs(w) for _, w in motions)
    return [(max(slot_speed(s, v, w, d) for v, w in motions), turn) for s in slots]


def turn_rate_limit(slot: Point, v: float, v_max: float, d: float, sign: float = 1.0) -> float:
    """The largest turn rate ``w >= 0`` [rad/s] at which ``slot`` [m] still needs at most
    ``v_max`` [m/s] while the leader drives at ``v`` [m/s] turning at ``sign * w``, i.e.
    ``slot_speed(slot, v, sign * w', d) <= v_max`` for every ``w'`` in ``[0, w]``:
    ``inf`` when no turn rate is too much, ``nan`` when even driving straight is
    (``|v| > v_max``). What a scenario's error suggests for ``leader.path.omega``.

    The speed squared minus ``v_max^2`` is ``A w^2 + B w + C`` with ``A = s_x^2 + s_y^2 +
    2 d s_x``, ``B = -2 sign v s_y``, ``C = v^2 - v_max^2``; the answer is its first
    root ``>= 0``.
    """
    sx, sy = slot
    a = sx * sx + sy * sy + 2.0 * d * sx
    b = -2.0 * math.copysign(1.0, sign) * v * sy
    c = v * v - v_max * v_max
    if c > 0.0:
        return math.nan
    disc = b * b - 4.0 * a * c
    if a > 0.0:
        return (-b + math.sqrt(disc)) / (2.0 * a)
    # A <= 0: a slot within 2 d of the origin (a hair behind it), never wider than that.
    if b <= 0.0 or disc < 0.0:
        return math.inf
    if a == 0.0:
        return -c / b
    return (-b + math.sqrt(disc)) / (2.0 * a)
