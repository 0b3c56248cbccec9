"""JSON Schemas of the MCAP channels gcf-mesh records, so Foxglove opens a run without plugins.

Every channel of a recording has message encoding ``"json"`` and a schema with encoding
``"jsonschema"``: the schema record's ``name`` is a key of :data:`SCHEMAS` and its ``data`` is
:func:`schema_bytes` of that name. One schema record serves every channel of that type.

Channel layout
--------------
Topic names belong to the recorder (:mod:`gcf_mesh.recording.recorder`); the schema of each
kind of channel is fixed here:

=============================  =============================  ================================
channel                        schema                         content
=============================  =============================  ================================
``/scene``                     ``foxglove.SceneUpdate``       robots, slots, links, labels
``/tf``                        ``foxglove.FrameTransforms``   ``world`` -> ``robot_<id>``
``/rosout``                    ``foxglove.Log``               log lines
``/robot_<id>/pose``           ``gcf_mesh.Pose2D``            the plant's (true) pose
``/robot_<id>/state``          ``gcf_mesh.RobotState``        the state a robot broadcasts
``/robot_<id>/cmd``            ``gcf_mesh.VelocityCommand``   the command a robot sends
``/robot_<id>/e_f``            ``gcf_mesh.FormationError``    ``e_f``, ``V``, convergence
``/links``                     ``gcf_mesh.LinkStats``         one message per emulated link
``/nodes``                     ``gcf_mesh.NodeStats``         a node's tick and drop counters
``/events``                    ``gcf_mesh.Event``             the supervisor's events
``/membership``                ``gcf_mesh.Membership``        robots joining or leaving groups
``/formation``                 ``gcf_mesh.FormationSwitch``   a group's formation switched
``/gcf/summary``               ``gcf_mesh.Summary``           the end-of-run summary, once
=============================  =============================  ================================

The three ``foxglove.*`` schemas are Foxglove's official ones, shipped as package data in
``foxglove_schemas/`` (``Log.json``, ``FrameTransforms.json``, ``SceneUpdate.json``) and read
at import: ``tools/refresh_foxglove_schemas.py`` writes them from the npm package
``@foxglove/schemas`` (the version in ``manifest.json``, with each file's sha256, which a test
checks), in the form of Foxglove's own ``schemas/jsonschema/<Name>.json`` files. So Foxglove's
3D, Log and transform panels take the channels as their own, and every message the recorder
writes on them carries what those schemas require.

The ``gcf_mesh.*`` records are plain objects for the Plot, Raw Messages and State Transitions
panels. Each is declared once, as a :class:`Record` (:data:`RECORDS`): a table of
:class:`Field` (name, JSON type, description with unit, minimum, required, and where its
value comes from). The table gives both the schema (:meth:`Record.schema`: closed,
``"additionalProperties": false``, every field it always carries in ``"required"``) and the
record the recorder writes (:meth:`Record.build`); the recorder's hand-written formatters of
its high-rate topics are tested byte for byte against ``Record.build``.

Conventions
-----------
* ``timestamp`` is a :data:`TIME` object ``{"sec", "nsec"}``: when the recorder logged the
  message (its MCAP log time); :func:`to_time` builds it from nanoseconds. ``t`` is
  simulation time [s] and ``tick`` the control tick (-1 for a robot's announcement before
  tick 0).
* Units: metres, radians, seconds; ``v`` [m/s], ``omega`` [rad/s].
* Foxglove's JSON Schema reader (``parseJsonSchema`` of Foxglove Studio's ``mcap-support``)
  needs one ``"type"`` string per field (or a ``"oneOf"`` of numeric constants) and a
  ``"properties"`` map on every object, and refuses ``"null"`` and type unions. A value that
  may be unknown (``Event.t``, ``Event.robot_id``, ``Membership.group``,
  ``Membership.slot``) is therefore an optional field: the writer omits the key instead of
  writing ``null``, and a reader takes a missing key for ``None``. Free-form objects
  (``Event.detail``, ``Summary.summary``) declare empty ``"properties"``.
* JSON has no NaN or infinity: writers must not put non-finite floats in a message.

The schemas declare no ``"$schema"``, as Foxglove's do not; they use only keywords that mean
the same in JSON Schema draft-07 and draft 2020-12, and the tests check them against 2020-12.
Treat every dict here as read-only: :func:`schema_bytes` caches its serialisation.
"""

from __future__ import annotations

import copy
import functools
import importlib.resources
import json
import operator
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Final, NamedTuple

if TYPE_CHECKING:
    from gcf_mesh.measurement import TickRow
    from gcf_mesh.netem import LinkStats

__all__ = [
    "EVENT",
    "FORMATION",
    "FORMATION_ERROR",
    "FOXGLOVE_DIR",
    "FOXGLOVE_MANIFEST",
    "LINK_STATS",
    "MEMBERSHIP",
    "NODE_STATS",
    "POSE_2D",
    "RECORDS",
    "ROBOT_STATE",
    "SCHEMAS",
    "SUMMARY",
    "TIME",
    "VELOCITY_COMMAND",
    "EventSample",
    "Field",
    "FollowerError",
    "FormationSwitch",
    "LinkSample",
    "MembershipChange",
    "Record",
    "schema_bytes",
    "to_time",
]

_NS_PER_S: Final = 1_000_000_000

TIME: Final[dict[str, Any]] = {
    "type": "object",
    "title": "time",
    "description": "When the message was logged (its MCAP log time)",
    "properties": {
        "sec": {"type": "integer", "minimum": 0, "description": "Whole seconds"},
        "nsec": {
            "type": "integer",
            "minimum": 0,
            "maximum": 999999999,
            "description": "Nanoseconds past `sec`",
        },
    },
    "required": ["sec", "nsec"],
    "additionalProperties": False,
}
"""A timestamp ``{"sec": int >= 0, "nsec": int in [0, 1e9)}``, Foxglove's ``time`` shape.

The ``"title": "time"`` matches Foxglove's own time fields; unlike theirs, both fields are
required and nothing else is allowed."""


def to_time(ns: int) -> dict[str, int]:
    """Convert nanoseconds (since the Unix epoch, or since the run's start) to a :data:`TIME`.

    Parameters
    ----------
    ns : int
        Non-negative integer nanoseconds (numpy integers are accepted, bools are not).

    Returns
    -------
    dict of str to int
        ``{"sec": ns // 1e9, "nsec": ns % 1e9}``.

    Raises
    ------
    TypeError
        If ``ns`` is not an integer.
    ValueError
        If ``ns`` is negative (Foxglove times are unsigned).
    """
    if isinstance(ns, bool):
        raise TypeError("ns must be an int, got a bool")
    try:
        value = operator.index(ns)
    except TypeError:
        raise TypeError(f"ns must be an int, got {type(ns).__name__}") from None
    if value < 0:
        raise ValueError(f"ns must be >= 0, got {value}")
    sec, nsec = divmod(value, _NS_PER_S)
    return {"sec": sec, "nsec": nsec}


# --------------------------------------------------------------------------------------------
# Foxglove's schemas: the official files, as tools/refresh_foxglove_schemas.py fetched them.

FOXGLOVE_DIR: Final = importlib.resources.files(__package__) / "foxglove_schemas"
"""The folder of Foxglove's schema files (package data) and their ``manifest.json``."""

FOXGLOVE_MANIFEST: Final[Mapping[str, Any]] = MappingProxyType(
    json.loads((FOXGLOVE_DIR / "manifest.json").read_text(encoding="utf-8"))
)
"""``manifest.json``: the npm package and version the files come from, and their sha256."""


def _foxglove_schemas() -> list[dict[str, Any]]:
    """Every schema file the manifest lists, parsed."""
    return [
        json.loads((FOXGLOVE_DIR / name).read_text(encoding="utf-8"))
        for name in FOXGLOVE_MANIFEST["files"]
    ]


# --------------------------------------------------------------------------------------------
# gcf-mesh's own records: each declared once, as a table of fields. The table is the source of
# the record's schema (Record.schema) and of its mapping from what the recorder is given
# (Record.build); the recorder's fast formatters are tested byte for byte against build.


@dataclass(frozen=True)
class Field:
    """One field of a record.

    ``get`` reads the field's value from the record's source (the message or sample the
    recorder is given); None means absent, allowed only when not ``required``. A closed object
    lists its ``fields``, which read the value ``get`` returned; an ``"object"`` without
    ``fields`` is free-form."""

    name: str
    type: str  # JSON type: "number", "integer", "string", "boolean" or "object"
    description: str  # with the unit in brackets
    get: Callable[[Any], Any]
    minimum: float | None = None
    required: bool = True
    enum: tuple[str, ...] = ()
    fields: tuple[Field, ...] = ()

    def schema(self) -> dict[str, Any]:
        """This field's JSON Schema."""
        if self.fields:
            return _closed(self.fields, {"description": self.description})
        out: dict[str, Any] = {"type": self.type, "description": self.description}
        if self.minimum is not None:
            out["minimum"] = self.minimum
        if self.enum:
            out["enum"] = list(self.enum)
        if self.type == "object":  # Foxglove wants "properties" on every object, even empty
            out["properties"] = {}
        return out


def _closed(fields: tuple[Field, ...], head: dict[str, Any]) -> dict[str, Any]:
    """A closed object schema of ``fields``: every required field listed, nothing else."""
    return {
        **head,
        "type": "object",
        "properties": {f.name: f.schema() for f in fields},
        "required": [f.name for f in fields if f.required],
        "additionalProperties": False,
    }


def _values(fields: tuple[Field, ...], source: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in fields:
        value = f.get(source)
        if value is None:
            if f.required:
                raise ValueError(f"{f.name} is required")
            continue
        out[f.name] = _values(f.fields, value) if f.fields else value
    return out


@dataclass(frozen=True)
class Record:
    """A ``gcf_mesh.*`` record: a :data:`TIME` ``timestamp``, then ``fields`` in this order
    (the order they are written in)."""

    title: str
    description: str
    fields: tuple[Field, ...]

    def schema(self) -> dict[str, Any]:
        """The record's JSON Schema (closed, every required field in ``"required"``)."""
        schema = _closed(self.fields, {"title": self.title, "description": self.description})
        schema["properties"] = {"timestamp": copy.deepcopy(TIME), **schema["properties"]}
        schema["required"] = ["timestamp", *schema["required"]]
        return schema

    def build(self, source: Any, timestamp: dict[str, int]) -> dict[str, Any]:
        """The record of ``source`` logged at ``timestamp`` (a :data:`TIME`), as written."""
        return {"timestamp": timestamp, **_values(self.fields, source)}


class FollowerError(NamedTuple):
    """The source of a ``gcf_mesh.FormationError``: the follower ``row.followers[m]``."""

    row: TickRow
    m: int
    tolerance: float  # convergence tolerance on |e_f| [m]


class LinkSample(NamedTuple):
    """The source of a ``gcf_mesh.LinkStats``: one link of a node's report."""

    node: str
    link: str
    stats: LinkStats


class EventSample(NamedTuple):
    """The source of a ``gcf_mesh.Event``."""

    kind: str
    t: float | None
    robot_id: int | None
    detail: dict[str, Any] | None


class MembershipChange(NamedTuple):
    """The source of a ``gcf_mesh.Membership``."""

    kind: str
    robot_id: int
    tick: int
    version: int
    members: dict[str, Any]
    group: str | None
    slot: tuple[float, float] | None


class FormationSwitch(NamedTuple):
    """The source of a ``gcf_mesh.FormationSwitch``."""

    tick: int
    group: str
    source: str
    version: int
    formation: dict[str, Any]
    members: dict[str, Any]


_T = "Simulation time [s]"
_TICK = "Control tick (-1 for a robot's announcement before tick 0)"
_V = "Linear speed [m/s]"
_OMEGA = "Turn rate [rad/s]"


def _xy(name: str, description: str, get: Callable[[Any], Any], **kw: Any) -> Field:
    """A closed ``{"x", "y"}`` [m] read from the pair ``get`` returns."""
    fields = (
        Field("x", "number", "x [m]", lambda p: p[0]),
        Field("y", "number", "y [m]", lambda p: p[1]),
    )
    return Field(name, "object", description, get, fields=fields, **kw)


def _message_head() -> tuple[Field, ...]:
    """``t``, ``tick`` and ``robot_id`` of a robot's or the plant's message."""
    return (
        Field("t", "number", _T, lambda m: m.stamp),
        Field("tick", "integer", _TICK, lambda m: m.tick, minimum=-1),
        Field("robot_id", "integer", "Robot id", lambda m: m.robot_id, minimum=1),
    )


POSE_2D: Final = Record(
    "gcf_mesh.Pose2D",
    "A robot's planar pose at a tick",
    (
        *_message_head(),
        Field("x", "number", "x [m]", lambda m: m.pose[0]),
        Field("y", "number", "y [m]", lambda m: m.pose[1]),
        Field("theta", "number", "Heading [rad]", lambda m: m.pose[2]),
    ),
)
"""``/robot_<id>/pose``, from a :class:`~gcf_mesh.messages.PlantPose`."""

ROBOT_STATE: Final = Record(
    "gcf_mesh.RobotState",
    "The state a robot broadcasts to its neighbours at a tick",
    (
        *_message_head(),
        Field(
            "pose",
            "object",
            "The robot's pose",
            lambda m: m.pose,
            fields=(
                Field("x", "number", "x [m]", lambda p: p[0]),
                Field("y", "number", "y [m]", lambda p: p[1]),
                Field("theta", "number", "Heading [rad]", lambda p: p[2]),
            ),
        ),
        Field(
            "inputs",
            "object",
            "The robot's command at that tick",
            lambda m: m.inputs,
            fields=(
                Field("v", "number", _V, lambda u: u[0]),
                Field("omega", "number", _OMEGA, lambda u: u[1]),
            ),
        ),
        _xy(
            "reference",
            "The robot's own reference point (the path leader's is its position)",
            lambda m: m.reference,
        ),
        Field(
            "formation",
            "object",
            "The robot's estimate of the formation frame",
            lambda m: m.formation,
            fields=(
                Field("theta", "number", "Formation heading theta_F [rad]", lambda f: f[0]),
                Field("v", "number", "Formation speed v_F [m/s]", lambda f: f[1]),
                Field("omega", "number", "Formation turn rate omega_F [rad/s]", lambda f: f[2]),
            ),
        ),
        _xy("slot", "The robot's slot in the formation frame", lambda m: m.slot),
        Field(
            "stale_neighbours",
            "integer",
            "Neighbours the robot considered stale at that tick",
            lambda m: m.stale_neighbours,
            minimum=0,
        ),
        Field(
            "path_index",
            "integer",
            "The path leader's path state: a waypoint path's current target (0 otherwise);"
            " a successor continues the path from it (absent in recordings made before"
            " failover)",
            lambda m: m.path_index,
            minimum=0,
            required=False,
        ),
    ),
)
"""``/robot_<id>/state``, from a :class:`~gcf_mesh.messages.RobotState`."""

VELOCITY_COMMAND: Final = Record(
    "gcf_mesh.VelocityCommand",
    "The unicycle command a robot sends its plant at a tick",
    (
        *_message_head(),
        Field("v", "number", _V, lambda m: m.v),
        Field("omega", "number", _OMEGA, lambda m: m.omega),
    ),
)
"""``/robot_<id>/cmd``, from a :class:`~gcf_mesh.messages.VelocityCommand`."""


def _e_f(s: FollowerError) -> float:
    return float(s.row.e_f[s.m])


FORMATION_ERROR: Final = Record(
    "gcf_mesh.FormationError",
    "A follower's formation error at a tick, measured against its true slot",
    (
        Field("t", "number", _T, lambda s: s.row.t),
        Field("tick", "integer", _TICK, lambda s: s.row.tick, minimum=-1),
        Field("robot_id", "integer", "Robot id", lambda s: s.row.followers[s.m], minimum=1),
        Field(
            "e_f", "number", "Formation error e_f (Eq. 32) [m], negative when behind the slot", _e_f
        ),
        Field("abs_e_f", "number", "|e_f| [m]", lambda s: abs(_e_f(s)), minimum=0),
        Field(
            "lyapunov",
            "number",
            "Lyapunov function V (Eq. 29)",
            lambda s: float(s.row.lyapunov[s.m]),
            minimum=0,
        ),
        Field(
            "converged",
            "boolean",
            "Whether |e_f| is within the convergence tolerance",
            lambda s: abs(_e_f(s)) < s.tolerance,
        ),
    ),
)
"""``/robot_<id>/e_f``, from a :class:`FollowerError`."""

LINK_STATS: Final = Record(
    "gcf_mesh.LinkStats",
    "Cumulative statistics of one emulated link, as its node last reported them",
    (
        Field("node", "string", "Reporting node", lambda s: s.node),
        Field("link", "string", "Link name", lambda s: s.link),
        Field("sent", "integer", "Messages offered to the link", lambda s: s.stats.sent, minimum=0),
        Field(
            "delivered",
            "integer",
            "Messages the link delivered",
            lambda s: s.stats.delivered,
            minimum=0,
        ),
        Field("dropped", "integer", "Messages the link lost", lambda s: s.stats.dropped, minimum=0),
        Field(
            "loss_rate",
            "number",
            "dropped / sent (0 when nothing was sent)",
            lambda s: s.stats.loss_rate,
            minimum=0,
        ),
        Field(
            "mean_delay",
            "number",
            "Mean delay of delivered messages [s]",
            lambda s: s.stats.mean_delay,
            minimum=0,
        ),
        Field(
            "max_delay",
            "number",
            "Largest delivered delay [s]",
            lambda s: s.stats.delay_max,
            minimum=0,
        ),
        Field(
            "queued",
            "integer",
            "Delivered messages the receiver's queue delayed (a receive capacity)",
            lambda s: s.stats.queued,
            minimum=0,
            required=False,  # absent from recordings made before receive capacities
        ),
        Field(
            "queue_dropped",
            "integer",
            "Delivered messages the receiver's full queue dropped",
            lambda s: s.stats.queue_dropped,
            minimum=0,
            required=False,  # absent from recordings made before receive capacities
        ),
    ),
)
"""``/links``, from a :class:`LinkSample`."""

NODE_STATS: Final = Record(
    "gcf_mesh.NodeStats",
    "A node's cumulative tick and drop counters",
    (
        Field("node", "string", "Reporting node", lambda r: r.node),
        Field(
            "ticks",
            "integer",
            "Control (or physics) ticks the node computed so far",
            lambda r: r.ticks,
            minimum=0,
        ),
        Field(
            "missed",
            "integer",
            "Ticks due that were skipped or finished late",
            lambda r: r.missed,
            minimum=0,
        ),
        Field(
            "skipped",
            "integer",
            "Ticks due while the node was late, never computed",
            lambda r: r.skipped,
            minimum=0,
        ),
        Field(
            "malformed",
            "integer",
            "Messages the node dropped as malformed so far",
            lambda r: r.malformed,
            minimum=0,
        ),
        Field(
            "out_of_window",
            "integer",
            "Messages dropped for a tick or stamp outside the node's window; absent in "
            "recordings older than this field",
            lambda r: r.out_of_window,
            minimum=0,
            required=False,
        ),
        Field(
            "overflow",
            "integer",
            "Messages the node's full inbox dropped; absent in older recordings",
            lambda r: r.overflow,
            minimum=0,
            required=False,
        ),
        Field(
            "final",
            "boolean",
            "The node's last report, sent as it stopped; absent in older recordings",
            lambda r: r.final,
            required=False,
        ),
    ),
)
"""``/nodes``, from a :class:`~gcf_mesh.messages.LinkReport`."""

EVENT: Final = Record(
    "gcf_mesh.Event",
    "Something the supervisor noticed",
    (
        Field("event", "string", "Event kind, e.g. started, robot_lost", lambda e: e.kind),
        Field("detail", "object", "The event's other fields", lambda e: e.detail or {}),
        Field(
            "t",
            "number",
            "Simulation time [s]; absent when not known",
            lambda e: e.t,
            required=False,
        ),
        Field(
            "robot_id",
            "integer",
            "Robot concerned; absent when none",
            lambda e: e.robot_id,
            minimum=1,
            required=False,
        ),
    ),
)
"""``/events``, from an :class:`EventSample`."""

SUMMARY: Final = Record(
    "gcf_mesh.Summary",
    "The supervisor's end-of-run summary",
    (Field("summary", "object", "The summary, as the supervisor wrote it", lambda s: s),),
)
"""``/gcf/summary``, from the summary dict."""

MEMBERSHIP: Final = Record(
    "gcf_mesh.Membership",
    "A robot joining or leaving; the membership from tick on",
    (
        Field("robot_id", "integer", "Robot id", lambda c: c.robot_id, minimum=1),
        Field("event", "string", "What happened", lambda c: c.kind, enum=("join", "leave")),
        Field(
            "tick",
            "integer",
            "First control tick of the new membership",
            lambda c: c.tick,
            minimum=0,
        ),
        Field("version", "integer", "Roster version", lambda c: c.version, minimum=0),
        Field(
            "members",
            "object",
            "The whole new membership, as Roster.members carries it",
            lambda c: c.members,
        ),
        Field(
            "group",
            "string",
            "Group joined or left; absent when none",
            lambda c: c.group,
            required=False,
        ),
        _xy(
            "slot",
            "Slot in the group's formation frame; absent when none",
            lambda c: c.slot,
            required=False,
        ),
    ),
)
"""``/membership``, from a :class:`MembershipChange`."""

FORMATION: Final = Record(
    "gcf_mesh.FormationSwitch",
    "A group's (or the leaders') formation switched; the membership from tick on",
    (
        Field(
            "tick",
            "integer",
            "First control tick of the new formation",
            lambda c: c.tick,
            minimum=0,
        ),
        Field(
            "group",
            "string",
            "Group switched, or 'leaders' for the leaders' formation",
            lambda c: c.group,
        ),
        Field(
            "source",
            "string",
            "What asked for it: the scenario's schedule or a gcf-mesh formation request",
            lambda c: c.source,
            enum=("schedule", "request"),
        ),
        Field(
            "version", "integer", "Roster version (0 in lockstep)", lambda c: c.version, minimum=0
        ),
        Field(
            "formation",
            "object",
            "The new formation, as a scenario's groups[].formation",
            lambda c: c.formation,
        ),
        Field(
            "members",
            "object",
            "The whole membership from tick on, as Roster.members carries it",
            lambda c: c.members,
        ),
    ),
)
"""``/formation``, from a :class:`FormationSwitch`."""

RECORDS: Final[Mapping[str, Record]] = MappingProxyType(
    {
        r.title: r
        for r in (
            POSE_2D,
            ROBOT_STATE,
            VELOCITY_COMMAND,
            FORMATION_ERROR,
            LINK_STATS,
            NODE_STATS,
            EVENT,
            SUMMARY,
            MEMBERSHIP,
            FORMATION,
        )
    }
)
"""Every ``gcf_mesh.*`` record by schema name."""

SCHEMAS: Final[Mapping[str, dict[str, Any]]] = MappingProxyType(
    {
        **{schema["title"]: schema for schema in _foxglove_schemas()},
        **{name: record.schema() for name, record in RECORDS.items()},
    }
)
"""Schema name (the MCAP schema record's ``name``, equal to the schema's ``"title"``) to the
JSON Schema. Read-only: the mapping cannot be changed, and the dicts must not be."""


@functools.cache
def schema_bytes(name: str) -> bytes:
    """The MCAP schema record ``data`` of ``name``: its schema as compact UTF-8 JSON.

    Parameters
    ----------
    name : str
        A key of :data:`SCHEMAS`, e.g. ``"foxglove.SceneUpdate"``.

    Returns
    -------
    bytes
        ``json.dumps(SCHEMAS[name])`` without whitespace; computed once per name.

    Raises
    ------
    KeyError
        If ``name`` is not a known schema.
    """
    try:
        schema = SCHEMAS[name]
    except KeyError:
        raise KeyError(f"unknown schema {name!r}; known: {sorted(SCHEMAS)}") from None
    return json.dumps(schema, separators=(",", ":"), ensure_ascii=False).encode()
