"""The wire format: versioned msgpack maps, one frozen dataclass per message type.

Every message travels as a msgpack map ``{"v": SCHEMA_VERSION, "t": <type tag>, <field>: ...}``
with tuples as arrays. A field whose name is an envelope key travels under another key (see
``_WIRE_KEYS``): ``VelocityCommand.v`` is sent as ``"vel"``.

:func:`decode` is the only door from the network into the program, so it trusts nothing:
whatever the bytes, it returns a valid message or raises :class:`WireError` (a
``ValueError``), never anything else. Receivers count a ``WireError`` as a malformed message
and carry on.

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
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import (
    ClassVar,
    Literal,
    TypeAlias,
    TypeVar,
    get_args,
    get_origin,
    get_type_hints,
    overload,
)

import msgpack

from gcf_mesh.errors import GcfMeshError
from gcf_mesh.netem.link import LinkStats

__all__ = [
    "MAX_ROBOT_ID",
    "MESSAGE_TYPES",
    "SCHEMA_VERSION",
    "Control",
    "JoinRequest",
    "LinkReport",
    "Message",
    "PlantPose",
    "RobotState",
    "Roster",
    "VelocityCommand",
    "WireError",
    "decode",
    "encode",
]

SCHEMA_VERSION = 1
"""Version of the wire format; a receiver refuses any other."""


class WireError(GcfMeshError, ValueError):
    """Bytes that are not a valid message of this schema version."""


@dataclass(frozen=True, slots=True)
class RobotState:
    """A robot's state as broadcast to its neighbours, once per control tick.

    Parameters
    ----------
    robot_id : int
        Sender's id, >= 1.
    seq : int
        Per-sender message counter, >= 0.
    tick : int
        Control tick the state belongs to, >= 0; -1 for the announcement a robot makes on
        start, before tick 0.
    stamp : float
        Simulation time of the tick [s].
    wall : float
        Sender's wall clock when sending [s].
    pose : tuple of 3 float
        ``(x [m], y [m], theta [rad])``.
    inputs : tuple of 2 float
        The sender's command at that tick, ``(v [m/s], omega [rad/s])``.
    reference : tuple of 2 float
        The sender's own reference point [m] (the path leader's is its position).
    formation : tuple of 3 float
        The sender's estimate of the formation frame: heading ``theta_F`` [rad], speed
        ``v_F`` [m/s], turn rate ``omega_F`` [rad/s].
    slot : tuple of 2 float
        The sender's slot in the formation frame [m].
    stale_neighbours : int
        How many of its neighbours the sender considered stale at that tick, >= 0.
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

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class VelocityCommand:
    """A robot's velocity command to the plant.

    Parameters
    ----------
    robot_id, seq, tick, stamp, wall
        As in :class:`RobotState`.
    v : float
        Linear velocity [m/s].
    omega : float
        Angular velocity [rad/s].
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
    robot_id, seq, tick, stamp, wall
        As in :class:`RobotState`.
    pose : tuple of 3 float
        ``(x [m], y [m], theta [rad])``.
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
class Control:
    """Supervisor-to-all run control.

    Parameters
    ----------
    command : {"start", "stop"}
        What to do.
    stamp : float
        Simulation time the command takes effect [s].
    wall : float
        Supervisor's wall clock when sending [s].
    """

    TYPE: ClassVar[str] = "control"
    command: Literal["start", "stop"]
    stamp: float
    wall: float

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class LinkReport:
    """A node's link-emulation statistics.

    Parameters
    ----------
    node : str
        Reporting node's name, non-empty.
    wall : float
        Node's wall clock when sending [s].
    links : dict of str to dict
        Link name to ``LinkStats.as_dict()`` (see :mod:`gcf_mesh.netem`); values are ints or
        finite floats.
    malformed : int
        Messages this node dropped as malformed so far, >= 0.
    ticks : int
        Control (or physics) ticks this node computed so far, >= 0.
    missed : int
        Ticks that came due and were skipped or finished after the next was due, >= 0.
    skipped : int
        Ticks that came due while the node was still late, so were never computed, >= 0.
        Deadlines met: ``1 - missed / (ticks + skipped)``.
    """

    TYPE: ClassVar[str] = "links"
    node: str
    wall: float
    links: dict[str, dict[str, float | int]]
    malformed: int
    ticks: int
    missed: int
    skipped: int

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class JoinRequest:
    """A robot asking to join a running mesh, re-sent until the roster answers it.

    Parameters
    ----------
    nonce : str
        The request's own name (also the last chunk of its key), non-empty.
    wall : float
        Sender's wall clock when sending [s].
    started : float
        Sender's wall clock when its process started [s] (join-time measurements).
    want : dict
        What it asks for, every key optional: ``id`` (int), ``group`` (str), ``slot``
        ``[x, y]`` [m], ``pose`` ``[x, y, theta]``, ``v_max``, ``omega_max``. Checked by
        :func:`gcf_mesh.membership.parse_want`.
    """

    TYPE: ClassVar[str] = "join"
    nonce: str
    wall: float
    started: float
    want: dict[str, object]

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class Roster:
    """The supervisor's membership of a running mesh, re-sent once a second and on change.

    Parameters
    ----------
    version : int
        Increases with every change, >= 0.
    effective_tick : int
        First control tick the membership applies to, >= 0.
    start_wall : float
        Wall clock of the run's time zero [s] (a newcomer's clock).
    time_scale : float
        Simulation seconds per wall second.
    scenario : str
        The run's scenario file (YAML), which a newcomer builds everything from.
    members : dict
        ``{"robots": [...], "groups": [...]}``; checked by
        :func:`gcf_mesh.membership.decode_members`.
    replies : dict
        Join request nonce to the id given (int) or the reason it was refused (str).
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
    RobotState | VelocityCommand | PlantPose | Control | LinkReport | JoinRequest | Roster
)
M = TypeVar("M", bound=Message)

_CLASSES: tuple[type[Message], ...] = (
    RobotState,
    VelocityCommand,
    PlantPose,
    Control,
    LinkReport,
    JoinRequest,
    Roster,
)

MESSAGE_TYPES: Mapping[str, type[Message]] = MappingProxyType({c.TYPE: c for c in _CLASSES})
"""Type tag to message class."""


# --- Field checks ----------------------------------------------------------------------------
# Each check takes the field's name and a value and returns the value normalised (tuples for
# arrays, Python floats for numbers), or raises ValueError naming the field. The fast paths
# test exact types, which is all msgpack produces; the slow paths serve Python callers.

_Check = Callable[[str, object], object]


def _describe(value: object) -> str:
    # Never repr a whole payload-controlled container: it could be huge.
    if isinstance(value, (int, float, str, bytes)) and not isinstance(value, bool):
        text = repr(value)
        return text if len(text) <= 40 else text[:37] + "..."
    return type(value).__name__


def _finite(name: str, value: object) -> float:
    kind = type(value)
    if kind is float:
        if value - value == 0.0:  # type: ignore[operator]  # false for NaN and +-inf
            return value  # type: ignore[return-value]
    elif kind is int or (
        isinstance(value, numbers.Real) and not isinstance(value, (bool, numbers.Integral))
    ):
        try:
            number = float(value)  # type: ignore[arg-type]
        except OverflowError:
            number = math.inf
        if math.isfinite(number):
            return number
    elif isinstance(value, numbers.Integral) and not isinstance(value, bool):
        return _finite(name, int(value))
    else:
        raise ValueError(f"{name} must be a number, got {_describe(value)}")
    raise ValueError(f"{name} must be finite, got {_describe(value)}")


def _count(name: str, value: object) -> int:
    if type(value) is not int:
        if not isinstance(value, numbers.Integral) or isinstance(value, bool):
            raise ValueError(f"{name} must be an int, got {_describe(value)}")
        value = int(value)
    if value < 0:
        raise ValueError(f"{name} must be >= 0, got {value}")
    return value


def _tick(name: str, value: object) -> int:
    if type(value) is not int or value < -1:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < -1:
            raise ValueError(f"{name} must be an int >= -1, got {_describe(value)}")
        value = int(value)
    return value


MAX_ROBOT_ID = 2**31 - 1
"""Largest robot id (ids travel as 32-bit integers in many tools that read the streams)."""


def _robot_id(name: str, value: object) -> int:
    number = _count(name, value)
    if not 1 <= number <= MAX_ROBOT_ID:
        raise ValueError(f"{name} must be in [1, {MAX_ROBOT_ID}], got {number}")
    return number


def _text(name: str, value: object) -> str:
    if type(value) is not str or not value:
        raise ValueError(f"{name} must be a non-empty string, got {_describe(value)}")
    return value


def _vector(length: int) -> _Check:
    def check(name: str, value: object) -> tuple[float, ...]:
        if not isinstance(value, (tuple, list)):
            raise ValueError(f"{name} must be an array of {length} numbers, got {_describe(value)}")
        if len(value) != length:
            raise ValueError(f"{name} must have {length} elements, got {len(value)}")
        for item in value:
            if type(item) is not float or item - item != 0.0:
                break
        else:
            return value if type(value) is tuple else tuple(value)
        return tuple(_finite(f"{name}[{i}]", item) for i, item in enumerate(value))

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
    table: dict[str, dict[str, float | int]] = {}
    for link, stats in value.items():
        if type(link) is not str:
            raise ValueError(f"{name} keys must be strings, got {_describe(link)}")
        if not isinstance(stats, dict):
            raise ValueError(f"{name}[{link!r}] must be a map, got {_describe(stats)}")
        row: dict[str, float | int] = {}
        for key, number in stats.items():
            if type(key) is not str:
                raise ValueError(f"{name}[{link!r}] keys must be strings, got {_describe(key)}")
            field = f"{name}[{link!r}][{key!r}]"
            if type(number) is int:
                row[key] = number
            elif isinstance(number, numbers.Integral) and not isinstance(number, bool):
                row[key] = int(number)
            else:
                row[key] = _finite(field, number)
        # The same checks LinkStats applies (exact keys, sent = delivered + dropped), so that a
        # report that decodes is one every receiver can use.
        LinkStats.from_dict(row)
        table[link] = row
    return table


def _plain_map(name: str, value: object) -> dict[str, object]:
    # Only the shape here; the receiver that reads the map checks its contents.
    if not isinstance(value, dict) or any(type(k) is not str for k in value):
        raise ValueError(f"{name} must be a map with string keys, got {_describe(value)}")
    return value


def _check_for(name: str, hint: object) -> _Check:
    """Pick the check for one dataclass field from its name and annotation."""
    if name == "robot_id":
        return _robot_id
    if name == "tick":
        return _tick
    if hint is int:
        return _count
    if hint is float:
        return _finite
    if hint is str:
        return _text
    origin, args = get_origin(hint), get_args(hint)
    if origin is tuple and args and all(arg is float for arg in args):
        return _vector(len(args))
    if origin is Literal and all(type(arg) is str for arg in args):
        return _one_of(args)
    if hint == dict[str, dict[str, float | int]]:
        return _stats_table
    if hint == dict[str, object]:
        return _plain_map
    raise TypeError(f"no wire check for field {name!r} of type {hint!r}")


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
    # Every key a valid map of this type has, envelope included.
    keys: frozenset[str]


def _spec(cls: type[Message]) -> _Spec:
    hints = get_type_hints(cls)
    specs = []
    for f in fields(cls):
        wire = _WIRE_KEYS.get(f.name, f.name)
        if wire in _ENVELOPE:
            raise TypeError(
                f"field {cls.__name__}.{f.name} has no wire key apart from the envelope"
            )
        specs.append((f.name, wire, _check_for(f.name, hints[f.name])))
    return _Spec(
        cls=cls,
        tag=cls.TYPE,
        fields=tuple(specs),
        keys=frozenset(wire for _, wire, _ in specs) | _ENVELOPE,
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
        A msgpack map ``{"v": SCHEMA_VERSION, "t": msg.TYPE, <fields>...}``.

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
        payload[wire] = getattr(msg, name)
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
        The payload as received.
    expected : type, optional
        The message class the key implies; any other type is refused.

    Returns
    -------
    Message
        A valid message of the expected class (if given).

    Raises
    ------
    WireError
        For anything that is not a valid message of :data:`SCHEMA_VERSION`: not msgpack, not a
        map, wrong or missing version, unknown or unexpected type tag, missing or unknown
        fields, wrong types (bools are not ints; ints are accepted as floats), arrays of the
        wrong length, NaN or infinite numbers, negative ids or counters.
    """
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
        missing = spec.keys - obj.keys()
        if missing:
            raise WireError(f"{tag} message: missing field(s) {sorted(missing)}")
        unknown = sorted(_describe(key) for key in obj.keys() - spec.keys)
        raise WireError(f"{tag} message: unknown field(s) {unknown}")

    # Bypass __init__: the checks below are the ones __post_init__ would run, done once.
    msg = object.__new__(spec.cls)
    try:
        for name, wire, check in spec.fields:
            object.__setattr__(msg, name, check(wire, obj[wire]))
    except ValueError as exc:
        raise WireError(f"{tag} message: {exc}") from None
    return msg
