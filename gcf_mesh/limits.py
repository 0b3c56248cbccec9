"""Physical and practical bounds, in one place: what a scenario may ask for and what a
message on the wire may carry.

A scenario that :mod:`gcf_mesh.scenario` accepts stays inside these bounds, so every message
its run produces passes :func:`gcf_mesh.messages.decode`; a message outside them is dropped
and counted by whoever receives it. The README's scenario section lists them.

Nothing here is a physical constant of a robot: they are the envelope inside which the
numerics stay exact (coordinates to 1e6 m keep millimetres in a float64) and the runtime's
arithmetic stays finite (squared delays, tick counts, allocations).
"""

from __future__ import annotations

__all__ = [
    "MAX_ANGLE",
    "MAX_COORDINATE",
    "MAX_ROBOT_ID",
    "MAX_SPEED",
    "MAX_STAMP",
    "MAX_TICK",
    "MAX_TURN_RATE",
]

MAX_ROBOT_ID = 2**31 - 1
"""Largest robot id (a signed 32-bit integer: msgpack, MCAP readers, access-control keys)."""

MAX_COORDINATE = 1e6
"""m: largest ``|x|``, ``|y|`` of a pose, slot, reference point or path point."""

MAX_ANGLE = 1e6
"""rad: largest ``|theta|`` on the wire (headings are integrated, not wrapped, by the plant)."""

MAX_SPEED = 100.0
"""m/s: largest ``|v|`` of a command, a published input, a speed limit or a leader's speed."""

MAX_TURN_RATE = 100.0
"""rad/s: largest ``|omega|``, likewise."""

MAX_TICK = 2**31 - 1
"""Largest control tick (and so at most this many ticks in a run)."""

MAX_STAMP = 1e9
"""s: largest simulation time a message may carry (31 years)."""
