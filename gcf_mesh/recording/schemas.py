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
``/gcf/summary``               ``gcf_mesh.Summary``           the end-of-run summary, once
=============================  =============================  ================================

The three ``foxglove.*`` schemas are Foxglove's official ones, shipped as package data in
``foxglove_schemas/`` (``Log.json``, ``FrameTransforms.json``, ``SceneUpdate.json``) and read
at import: ``tools/refresh_foxglove_schemas.py`` writes them from the npm package
``@foxglove/schemas`` (the version in ``manifest.json``, with each file's sha256, which a test
checks), in the form of Foxglove's own ``schemas/jsonschema/<Name>.json`` files. So Foxglove's
3D, Log and transform panels take the channels as their own, and every message the recorder
writes on them carries what those schemas require. The ``gcf_mesh.*`` schemas are plain
objects for the Plot, Raw Messages and State Transitions panels; each is closed
(``"additionalProperties": false``) and lists every field it always carries in
``"required"``.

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
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, Final

__all__ = ["FOXGLOVE_DIR", "FOXGLOVE_MANIFEST", "SCHEMAS", "TIME", "schema_bytes", "to_time"]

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
# gcf-mesh's own schemas.


def _number(description: str, *, minimum: float | None = None) -> dict[str, Any]:
    out: dict[str, Any] = {"type": "number", "description": description}
    if minimum is not None:
        out["minimum"] = minimum
    return out


def _integer(description: str, *, minimum: int | None = None) -> dict[str, Any]:
    out: dict[str, Any] = {"type": "integer", "description": description}
    if minimum is not None:
        out["minimum"] = minimum
    return out


def _string(description: str, **extra: Any) -> dict[str, Any]:
    return {"type": "string", "description": description, **extra}


def _closed(
    properties: dict[str, dict[str, Any]],
    *,
    title: str | None = None,
    description: str,
    optional: tuple[str, ...] = (),
) -> dict[str, Any]:
    """A closed object schema: every property not in ``optional`` is required."""
    unknown = set(optional) - properties.keys()
    if unknown:  # pragma: no cover - a typo in this module
        raise ValueError(f"optional names unknown properties {sorted(unknown)}")
    out: dict[str, Any] = {} if title is None else {"title": title}
    out.update(
        {
            "description": description,
            "type": "object",
            "properties": properties,
            "required": [name for name in properties if name not in optional],
            "additionalProperties": False,
        }
    )
    return out


def _free(description: str) -> dict[str, Any]:
    """A free-form object (Foxglove wants ``"properties"`` on every object, even empty)."""
    return {"type": "object", "description": description, "properties": {}}


def _timestamp() -> dict[str, Any]:
    return copy.deepcopy(TIME)  # a fresh copy per use: no aliasing between schemas


def _t() -> dict[str, Any]:
    return _number("Simulation time [s]")


def _tick() -> dict[str, Any]:
    return _integer("Control tick (-1 for a robot's announcement before tick 0)", minimum=-1)


def _robot_id() -> dict[str, Any]:
    return _integer("Robot id", minimum=1)


def _xy(description: str) -> dict[str, Any]:
    return _closed({"x": _number("x [m]"), "y": _number("y [m]")}, description=description)


_POSE_2D = _closed(
    {
        "timestamp": _timestamp(),
        "t": _t(),
        "tick": _tick(),
        "robot_id": _robot_id(),
        "x": _number("x [m]"),
        "y": _number("y [m]"),
        "theta": _number("Heading [rad]"),
    },
    title="gcf_mesh.Pose2D",
    description="A robot's planar pose at a tick",
)

_ROBOT_STATE = _closed(
    {
        "timestamp": _timestamp(),
        "t": _t(),
        "tick": _tick(),
        "robot_id": _robot_id(),
        "pose": _closed(
            {"x": _number("x [m]"), "y": _number("y [m]"), "theta": _number("Heading [rad]")},
            description="The robot's pose",
        ),
        "inputs": _closed(
            {"v": _number("Linear speed [m/s]"), "omega": _number("Turn rate [rad/s]")},
            description="The robot's command at that tick",
        ),
        "reference": _xy("The robot's own reference point (the path leader's is its position)"),
        "formation": _closed(
            {
                "theta": _number("Formation heading theta_F [rad]"),
                "v": _number("Formation speed v_F [m/s]"),
                "omega": _number("Formation turn rate omega_F [rad/s]"),
            },
            description="The robot's estimate of the formation frame",
        ),
        "slot": _xy("The robot's slot in the formation frame"),
        "stale_neighbours": _integer(
            "Neighbours the robot considered stale at that tick", minimum=0
        ),
    },
    title="gcf_mesh.RobotState",
    description="The state a robot broadcasts to its neighbours at a tick",
)

_VELOCITY_COMMAND = _closed(
    {
        "timestamp": _timestamp(),
        "t": _t(),
        "tick": _tick(),
        "robot_id": _robot_id(),
        "v": _number("Linear speed [m/s]"),
        "omega": _number("Turn rate [rad/s]"),
    },
    title="gcf_mesh.VelocityCommand",
    description="The unicycle command a robot sends its plant at a tick",
)

_FORMATION_ERROR = _closed(
    {
        "timestamp": _timestamp(),
        "t": _t(),
        "tick": _tick(),
        "robot_id": _robot_id(),
        "e_f": _number("Formation error e_f (Eq. 32) [m], negative when behind the slot"),
        "abs_e_f": _number("|e_f| [m]", minimum=0),
        "lyapunov": _number("Lyapunov function V (Eq. 29)", minimum=0),
        "converged": {
            "type": "boolean",
            "description": "Whether |e_f| is within the convergence tolerance",
        },
    },
    title="gcf_mesh.FormationError",
    description="A follower's formation error at a tick, measured against its true slot",
)

_LINK_STATS = _closed(
    {
        "timestamp": _timestamp(),
        "node": _string("Reporting node"),
        "link": _string("Link name"),
        "sent": _integer("Messages offered to the link", minimum=0),
        "delivered": _integer("Messages the link delivered", minimum=0),
        "dropped": _integer("Messages the link lost", minimum=0),
        "loss_rate": _number("dropped / sent (0 when nothing was sent)", minimum=0),
        "mean_delay": _number("Mean delay of delivered messages [s]", minimum=0),
        "max_delay": _number("Largest delivered delay [s]", minimum=0),
    },
    title="gcf_mesh.LinkStats",
    description="Cumulative statistics of one emulated link, as its node last reported them",
)

_NODE_STATS = _closed(
    {
        "timestamp": _timestamp(),
        "node": _string("Reporting node"),
        "ticks": _integer("Control (or physics) ticks the node computed so far", minimum=0),
        "missed": _integer("Ticks due that were skipped or finished late", minimum=0),
        "skipped": _integer("Ticks due while the node was late, never computed", minimum=0),
        "malformed": _integer("Messages the node dropped as malformed so far", minimum=0),
        "out_of_window": _integer(
            "Messages dropped for a tick or stamp outside the node's window; absent in "
            "recordings older than this field",
            minimum=0,
        ),
        "overflow": _integer(
            "Messages the node's full inbox dropped; absent in older recordings", minimum=0
        ),
    },
    title="gcf_mesh.NodeStats",
    description="A node's cumulative tick and drop counters",
    optional=("out_of_window", "overflow"),
)

_EVENT = _closed(
    {
        "timestamp": _timestamp(),
        "event": _string("Event kind, e.g. started, robot_lost"),
        "t": _number("Simulation time [s]; absent when not known"),
        "robot_id": _integer("Robot concerned; absent when none", minimum=1),
        "detail": _free("The event's other fields"),
    },
    title="gcf_mesh.Event",
    description="Something the supervisor noticed",
    optional=("t", "robot_id"),
)

_SUMMARY = _closed(
    {"timestamp": _timestamp(), "summary": _free("The summary, as the supervisor wrote it")},
    title="gcf_mesh.Summary",
    description="The supervisor's end-of-run summary",
)

_MEMBERSHIP = _closed(
    {
        "timestamp": _timestamp(),
        "robot_id": _robot_id(),
        "event": _string("What happened", enum=["join", "leave"]),
        "group": _string("Group joined or left; absent when none"),
        "slot": _xy("Slot in the group's formation frame; absent when none"),
        "tick": _integer("First control tick of the new membership", minimum=0),
        "version": _integer("Roster version", minimum=0),
        "members": _free("The whole new membership, as Roster.members carries it"),
    },
    title="gcf_mesh.Membership",
    description="A robot joining or leaving; the membership from tick on",
    optional=("group", "slot"),
)

SCHEMAS: Final[Mapping[str, dict[str, Any]]] = MappingProxyType(
    {
        schema["title"]: schema
        for schema in (
            *_foxglove_schemas(),
            _POSE_2D,
            _ROBOT_STATE,
            _VELOCITY_COMMAND,
            _FORMATION_ERROR,
            _LINK_STATS,
            _NODE_STATS,
            _EVENT,
            _SUMMARY,
            _MEMBERSHIP,
        )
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
