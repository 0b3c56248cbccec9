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
    "MAX_AGE",
    "MAX_ANGLE",
    "MAX_AXLE_OFFSET",
    "MAX_COORDINATE",
    "MAX_DESCRIPTION_LENGTH",
    "MAX_DT",
    "MAX_DURATION",
    "MAX_GAIN",
    "MAX_INT_DIGITS",
    "MAX_LATENCY",
    "MAX_NAME_LENGTH",
    "MAX_ROBOTS",
    "MAX_ROBOT_ID",
    "MAX_ROBOT_TICKS",
    "MAX_RUN_NAME_LENGTH",
    "MAX_SCENARIO_BYTES",
    "MAX_SEED",
    "MAX_SPEED",
    "MAX_STAMP",
    "MAX_SUBSTEPS",
    "MAX_TICK",
    "MAX_TICKS",
    "MAX_TIME_SCALE",
    "MAX_TURN_RATE",
    "MAX_WAYPOINTS",
    "MAX_WEIGHT",
    "MAX_YAML_DEPTH",
    "MIN_DT",
    "MIN_GAIN_SPLIT",
    "MIN_PFC_AXLE_OFFSET",
    "MIN_TIME_SCALE",
    "MIN_WALL_TICK",
    "VIEW_MAX_ROBOTS",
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

# --- Scenario files only ------------------------------------------------------------------
# What `gcf-mesh validate` accepts, so that `sim` and `up` can run it: every number below
# bounds an allocation, a loop or an arithmetic range somewhere downstream (the README's
# "Scenario files" table gives the reason for each).

MAX_SCENARIO_BYTES = 1_000_000
"""Largest scenario file [bytes]; every process of a run parses it (a 1,000-robot file is
about 115 kB)."""

MAX_YAML_DEPTH = 32
"""Deepest nesting of YAML collections (the schema needs 8)."""

MAX_INT_DIGITS = 32
"""Most characters of an integer in a scenario (ids and seeds need at most 19)."""

MAX_NAME_LENGTH = 64
"""Longest scenario or group name [characters]."""

MAX_RUN_NAME_LENGTH = 100
"""Longest run name [characters]: a default run name is the scenario's name, a UTC time and
a pid; it becomes a file name and a key chunk."""

MAX_DESCRIPTION_LENGTH = 10_000
"""Longest ``description`` [characters]."""

MAX_SEED = 2**63 - 1
"""Largest ``seed`` (msgpack and JSON carry it as a signed 64-bit integer)."""

MAX_ROBOTS = 1000
"""Most robots in a scenario or a run (joined robots included): every process holds dense
``N x N`` graph matrices, 8 MB at this size."""

VIEW_MAX_ROBOTS = 200
"""Robots a run may have for ``gcf-mesh view`` to attach to it, unless ``--max-robots``
says more: what a roster names, the viewer holds (a meter, a live channel per robot and
topic), and on a mesh without ``--users`` anyone may publish one (a forged roster of 1,000
robots made a viewer hold 153 MB). Four times this repository's largest scenario."""

MIN_DT = 1e-3
"""s: shortest control period (1 kHz) and physics step."""

MAX_DT = 10.0
"""s: longest control period."""

MAX_SUBSTEPS = 100
"""Most physics steps per control step (``dt / physics_dt``)."""

MAX_DURATION = 1e6
"""s: longest run (11.6 days of simulated time)."""

MAX_TICKS = 10**7
"""Most control ticks in a run (``duration / dt``)."""

MAX_ROBOT_TICKS = 5 * 10**6
"""Most ``robots x ticks`` in a run: ``sim`` keeps every tick of every robot, about 75 bytes
each, so this bounds its memory near 400 MB."""

MIN_TIME_SCALE = 1e-3
"""Slowest realtime clock (simulated seconds per wall second)."""

MAX_TIME_SCALE = 100.0
"""Fastest realtime clock."""

MIN_WALL_TICK = 1e-3
"""s: shortest wall-clock control period, ``dt / time_scale``, a realtime run may ask for."""

MAX_GAIN = 1000.0
"""Largest control gain (``k_x``, ``k_y``, ``k_theta``, PFC's ``k_r``, ``k_theta``, a goal
path's ``k`` and ``k_heading``) [1/s or 1/m]; products of gains, speeds and coordinates stay
far inside a float64."""

MIN_GAIN_SPLIT = 1e-3
"""Smallest ``k_a`` and ``k_b`` (Eq. 28 divides by ``k_a``)."""

MAX_WEIGHT = 1000.0
"""Largest entry of an explicit adjacency matrix."""

MAX_AXLE_OFFSET = 10.0
"""m: largest ``d``."""

MIN_PFC_AXLE_OFFSET = 1e-3
"""m: smallest ``d`` under PFC (it divides by ``d`` to steer the off-axis point)."""

MAX_AGE = 60.0
"""s: largest ``max_age``."""

MAX_LATENCY = 10.0
"""s: largest emulated link latency and jitter."""

MAX_WAYPOINTS = 10_000
"""Most points of a waypoint path."""
