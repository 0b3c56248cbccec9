"""The wire format: versioned msgpack maps, one frozen dataclass per message type.

Every message travels as a msgpack map ``{"v": SCHEMA_VERSION, "t": <type tag>, <field>: ...}``
with tuples as arrays. A field whose name is an envelope key travels under another key (see
``_WIRE_KEYS``): ``VelocityCommand.v`` is sent as ``"vel"``.

:func:`decode` is the only door from the network into the program, so it trusts nothing:
whatever the bytes, it returns a valid message or raises :class:`WireError` (a
``ValueError``), never anything else. Receivers count a ``WireError`` as a malformed message
and carry on. Valid means every number finite and inside the bounds of
:mod:`gcf_mesh.limits` (coordinates, angles, speeds, turn rates, ticks, stamps) or of this
module (wall times, counters, names, texts and tables), so that whatever a receiver computes
from a message stays finite and its work per message stays bounded.

Constructing a message validates it the same way, so a sender cannot put on the wire what a
receiver would refuse. Construction is lenient about numeric types (numpy scalars and ints
become Python floats where floats are expected); the wire is strict (only msgpack ints and
floats, never bools).

Units: ``stamp`` is simulation time [s], ``wall`` the sender's wall clock [s, Unix epoch],
poses are ``(x [m], y [m], theta [rad])``.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import ClassVar, Literal, TypeAlias, TypeVar, overload

import msgpack

from gcf_mesh.errors import GcfMeshError
from gcf_mesh.limits import (
    MAX_ANGLE,
    MAX_COORDINATE,
    MAX_NAME_LENGTH,
    MAX_ROBOT_ID,
    MAX_ROBOTS,
    MAX_SCENARIO_BYTES,
    MAX_SPEED,
    MAX_STAMP,
    MAX_TICK,
    MAX_TIME_SCALE,
    MAX_TURN_RATE,
    MAX_WAYPOINTS,
    MIN_TIME_SCALE,
)
from gcf_mesh.netem.link import LinkStats

__all__ = [
    "MAX_COUNT",
    "MAX_LINKS",
    "MAX_NAME",
    "MAX_PAYLOAD",
    "MAX_REASON",
    "MAX_REPLIES",
    "MAX_ROBOT_ID",
    "MAX_WALL",
    "MESSAGE_TYPES",
    "SCHEMA_VERSION",
    "BodyPose",
    "Control",
    "FormationAnswer",
    "FormationRequest",
    "JoinRequest",
    "LinkReport",
    "Message",
    "PlantPose",
    "Progress",
    "RobotState",
    "Roster",
    "VelocityCommand",
    "WireError",
    "decode",
    "encode",
    "short_reason",
]

SCHEMA_VERSION = 1
"""Version of the wire format; a receiver refuses any other."""

# --- Bounds of the wire (those shared with scenarios are in gcf_mesh.limits) -----------------

MAX_PAYLOAD = 4 * 2**20
"""bytes: largest payload :func:`decode` parses (a roster of :data:`~gcf_mesh.limits.MAX_ROBOTS`
robots with a scenario of :data:`~gcf_mesh.limits.MAX_SCENARIO_BYTES` is under 1.2 MB)."""

MAX_WALL = 2.0**32
"""s: latest wall time (Unix epoch, year 2106); wall times are ``>= 0``. They are compared
with the receiver's clock and subtracted from each other, never trusted further."""

MAX_COUNT = 2**53
"""Largest counter or sequence number (exact in a float64, so in JSON and every reader)."""

MAX_NAME = MAX_NAME_LENGTH
"""Longest node name, join nonce or group name [characters]."""

MAX_REASON = 1024
"""Longest refusal reason a roster carries [characters]; the supervisor shortens longer ones."""

MAX_LINKS = 4096
"""Most links in one :class:`LinkReport`: a node reports one per robot it hears (the plant:
one per member, at most :data:`~gcf_mesh.limits.MAX_ROBOTS`) and a bounded number of links
of robots that left (``gcf_mesh.nodes.runtime.RETIRED_LINKS``)."""

MAX_REPLIES = 256
"""Most join answers in one :class:`Roster`."""

# Names that become one key chunk (node names, nonces): what gcf_mesh.keys accepts.
_CHUNK = re.compile(rf"[A-Za-z0-9_.\-]{{1,{MAX_NAME}}}")
# Link names as the nodes write them: "robot/<j>->robot/<i>", "plant->robot/<i>",
# "robot/<i>->plant" (the analysis reads the ends back).
_END = r"(?:plant|robot/([1-9][0-9]{0,9}))"
_LINK = re.compile(f"{_END}->{_END}")
# A members table: rows of 6 (robots) and 4 (groups) cells, each at most 3 numbers deep.
_MEMBER_NODES = 16 * 2 * MAX_ROBOTS + 16
_WANT_KEYS = 8


class WireError(GcfMeshError, ValueError):
    """Bytes that are not a valid message of this schema version."""


@dataclass(frozen=True, slots=True)
class RobotState:
    """A robot's state as broadcast to its neighbours, once per control tick.

    Parameters
    ----------
    robot_id : int
        Sender's id, in ``[1, MAX_ROBOT_ID]``.
    seq : int
        Per-sender message counter, in ``[0, MAX_COUNT]``.
    tick : int
        Control tick the state belongs to, in ``[0, MAX_TICK]``; -1 for the announcement a
        robot makes on start, before tick 0.
    stamp : float
        Simulation time of the estimate it carries [s], ``|stamp| <= MAX_STAMP``.
    wall : float
        Sender's wall clock when sending [s], in ``[0, MAX_WALL]``.
    pose : tuple of 3 float
        ``(x [m], y [m], theta [rad])``; ``|x|, |y| <= MAX_COORDINATE``,
        ``|theta| <= MAX_ANGLE``.
    inputs : tuple of 2 float
        The sender's command at that tick, ``(v [m/s], omega [rad/s])``, within
        ``MAX_SPEED`` and ``MAX_TURN_RATE``.
    reference : tuple of 2 float
        The sender's own reference point [m] (the path leader's is its position).
    formation : tuple of 3 float
        The sender's estimate of the formation frame: heading ``theta_F`` [rad], speed
        ``v_F`` [m/s], turn rate ``omega_F`` [rad/s] (bounded as angles, speeds and turn
        rates).
    slot : tuple of 2 float
        The sender's slot in the formation frame [m].
    stale_neighbours : int
        How many of its neighbours the sender considered stale at that tick, in
        ``[0, MAX_ROBOT_ID]``.
    path_index : int, optional
        The path leader's path state: the index of the waypoint it drives to (a goal path:
        1 once reached), in ``[0, MAX_WAYPOINTS]``; default 0, the only value a robot
        other than the path leader, or a path without state (circle, line), sends. It
        travels only when not 0 (an optional field: states and recordings without it stay
        readable). A successor of a lost path leader continues the path from there.
    """

    TYPE: ClassVar[str] = "state"
    robot_id: int
    seq: int
    tick: int
    stamp: float
    wall: float
    pose: tuple[float, float, float]
    inputs: tuple[float, float]
    reference: tuple[float, float]
    formation: tuple[float, float, float]
    slot: tuple[float, float]
    stale_neighbours: int
    path_index: int = 0

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class VelocityCommand:
    """A robot's velocity command to the plant.

    Parameters
    ----------
    robot_id, seq, stamp, wall
        As in :class:`RobotState`.
    tick : int
        Control tick of the command, in ``[0, MAX_TICK]``.
    v : float
        Linear velocity [m/s], ``|v| <= MAX_SPEED``.
    omega : float
        Angular velocity [rad/s], ``|omega| <= MAX_TURN_RATE``.
    """

    TYPE: ClassVar[str] = "cmd"
    robot_id: int
    seq: int
    tick: int
    stamp: float
    wall: float
    v: float
    omega: float

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class PlantPose:
    """The plant's pose of one robot.

    Parameters
    ----------
    robot_id, seq, stamp, wall, pose
        As in :class:`RobotState`.
    tick : int
        Control tick of the pose, in ``[0, MAX_TICK]``.
    """

    TYPE: ClassVar[str] = "pose"
    robot_id: int
    seq: int
    tick: int
    stamp: float
    wall: float
    pose: tuple[float, float, float]

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class BodyPose:
    """The measured pose of a robot's own body, for a robot the plant does not integrate
    (``robot --ros2``: a ROS 2 base's odometry, in the formation's world frame, of the
    point ``d`` ahead of its axle).

    Parameters
    ----------
    robot_id, seq, wall, pose
        As in :class:`RobotState`.
    tick : int
        The sender's control tick when it sent it, in ``[0, MAX_TICK]``.
    stamp : float
        Simulation time of the measurement [s] (not of the sending), ``|stamp| <= MAX_STAMP``.
    inputs : tuple of float
        The body's measured ``(v [m/s], omega [rad/s])`` at ``stamp`` (its odometry's twist),
        ``|v| <= MAX_SPEED``, ``|omega| <= MAX_TURN_RATE``.
    """

    TYPE: ClassVar[str] = "body"
    robot_id: int
    seq: int
    tick: int
    stamp: float
    wall: float
    pose: tuple[float, float, float]
    inputs: tuple[float, float]

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class Control:
    """Supervisor-to-all run control.

    Parameters
    ----------
    command : {"start", "stop"}
        What to do.
    stamp : float
        Simulation time the command takes effect [s], ``|stamp| <= MAX_STAMP``.
    wall : float
        Supervisor's wall clock when sending [s] (``start``: the run's time zero), in
        ``[0, MAX_WALL]``.
    """

    TYPE: ClassVar[str] = "control"
    command: Literal["start", "stop"]
    stamp: float
    wall: float

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class Progress:
    """Supervisor-to-plant, lockstep only: how far the measurement has come, so that the plant
    does not run ahead of it by more than :data:`~gcf_mesh.nodes.runtime.MEASURE_LEAD` ticks.

    Parameters
    ----------
    tick : int
        The newest control tick the supervisor has measured, in ``[0, MAX_TICK]``.
    wall : float
        Supervisor's wall clock when sending [s], in ``[0, MAX_WALL]``.
    """

    TYPE: ClassVar[str] = "progress"
    tick: int
    wall: float

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class LinkReport:
    """A node's link-emulation statistics.

    Parameters
    ----------
    node : str
        Reporting node's name: one key chunk (``[A-Za-z0-9_.-]``) of at most ``MAX_NAME``
        characters.
    wall : float
        Node's wall clock when sending [s], in ``[0, MAX_WALL]``.
    links : dict of str to dict
        Link name (``robot/<j>->robot/<i>``, ``plant->robot/<i>``, ``robot/<i>->plant``) to
        ``LinkStats.as_dict()`` (see :mod:`gcf_mesh.netem`, which checks the statistics:
        counts in ``[0, MAX_COUNT]``, delays finite, >= 0 and consistent); at most
        ``MAX_LINKS`` links.
    malformed : int
        Messages this node dropped as malformed so far, in ``[0, MAX_COUNT]``.
    ticks : int
        Control (or physics) ticks this node computed so far, likewise.
    missed : int
        Ticks that came due and were skipped or finished after the next was due, likewise.
    skipped : int
        Ticks that came due while the node was still late, so were never computed, likewise.
        Deadlines met: ``1 - missed / (ticks + skipped)``.
    out_of_window : int, optional
        Messages this node dropped because their tick or stamp was outside the window around
        its own clock (:func:`gcf_mesh.nodes.runtime.in_window`), likewise; default 0. It
        travels only when not 0, so reports stay readable by receivers that predate it.
    overflow : int, optional
        Messages this node dropped, oldest first, because its main loop fell so far behind
        that its inbox was full (:class:`gcf_mesh.nodes.runtime.Inbox`), likewise; default
        0, and optional on the wire like ``out_of_window``.
    final : bool, optional
        The node's last report: it sends it as it stops, so the supervisor, waiting for
        them after its stop, knows when it has them all; default False, optional on the
        wire likewise.
    """

    TYPE: ClassVar[str] = "links"
    node: str
    wall: float
    links: dict[str, dict[str, float | int]]
    malformed: int
    ticks: int
    missed: int
    skipped: int
    out_of_window: int = 0
    overflow: int = 0
    final: bool = False

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class JoinRequest:
    """A robot asking to join a running mesh, re-sent until the roster answers it.

    Parameters
    ----------
    nonce : str
        The request's own name (also the last chunk of its key): one key chunk of at most
        ``MAX_NAME`` characters.
    wall : float
        Sender's wall clock when sending [s], in ``[0, MAX_WALL]``.
    started : float
        Sender's wall clock when its process started [s] (join-time measurements), likewise.
    want : dict
        What it asks for, every key optional: ``id`` (int), ``group`` (str), ``slot``
        ``[x, y]`` [m], ``pose`` ``[x, y, theta]``, ``v_max``, ``omega_max``. Checked by
        :func:`gcf_mesh.membership.parse_want`; here only its size: at most 8 entries of
        finite numbers, names of at most ``MAX_NAME`` characters or arrays of them.
    """

    TYPE: ClassVar[str] = "join"
    nonce: str
    wall: float
    started: float
    want: dict[str, object]

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class FormationRequest:
    """A request to switch a group's formation in a running mesh (``gcf-mesh formation``),
    re-sent until answered.

    Parameters
    ----------
    nonce : str
        The request's own name (also the last chunk of its key), as a join request's.
    wall : float
        Sender's wall clock when sending [s], in ``[0, MAX_WALL]``.
    group : str
        The group's name, or ``"leaders"`` for the leaders' formation; 1 to ``MAX_NAME``
        characters.
    formation : dict
        The new formation as a scenario's ``groups[].formation`` (``shape``, ``spacing``,
        ``assign``); checked by the supervisor (:func:`gcf_mesh.scenario.switch_formation`),
        here only its size, as a join request's ``want``.
    """

    TYPE: ClassVar[str] = "formation"
    nonce: str
    wall: float
    group: str
    formation: dict[str, object]

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class FormationAnswer:
    """The supervisor's answer to a :class:`FormationRequest`.

    Parameters
    ----------
    nonce : str
        The request's nonce.
    wall : float
        Supervisor's wall clock [s].
    accepted : bool
        Whether the switch was made.
    tick : int
        The control tick it takes effect at (0 when refused), in ``[0, MAX_TICK]``.
    reason : str
        What was done, or why not: 1 to ``MAX_REASON`` characters.
    """

    TYPE: ClassVar[str] = "formation_answer"
    nonce: str
    wall: float
    accepted: bool
    tick: int
    reason: str

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class Roster:
    """The supervisor's membership of a running mesh, re-sent once a second and on change.

    Parameters
    ----------
    version : int
        Increases with every change, in ``[0, MAX_COUNT]``.
    effective_tick : int
        First control tick the membership applies to, in ``[0, MAX_TICK]``.
    start_wall : float
        Wall clock of the run's time zero [s] (a newcomer's clock), in ``[0, MAX_WALL]``.
    time_scale : float
        Simulation seconds per wall second, in ``[MIN_TIME_SCALE, MAX_TIME_SCALE]``.
    scenario : str
        The run's scenario file (YAML), which a newcomer builds everything from; at most
        ``MAX_SCENARIO_BYTES`` characters.
    members : dict
        ``{"robots": [...], "groups": [...]}`` (with ``path_leader``, ``path_index``, and
        the lists ``external`` and ``suspended`` when not empty); checked by
        :func:`gcf_mesh.membership.decode_members`, here only its size (rows for at most
        ``MAX_ROBOTS`` robots and groups, finite numbers, names of at most ``MAX_NAME``
        characters).
    replies : dict
        Join request nonce to the id given (int) or the reason it was refused (a string of
        at most ``MAX_REASON`` characters); at most ``MAX_REPLIES`` of them.
    """

    TYPE: ClassVar[str] = "roster"
    version: int
    effective_tick: int
    start_wall: float
    time_scale: float
    scenario: str
    members: dict[str, object]
    replies: dict[str, object]

    def __post_init__(self) -> None:
        _validate(self)


Message: TypeAlias = (
    RobotState
    | VelocityCommand
    | PlantPose
    | BodyPose
    | Control
    | Progress
    | LinkReport
    | JoinRequest
    | Roster
    | FormationRequest
    | FormationAnswer
)
M = TypeVar("M", bound=Message)

_CLASSES: tuple[type[Message], ...] = (
    RobotState,
    VelocityCommand,
    PlantPose,
    BodyPose,
    Control,
    Progress,
    LinkReport,
    JoinRequest,
    Roster,
    FormationRequest,
    FormationAnswer,
)

MESSAGE_TYPES: Mapping[str, type[Message]] = MappingProxyType({c.TYPE: c for c in _CLASSES})
"""Type tag to message class."""


# --- Field checks ----------------------------------------------------------------------------
# Each check takes the field's name and a value and returns the value normalised (tuples for
# arrays, Python floats for numbers), or raises ValueError naming the field. The fast paths
# test exact types, which is all msgpack produces; the slow paths serve Python callers.
# Comparisons are written so that NaN fails them.

_Check = Callable[[str, object], object]


def _describe(value: object) -> str:
    # Never repr a whole payload-controlled container: it could be huge.
    if isinstance(value, (int, float, str, bytes)) and not isinstance(value, bool):
        if isinstance(value, int) and abs(value) > 2**64:
            return f"an int of {abs(value).bit_length()} bits"  # repr of 10**5000 raises
        text = repr(value)
        return text if len(text) <= 40 else text[:37] + "..."
    return type(value).__name__


def _as_float(name: str, value: object) -> float:
    """A finite Python float from an int, a float or a numpy number (never a bool)."""
    kind = type(value)
    if kind is float:
        number = value
    elif (kind is int or isinstance(value, numbers.Real)) and not isinstance(value, bool):
        try:
            number = float(value)  # type: ignore[arg-type]
        except (OverflowError, ValueError, TypeError):
            number = math.inf
    else:
        raise ValueError(f"{name} must be a number, got {_describe(value)}")
    if number - number != 0.0:  # type: ignore[operator]  # true for NaN and +-inf
        raise ValueError(f"{name} must be finite, got {_describe(value)}")
    return number  # type: ignore[return-value]


def _real(low: float, high: float) -> Callable[[str, object], float]:
    """A finite float in ``[low, high]``."""

    def check(name: str, value: object) -> float:
        if type(value) is float and low <= value <= high:
            return value
        number = _as_float(name, value)
        if not low <= number <= high:
            raise ValueError(f"{name} must be in [{low:g}, {high:g}], got {_describe(value)}")
        return number

    return check


def _integer(low: int, high: int) -> _Check:
    """An int in ``[low, high]`` (never a bool, never a float)."""

    def check(name: str, value: object) -> int:
        if type(value) is not int:
            if not isinstance(value, numbers.Integral) or isinstance(value, bool):
                raise ValueError(f"{name} must be an int, got {_describe(value)}")
            value = int(value)
        if not low <= value <= high:
            raise ValueError(f"{name} must be in [{low}, {high}], got {_describe(value)}")
        return value

    return check


_coordinate = _real(-MAX_COORDINATE, MAX_COORDINATE)
_angle = _real(-MAX_ANGLE, MAX_ANGLE)
_speed = _real(-MAX_SPEED, MAX_SPEED)
_turn_rate = _real(-MAX_TURN_RATE, MAX_TURN_RATE)
_stamp = _real(-MAX_STAMP, MAX_STAMP)
_wall = _real(0.0, MAX_WALL)
_time_scale = _real(MIN_TIME_SCALE, MAX_TIME_SCALE)
_count = _integer(0, MAX_COUNT)
_robot_id = _integer(1, MAX_ROBOT_ID)
_tick = _integer(0, MAX_TICK)
_state_tick = _integer(-1, MAX_TICK)  # -1: the start announcement
_neighbours = _integer(0, MAX_ROBOT_ID)
_path_index = _integer(0, MAX_WAYPOINTS)


def _vector(*bounds: float) -> _Check:
    """An array of ``len(bounds)`` finite floats, element ``i`` within ``+-bounds[i]`` (a
    tuple of floats)."""
    length = len(bounds)
    items = [_real(-b, b) for b in bounds]
    b0, b1, b2 = (*bounds, 0.0)[:3]

    def slow(name: str, value: object) -> tuple[float, ...]:
        if not isinstance(value, (tuple, list)):
            raise ValueError(f"{name} must be an array of {length} numbers, got {_describe(value)}")
        if len(value) != length:
            raise ValueError(f"{name} must have {length} elements, got {len(value)}")
        return tuple(
            c(f"{name}[{i}]", v) for i, (c, v) in enumerate(zip(items, value, strict=True))
        )

    # Unrolled fast paths: states and poses are most of the traffic.
    def check2(name: str, value: object) -> tuple[float, ...]:
        if type(value) is tuple and len(value) == 2:
            x, y = value
            if type(x) is float and type(y) is float and -b0 <= x <= b0 and -b1 <= y <= b1:
                return value
        return slow(name, value)

    def check3(name: str, value: object) -> tuple[float, ...]:
        if type(value) is tuple and len(value) == 3:
            x, y, z = value
            if (
                type(x) is float
                and type(y) is float
                and type(z) is float
                and -b0 <= x <= b0
                and -b1 <= y <= b1
                and -b2 <= z <= b2
            ):
                return value
        return slow(name, value)

    return {2: check2, 3: check3}.get(length, slow)


_pose = _vector(MAX_COORDINATE, MAX_COORDINATE, MAX_ANGLE)
_point = _vector(MAX_COORDINATE, MAX_COORDINATE)
_inputs = _vector(MAX_SPEED, MAX_TURN_RATE)
_frame = _vector(MAX_ANGLE, MAX_SPEED, MAX_TURN_RATE)


def _chunk(name: str, value: object) -> str:
    """A name that is one key chunk: ``[A-Za-z0-9_.-]``, 1 to ``MAX_NAME`` characters."""
    if type(value) is not str or _CHUNK.fullmatch(value) is None:
        raise ValueError(
            f"{name} must be 1 to {MAX_NAME} characters of [A-Za-z0-9_.-], got {_describe(value)}"
        )
    return value


def _text(limit: int) -> _Check:
    def check(name: str, value: object) -> str:
        if type(value) is not str or not value or len(value) > limit:
            raise ValueError(
                f"{name} must be a string of 1 to {limit} characters, got {_describe(value)}"
            )
        return value

    return check


def _one_of(choices: tuple[str, ...]) -> _Check:
    def check(name: str, value: object) -> str:
        if type(value) is not str or value not in choices:
            raise ValueError(f"{name} must be one of {list(choices)}, got {_describe(value)}")
        return value

    return check


def _stats_table(name: str, value: object) -> dict[str, dict[str, float | int]]:
    if not isinstance(value, dict):
        raise ValueError(f"{name} must be a map, got {_describe(value)}")
    if len(value) > MAX_LINKS:
        raise ValueError(f"{name} must have at most {MAX_LINKS} links, got {len(value)}")
    table: dict[str, dict[str, float | int]] = {}
    for link, stats in value.items():
        match = _LINK.fullmatch(link) if type(link) is str else None
        if match is None or any(int(i) > MAX_ROBOT_ID for i in match.groups() if i):
            raise ValueError(
                f"{name} keys must be link names such as 'robot/2->plant', got {_describe(link)}"
            )
        if not isinstance(stats, dict):
            raise ValueError(f"{name}[{link!r}] must be a map, got {_describe(stats)}")
        row: dict[str, float | int] = {}
        for key, number in stats.items():
            if type(key) is not str:
                raise ValueError(f"{name}[{link!r}] keys must be strings, got {_describe(key)}")
            field = f"{name}[{link!r}][{key[:20]!r}]"
            if type(number) is int:
                row[key] = number
            elif isinstance(number, numbers.Integral) and not isinstance(number, bool):
                row[key] = int(number)
            else:
                row[key] = _as_float(field, number)
        # The same checks LinkStats applies (exact keys, bounded counts, sent = delivered +
        # dropped, consistent delays), so that a report that decodes is one every receiver
        # can use.
        try:
            LinkStats.from_dict(row)
        except ValueError as exc:
            raise ValueError(f"{name}[{link!r}]: {exc}") from None
        table[link] = row
    return table


def _tree(name: str, value: object, max_nodes: int, max_depth: int, max_text: int) -> object:
    """A free-form structure whose receiver checks its meaning, bounded: at most
    ``max_nodes`` values, ``max_depth`` levels, strings of at most ``max_text`` characters,
    string keys, finite numbers; nothing but maps, arrays, strings, numbers, bools and nil.
    Returns it as decode gives it (arrays as tuples, numbers as Python ints and floats)."""
    budget = [max_nodes]

    def walk(item: object, depth: int) -> object:
        budget[0] -= 1
        if budget[0] < 0:
            raise ValueError(f"{name} holds more than {max_nodes} values")
        kind = type(item)
        if kind is str:
            if len(item) > max_text:  # type: ignore[arg-type]
                raise ValueError(f"{name} holds a string longer than {max_text} characters")
            return item
        if kind is bool or item is None:
            return item
        if isinstance(item, numbers.Integral) and not isinstance(item, bool):
            if abs(int(item)) > 2**64:
                raise ValueError(f"{name} holds an int out of range")
            return int(item)
        if isinstance(item, numbers.Real) and not isinstance(item, bool):
            return _as_float(name, item)
        if isinstance(item, (tuple, list, dict)):
            if depth >= max_depth:
                raise ValueError(f"{name} is nested deeper than {max_depth} levels")
            if isinstance(item, dict):
                out = {}
                for key, v in item.items():
                    if type(key) is not str:
                        raise ValueError(f"{name} map keys must be strings, got {_describe(key)}")
                    walk(key, depth + 1)
                    out[key] = walk(v, depth + 1)
                return out
            return tuple(walk(v, depth + 1) for v in item)
        raise ValueError(f"{name} holds a {kind.__name__}")

    return walk(value, 0)


def _flag(name: str, value: object) -> bool:
    if type(value) is not bool:
        raise ValueError(f"{name} must be true or false, got {_describe(value)}")
    return value


def _map(name: str, value: object) -> dict[str, object]:
    if type(value) is not dict:
        if not isinstance(value, Mapping):
            raise ValueError(f"{name} must be a map, got {_describe(value)}")
        value = dict(value)
    return value


def _members(name: str, value: object) -> dict[str, object]:
    return _tree(name, _map(name, value), _MEMBER_NODES, 4, MAX_NAME)  # type: ignore[return-value]


def _want(name: str, value: object) -> dict[str, object]:
    table = _map(name, value)
    if len(table) > _WANT_KEYS:
        raise ValueError(f"{name} must have at most {_WANT_KEYS} entries, got {len(table)}")
    return _tree(name, table, 4 * _WANT_KEYS + 1, 2, MAX_NAME)  # type: ignore[return-value]


def _replies(name: str, value: object) -> dict[str, object]:
    table = _map(name, value)
    if len(table) > MAX_REPLIES:
        raise ValueError(f"{name} must have at most {MAX_REPLIES} entries, got {len(table)}")
    reason = _text(MAX_REASON)
    for nonce, answer in table.items():
        _chunk(f"{name} key", nonce)
        if type(answer) is str:
            reason(f"{name}[{nonce!r}]", answer)
        elif type(answer) is int:
            _robot_id(f"{name}[{nonce!r}]", answer)
        else:
            raise ValueError(
                f"{name}[{nonce!r}] must be a robot id or a reason, got {_describe(answer)}"
            )
    return table


_COMMON: dict[str, _Check] = {
    "robot_id": _robot_id,
    "seq": _count,
    "tick": _tick,
    "stamp": _stamp,
    "wall": _wall,
}

# Every field's check, per message class (a test checks that every field has one).
_CHECKS: dict[type, dict[str, _Check]] = {
    RobotState: {
        **_COMMON,
        "tick": _state_tick,
        "pose": _pose,
        "inputs": _inputs,
        "reference": _point,
        "formation": _frame,
        "slot": _point,
        "stale_neighbours": _neighbours,
        "path_index": _path_index,
    },
    VelocityCommand: {**_COMMON, "v": _speed, "omega": _turn_rate},
    PlantPose: {**_COMMON, "pose": _pose},
    BodyPose: {**_COMMON, "pose": _pose, "inputs": _inputs},
    Control: {"command": _one_of(("start", "stop")), "stamp": _stamp, "wall": _wall},
    Progress: {"tick": _tick, "wall": _wall},
    LinkReport: {
        "node": _chunk,
        "wall": _wall,
        "links": _stats_table,
        "malformed": _count,
        "ticks": _count,
        "missed": _count,
        "skipped": _count,
        "out_of_window": _count,
        "overflow": _count,
        "final": _flag,
    },
    JoinRequest: {"nonce": _chunk, "wall": _wall, "started": _wall, "want": _want},
    FormationRequest: {
        "nonce": _chunk,
        "wall": _wall,
        "group": _text(MAX_NAME),
        "formation": _want,
    },
    FormationAnswer: {
        "nonce": _chunk,
        "wall": _wall,
        "accepted": _flag,
        "tick": _tick,
        "reason": _text(MAX_REASON),
    },
    Roster: {
        "version": _count,
        "effective_tick": _tick,
        "start_wall": _wall,
        "time_scale": _time_scale,
        "scenario": _text(MAX_SCENARIO_BYTES),
        "members": _members,
        "replies": _replies,
    },
}

# Fields that may be absent on the wire (and are left out when at their default), so that
# adding one keeps the schema version: older senders omit it, older receivers never see it
# unless it matters.
_OPTIONAL: dict[type, dict[str, object]] = {
    LinkReport: {"out_of_window": 0, "overflow": 0, "final": False},
    RobotState: {"path_index": 0},
}

_ENVELOPE = frozenset({"v", "t"})
# Wire keys of fields whose names are taken by the envelope.
_WIRE_KEYS = {"v": "vel"}


@dataclass(frozen=True, slots=True)
class _Spec:
    """What decode and encode need to know about one message class, computed once."""

    cls: type[Message]
    tag: str
    # (field name, wire key, check) in field order.
    fields: tuple[tuple[str, str, _Check], ...]
    # Every key a valid map of this type has, envelope included (optional fields too).
    keys: frozenset[str]
    # Optional fields: wire key to (field name, default).
    optional: Mapping[str, tuple[str, object]]


def _spec(cls: type[Message]) -> _Spec:
    checks = _CHECKS[cls]
    optional = _OPTIONAL.get(cls, {})
    specs = []
    for f in fields(cls):
        wire = _WIRE_KEYS.get(f.name, f.name)
        if wire in _ENVELOPE:
            raise TypeError(
                f"field {cls.__name__}.{f.name} has no wire key apart from the envelope"
            )
        if f.name not in checks:
            raise TypeError(f"no wire check for field {cls.__name__}.{f.name}")
        specs.append((f.name, wire, checks[f.name]))
    return _Spec(
        cls=cls,
        tag=cls.TYPE,
        fields=tuple(specs),
        keys=frozenset(wire for _, wire, _ in specs) | _ENVELOPE,
        optional={wire: (name, optional[name]) for name, wire, _ in specs if name in optional},
    )


_BY_CLASS: dict[type, _Spec] = {cls: _spec(cls) for cls in _CLASSES}
_BY_TAG: dict[str, _Spec] = {spec.tag: spec for spec in _BY_CLASS.values()}


def _validate(msg: Message) -> None:
    for name, _, check in _BY_CLASS[type(msg)].fields:
        value = getattr(msg, name)
        normal = check(name, value)
        if normal is not value:
            # Frozen dataclasses may set their own fields while being initialised.
            object.__setattr__(msg, name, normal)


def short_reason(text: str) -> str:
    """``text`` as a :class:`Roster` reply can carry it: cut to ``MAX_REASON`` characters
    (with an ellipsis), never empty. A refusal reason quotes what was asked for and can be
    long; a roster that cannot be built would take its sender down."""
    text = text or "refused"
    return text if len(text) <= MAX_REASON else text[: MAX_REASON - 3] + "..."


# --- Encoding and decoding -------------------------------------------------------------------


def encode(msg: Message) -> bytes:
    """Serialise a message.

    Parameters
    ----------
    msg : Message
        Any of the message classes.

    Returns
    -------
    bytes
        A msgpack map ``{"v": SCHEMA_VERSION, "t": msg.TYPE, <fields>...}`` (optional fields
        at their default left out).

    Raises
    ------
    ValueError
        If ``msg`` is not a message.
    """
    spec = _BY_CLASS.get(type(msg))
    if spec is None:
        raise ValueError(f"msg must be one of {sorted(MESSAGE_TYPES)}, got {type(msg).__name__}")
    payload: dict[str, object] = {"v": SCHEMA_VERSION, "t": spec.tag}
    for name, wire, _ in spec.fields:
        value = getattr(msg, name)
        if wire in spec.optional and value == spec.optional[wire][1]:
            continue
        payload[wire] = value
    data: bytes = msgpack.packb(payload, use_bin_type=True)
    return data


@overload
def decode(data: bytes | bytearray | memoryview, expected: None = None) -> Message: ...
@overload
def decode(data: bytes | bytearray | memoryview, expected: type[M]) -> M: ...
def decode(data: bytes | bytearray | memoryview, expected: type[object] | None = None) -> Message:
    """Parse and validate one message.

    Parameters
    ----------
    data : bytes
        The payload as received, at most :data:`MAX_PAYLOAD` bytes.
    expected : type, optional
        The message class the key implies; any other type is refused.

    Returns
    -------
    Message
        A valid message of the expected class (if given).

    Raises
    ------
    WireError
        For anything that is not a valid message of :data:`SCHEMA_VERSION`: too big, not
        msgpack, not a map, wrong or missing version, unknown or unexpected type tag, missing
        or unknown fields, wrong types (bools are not ints; ints are accepted as floats),
        arrays of the wrong length, NaN or infinite numbers, numbers outside their bounds
        (see the message classes), names, texts or tables too long.
    """
    try:
        size = len(data)
    except TypeError:
        raise WireError(f"payload must be bytes, got {type(data).__name__}") from None
    if size > MAX_PAYLOAD:
        raise WireError(f"payload of {size} bytes is over the {MAX_PAYLOAD} bytes limit")
    try:
        obj = msgpack.unpackb(data, raw=False, use_list=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises a zoo of types; every one means "not msgpack"
        raise WireError(f"not a msgpack document: {type(exc).__name__}: {exc}") from exc
    if type(obj) is not dict:
        raise WireError(f"message must be a msgpack map, got {type(obj).__name__}")

    version = obj.get("v")
    if type(version) is not int or version != SCHEMA_VERSION:
        if "v" not in obj:
            raise WireError("message has no schema version 'v'")
        raise WireError(
            f"unsupported schema version {_describe(version)}, expected {SCHEMA_VERSION}"
        )
    tag = obj.get("t")
    spec = _BY_TAG.get(tag) if type(tag) is str else None
    if spec is None:
        raise WireError(f"unknown message type {_describe(tag)}, expected one of {sorted(_BY_TAG)}")
    if expected is not None and spec.cls is not expected:
        raise WireError(f"expected a {getattr(expected, 'TYPE', expected)!r} message, got {tag!r}")
    if obj.keys() != spec.keys:
        missing = spec.keys - obj.keys() - spec.optional.keys()
        if missing:
            raise WireError(f"{tag} message: missing field(s) {sorted(missing)}")
        unknown = obj.keys() - spec.keys
        if unknown:
            names = sorted(_describe(key) for key in list(unknown)[:10])
            raise WireError(f"{tag} message: unknown field(s) {names}")

    # Bypass __init__: the checks below are the ones __post_init__ would run, done once.
    msg = object.__new__(spec.cls)
    try:
        for name, wire, check in spec.fields:
            if wire in obj:
                object.__setattr__(msg, name, check(wire, obj[wire]))
            else:
                object.__setattr__(msg, name, spec.optional[wire][1])
    except ValueError as exc:
        raise WireError(f"{tag} message: {exc}") from None
    return msg
