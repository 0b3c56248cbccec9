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

The three ``foxglove.*`` schemas are Foxglove's published ones, copied verbatim from
``foxglove/schemas`` (``schemas/jsonschema/<Name>.json``, commits named at each constant), so
Foxglove's 3D, Log and transform panels take the channels as their own. The ``gcf_mesh.*``
schemas are plain objects for the Plot, Raw Messages and State Transitions panels; each is
closed (``"additionalProperties": false``) and lists every field it always carries in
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
import json
import operator
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, Final

__all__ = ["SCHEMAS", "TIME", "schema_bytes", "to_time"]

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
# Foxglove's schemas, verbatim. Their descriptions are longer than a line; splitting them would
# make the copy harder to check against the source, hence the file-wide exemption below.
# ruff: noqa: E501

# foxglove/schemas @ ad820c517cf4af715cb788a814250d75e46c711e, schemas/jsonschema/Log.json
_FOXGLOVE_LOG: Final[dict[str, Any]] = {
    "title": "foxglove.Log",
    "description": "A log message",
    "$comment": "Generated by https://github.com/foxglove/schemas",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "title": "time",
            "properties": {
                "sec": {"type": "integer", "minimum": 0},
                "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
            },
            "description": "Timestamp of log message",
        },
        "level": {
            "title": "foxglove.LogLevel",
            "description": "Log level",
            "oneOf": [
                {"title": "UNKNOWN", "const": 0},
                {"title": "DEBUG", "const": 1},
                {"title": "INFO", "const": 2},
                {"title": "WARNING", "const": 3},
                {"title": "ERROR", "const": 4},
                {"title": "FATAL", "const": 5},
            ],
        },
        "message": {"type": "string", "description": "Log message"},
        "name": {"type": "string", "description": "Process or node name"},
        "file": {"type": "string", "description": "Filename"},
        "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"},
    },
}

# foxglove/schemas @ 97c9103716db8c25a845f179e1c0652e75fda94c,
# schemas/jsonschema/FrameTransforms.json
_FOXGLOVE_FRAME_TRANSFORMS: Final[dict[str, Any]] = {
    "title": "foxglove.FrameTransforms",
    "description": "An array of FrameTransform messages",
    "$comment": "Generated by https://github.com/foxglove/schemas",
    "type": "object",
    "properties": {
        "transforms": {
            "type": "array",
            "items": {
                "title": "foxglove.FrameTransform",
                "description": "A transform between two reference frames in 3D space",
                "type": "object",
                "properties": {
                    "timestamp": {
                        "type": "object",
                        "title": "time",
                        "properties": {
                            "sec": {"type": "integer", "minimum": 0},
                            "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
                        },
                        "description": "Timestamp of transform",
                    },
                    "parent_frame_id": {
                        "type": "string",
                        "description": "Name of the parent frame",
                    },
                    "child_frame_id": {
                        "type": "string",
                        "description": "Name of the child frame",
                    },
                    "translation": {
                        "title": "foxglove.Vector3",
                        "description": "Translation component of the transform",
                        "type": "object",
                        "properties": {
                            "x": {"type": "number", "description": "x coordinate length"},
                            "y": {"type": "number", "description": "y coordinate length"},
                            "z": {"type": "number", "description": "z coordinate length"},
                        },
                    },
                    "rotation": {
                        "title": "foxglove.Quaternion",
                        "description": "Rotation component of the transform",
                        "type": "object",
                        "properties": {
                            "x": {"type": "number", "description": "x value"},
                            "y": {"type": "number", "description": "y value"},
                            "z": {"type": "number", "description": "z value"},
                            "w": {"type": "number", "description": "w value"},
                        },
                    },
                },
            },
            "description": "Array of transforms",
        }
    },
}

# foxglove/schemas @ d41940ba10614a1b657b7024b795c3d9462e1aaa, schemas/jsonschema/SceneUpdate.json
_FOXGLOVE_SCENE_UPDATE: Final[dict[str, Any]] = {
    "title": "foxglove.SceneUpdate",
    "description": "An update to the entities displayed in a 3D scene",
    "$comment": "Generated by https://github.com/foxglove/schemas",
    "type": "object",
    "properties": {
        "deletions": {
            "type": "array",
            "items": {
                "title": "foxglove.SceneEntityDeletion",
                "description": "Command to remove previously published entities",
                "type": "object",
                "properties": {
                    "timestamp": {
                        "type": "object",
                        "title": "time",
                        "properties": {
                            "sec": {"type": "integer", "minimum": 0},
                            "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
                        },
                        "description": "Timestamp of the deletion. Only matching entities earlier than this timestamp will be deleted.",
                    },
                    "type": {
                        "title": "foxglove.SceneEntityDeletionType",
                        "description": "Type of deletion action to perform",
                        "oneOf": [
                            {
                                "title": "MATCHING_ID",
                                "const": 0,
                                "description": "Delete the existing entity on the same topic that has the provided `id`",
                            },
                            {
                                "title": "ALL",
                                "const": 1,
                                "description": "Delete all existing entities on the same topic",
                            },
                        ],
                    },
                    "id": {
                        "type": "string",
                        "description": "Identifier which must match if `type` is `MATCHING_ID`.",
                    },
                },
            },
            "description": "Scene entities to delete",
        },
        "entities": {
            "type": "array",
            "items": {
                "title": "foxglove.SceneEntity",
                "description": "A visual element in a 3D scene. An entity may be composed of multiple primitives which all share the same frame of reference.",
                "type": "object",
                "properties": {
                    "timestamp": {
                        "type": "object",
                        "title": "time",
                        "properties": {
                            "sec": {"type": "integer", "minimum": 0},
                            "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
                        },
                        "description": "Timestamp of the entity",
                    },
                    "frame_id": {"type": "string", "description": "Frame of reference"},
                    "id": {
                        "type": "string",
                        "description": "Identifier for the entity. A entity will replace any prior entity on the same topic with the same `id`.",
                    },
                    "lifetime": {
                        "type": "object",
                        "title": "duration",
                        "properties": {
                            "sec": {"type": "integer"},
                            "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
                        },
                        "description": "Length of time (relative to `timestamp`) after which the entity should be automatically removed. Zero value indicates the entity should remain visible until it is replaced or deleted.",
                    },
                    "frame_locked": {
                        "type": "boolean",
                        "description": "Whether the entity should keep its location in the fixed frame (false) or follow the frame specified in `frame_id` as it moves relative to the fixed frame (true)",
                    },
                    "metadata": {
                        "type": "array",
                        "items": {
                            "title": "foxglove.KeyValuePair",
                            "description": "A key with its associated value",
                            "type": "object",
                            "properties": {
                                "key": {"type": "string", "description": "Key"},
                                "value": {"type": "string", "description": "Value"},
                            },
                        },
                        "description": "Additional user-provided metadata associated with the entity. Keys must be unique.",
                    },
                    "arrows": {
                        "type": "array",
                        "items": {
                            "title": "foxglove.ArrowPrimitive",
                            "description": "A primitive representing an arrow",
                            "type": "object",
                            "properties": {
                                "pose": {
                                    "title": "foxglove.Pose",
                                    "description": "Position of the arrow's tail and orientation of the arrow. Identity orientation means the arrow points in the +x direction.",
                                    "type": "object",
                                    "properties": {
                                        "position": {
                                            "title": "foxglove.Vector3",
                                            "description": "Point denoting position in 3D space",
                                            "type": "object",
                                            "properties": {
                                                "x": {
                                                    "type": "number",
                                                    "description": "x coordinate length",
                                                },
                                                "y": {
                                                    "type": "number",
                                                    "description": "y coordinate length",
                                                },
                                                "z": {
                                                    "type": "number",
                                                    "description": "z coordinate length",
                                                },
                                            },
                                        },
                                        "orientation": {
                                            "title": "foxglove.Quaternion",
                                            "description": "Quaternion denoting orientation in 3D space",
                                            "type": "object",
                                            "properties": {
                                                "x": {"type": "number", "description": "x value"},
                                                "y": {"type": "number", "description": "y value"},
                                                "z": {"type": "number", "description": "z value"},
                                                "w": {"type": "number", "description": "w value"},
                                            },
                                        },
                                    },
                                },
                                "shaft_length": {
                                    "type": "number",
                                    "description": "Length of the arrow shaft",
                                },
                                "shaft_diameter": {
                                    "type": "number",
                                    "description": "Diameter of the arrow shaft",
                                },
                                "head_length": {
                                    "type": "number",
                                    "description": "Length of the arrow head",
                                },
                                "head_diameter": {
                                    "type": "number",
                                    "description": "Diameter of the arrow head",
                                },
                                "color": {
                                    "title": "foxglove.Color",
                                    "description": "Color of the arrow",
                                    "type": "object",
                                    "properties": {
                                        "r": {
                                            "type": "number",
                                            "description": "Red value between 0 and 1",
                                        },
                                        "g": {
                                            "type": "number",
                                            "description": "Green value between 0 and 1",
                                        },
                                        "b": {
                                            "type": "number",
                                            "description": "Blue value between 0 and 1",
                                        },
                                        "a": {
                                            "type": "number",
                                            "description": "Alpha value between 0 and 1",
                                        },
                                    },
                                },
                            },
                        },
                        "description": "Arrow primitives",
                    },
                    "cubes": {
                        "type": "array",
                        "items": {
                            "title": "foxglove.CubePrimitive",
                            "description": "A primitive representing a cube or rectangular prism",
                            "type": "object",
                            "properties": {
                                "pose": {
                                    "title": "foxglove.Pose",
                                    "description": "Position of the center of the cube and orientation of the cube",
                                    "type": "object",
                                    "properties": {
                                        "position": {
                                            "title": "foxglove.Vector3",
                                            "description": "Point denoting position in 3D space",
                                            "type": "object",
                                            "properties": {
                                                "x": {
                                                    "type": "number",
                                                    "description": "x coordinate length",
                                                },
                                                "y": {
                                                    "type": "number",
                                                    "description": "y coordinate length",
                                                },
                                                "z": {
                                                    "type": "number",
                                                    "description": "z coordinate length",
                                                },
                                            },
                                        },
                                        "orientation": {
                                            "title": "foxglove.Quaternion",
                                            "description": "Quaternion denoting orientation in 3D space",
                                            "type": "object",
                                            "properties": {
                                                "x": {"type": "number", "description": "x value"},
                                                "y": {"type": "number", "description": "y value"},
                                                "z": {"type": "number", "description": "z value"},
                                                "w": {"type": "number", "description": "w value"},
                                            },
                                        },
                                    },
                                },
                                "size": {
                                    "title": "foxglove.Vector3",
                                    "description": "Size of the cube along each axis",
                                    "type": "object",
                                    "properties": {
                                        "x": {
                                            "type": "number",
                                            "description": "x coordinate length",
                                        },
                                        "y": {
                                            "type": "number",
                                            "description": "y coordinate length",
                                        },
                                        "z": {
                                            "type": "number",
                                            "description": "z coordinate length",
                                        },
                                    },
                                },
                                "color": {
                                    "title": "foxglove.Color",
                                    "description": "Color of the cube",
                                    "type": "object",
                                    "properties": {
                                        "r": {
                                            "type": "number",
                                            "description": "Red value between 0 and 1",
                                        },
                                        "g": {
                                            "type": "number",
                                            "description": "Green value between 0 and 1",
                                        },
                                        "b": {
                                            "type": "number",
                                            "description": "Blue value between 0 and 1",
                                        },
                                        "a": {
                                            "type": "number",
                                            "description": "Alpha value between 0 and 1",
                                        },
                                    },
                                },
                            },
                        },
                        "description": "Cube primitives",
                    },
                    "spheres": {
                        "type": "array",
                        "items": {
                            "title": "foxglove.SpherePrimitive",
                            "description": "A primitive representing a sphere or ellipsoid",
                            "type": "object",
                            "properties": {
                                "pose": {
                                    "title": "foxglove.Pose",
                                    "description": "Position of the center of the sphere and orientation of the sphere",
                                    "type": "object",
                                    "properties": {
                                        "position": {
                                            "title": "foxglove.Vector3",
                                            "description": "Point denoting position in 3D space",
                                            "type": "object",
                                            "properties": {
                                                "x": {
                                                    "type": "number",
                                                    "description": "x coordinate length",
                                                },
                                                "y": {
                                                    "type": "number",
                                                    "description": "y coordinate length",
                                                },
                                                "z": {
                                                    "type": "number",
                                                    "description": "z coordinate length",
                                                },
                                            },
                                        },
                                        "orientation": {
                                            "title": "foxglove.Quaternion",
                                            "description": "Quaternion denoting orientation in 3D space",
                                            "type": "object",
                                            "properties": {
                                                "x": {"type": "number", "description": "x value"},
                                                "y": {"type": "number", "description": "y value"},
                                                "z": {"type": "number", "description": "z value"},
                                                "w": {"type": "number", "description": "w value"},
                                            },
                                        },
                                    },
                                },
                                "size": {
                                    "title": "foxglove.Vector3",
                                    "description": "Size (diameter) of the sphere along each axis",
                                    "type": "object",
                                    "properties": {
                                        "x": {
                                            "type": "number",
                                            "description": "x coordinate length",
                                        },
                                        "y": {
                                            "type": "number",
                                            "description": "y coordinate length",
                                        },
                                        "z": {
                                            "type": "number",
                                            "description": "z coordinate length",
                                        },
                                    },
                                },
                                "color": {
                                    "title": "foxglove.Color",
                                    "description": "Color of the sphere",
                                    "type": "object",
                                    "properties": {
                                        "r": {
                                            "type": "number",
                                            "description": "Red value between 0 and 1",
                                        },
                                        "g": {
                                            "type": "number",
                                            "description": "Green value between 0 and 1",
                                        },
                                        "b": {
                                            "type": "number",
                                            "description": "Blue value between 0 and 1",
                                        },
                                        "a": {
                                            "type": "number",
                                            "description": "Alpha value between 0 and 1",
                                        },
                                    },
                                },
                            },
                        },
                        "description": "Sphere primitives",
                    },
                    "cylinders": {
                        "type": "array",
                        "items": {
                            "title": "foxglove.CylinderPrimitive",
                            "description": "A primitive representing a cylinder, elliptic cylinder, or truncated cone",
                            "type": "object",
                            "properties": {
                                "pose": {
                                    "title": "foxglove.Pose",
                                    "description": "Position of the center of the cylinder and orientation of the cylinder. The flat face(s) are perpendicular to the z-axis.",
                                    "type": "object",
                                    "properties": {
                                        "position": {
                                            "title": "foxglove.Vector3",
                                            "description": "Point denoting position in 3D space",
                                            "type": "object",
                                            "properties": {
                                                "x": {
                                                    "type": "number",
                                                    "description": "x coordinate length",
                                                },
                                                "y": {
                                                    "type": "number",
                                                    "description": "y coordinate length",
                                                },
                                                "z": {
                                                    "type": "number",
                                                    "description": "z coordinate length",
                                                },
                                            },
                                        },
                                        "orientation": {
                                            "title": "foxglove.Quaternion",
                                            "description": "Quaternion denoting orientation in 3D space",
                                            "type": "object",
                                            "properties": {
                                                "x": {"type": "number", "description": "x value"},
                                                "y": {"type": "number", "description": "y value"},
                                                "z": {"type": "number", "description": "z value"},
                                                "w": {"type": "number", "description": "w value"},
                                            },
                                        },
                                    },
                                },
                                "size": {
                                    "title": "foxglove.Vector3",
                                    "description": "Size of the cylinder's bounding box",
                                    "type": "object",
                                    "properties": {
                                        "x": {
                                            "type": "number",
                                            "description": "x coordinate length",
                                        },
                                        "y": {
                                            "type": "number",
                                            "description": "y coordinate length",
                                        },
                                        "z": {
                                            "type": "number",
                                            "description": "z coordinate length",
                                        },
                                    },
                                },
                                "bottom_scale": {
                                    "type": "number",
                                    "description": "0-1, ratio of the diameter of the cylinder's bottom face (min z) to the bottom of the bounding box",
                                },
                                "top_scale": {
                                    "type": "number",
                                    "description": "0-1, ratio of the diameter of the cylinder's top face (max z) to the top of the bounding box",
                                },
                                "color": {
                                    "title": "foxglove.Color",
                                    "description": "Color of the cylinder",
                                    "type": "object",
                                    "properties": {
                                        "r": {
                                            "type": "number",
                                            "description": "Red value between 0 and 1",
                                        },
                                        "g": {
                                            "type": "number",
                                            "description": "Green value between 0 and 1",
                                        },
                                        "b": {
                                            "type": "number",
                                            "description": "Blue value between 0 and 1",
                                        },
                                        "a": {
                                            "type": "number",
                                            "description": "Alpha value between 0 and 1",
                                        },
                                    },
                                },
                            },
                        },
                        "description": "Cylinder primitives",
                    },
                    "lines": {
                        "type": "array",
                        "items": {
                            "title": "foxglove.LinePrimitive",
                            "description": "A primitive representing a series of points connected by lines",
                            "type": "object",
                            "properties": {
                                "type": {
                                    "title": "foxglove.LineType",
                                    "description": "Drawing primitive to use for lines",
                                    "oneOf": [
                                        {
                                            "title": "LINE_STRIP",
                                            "const": 0,
                                            "description": "Connected line segments: 0-1, 1-2, ..., (n-1)-n",
                                        },
                                        {
                                            "title": "LINE_LOOP",
                                            "const": 1,
                                            "description": "Closed polygon: 0-1, 1-2, ..., (n-1)-n, n-0",
                                        },
                                        {
                                            "title": "LINE_LIST",
                                            "const": 2,
                                            "description": "Individual line segments: 0-1, 2-3, 4-5, ...",
                                        },
                                    ],
                                },
                                "pose": {
                                    "title": "foxglove.Pose",
                                    "description": "Origin of lines relative to reference frame",
                                    "type": "object",
                                    "properties": {
                                        "position": {
                                            "title": "foxglove.Vector3",
                                            "description": "Point denoting position in 3D space",
                                            "type": "object",
                                            "properties": {
                                                "x": {
                                                    "type": "number",
                                                    "description": "x coordinate length",
                                                },
                                                "y": {
                                                    "type": "number",
                                                    "description": "y coordinate length",
                                                },
                                                "z": {
                                                    "type": "number",
                                                    "description": "z coordinate length",
                                                },
                                            },
                                        },
                                        "orientation": {
                                            "title": "foxglove.Quaternion",
                                            "description": "Quaternion denoting orientation in 3D space",
                                            "type": "object",
                                            "properties": {
                                                "x": {"type": "number", "description": "x value"},
                                                "y": {"type": "number", "description": "y value"},
                                                "z": {"type": "number", "description": "z value"},
                                                "w": {"type": "number", "description": "w value"},
                                            },
                                        },
                                    },
                                },
                                "thickness": {"type": "number", "description": "Line thickness"},
                                "scale_invariant": {
                                    "type": "boolean",
                                    "description": "Indicates whether `thickness` is a fixed size in screen pixels (true), or specified in world coordinates and scales with distance from the camera (false)",
                                },
                                "points": {
                                    "type": "array",
                                    "items": {
                                        "title": "foxglove.Point3",
                                        "description": "A point representing a position in 3D space",
                                        "type": "object",
                                        "properties": {
                                            "x": {
                                                "type": "number",
                                                "description": "x coordinate position",
                                            },
                                            "y": {
                                                "type": "number",
                                                "description": "y coordinate position",
                                            },
                                            "z": {
                                                "type": "number",
                                                "description": "z coordinate position",
                                            },
                                        },
                                    },
                                    "description": "Points along the line",
                                },
                                "color": {
                                    "title": "foxglove.Color",
                                    "description": "Solid color to use for the whole line. One of `color` or `colors` must be provided.",
                                    "type": "object",
                                    "properties": {
                                        "r": {
                                            "type": "number",
                                            "description": "Red value between 0 and 1",
                                        },
                                        "g": {
                                            "type": "number",
                                            "description": "Green value between 0 and 1",
                                        },
                                        "b": {
                                            "type": "number",
                                            "description": "Blue value between 0 and 1",
                                        },
                                        "a": {
                                            "type": "number",
                                            "description": "Alpha value between 0 and 1",
                                        },
                                    },
                                },
                                "colors": {
                                    "type": "array",
                                    "items": {
                                        "title": "foxglove.Color",
                                        "description": "A color in RGBA format",
                                        "type": "object",
                                        "properties": {
                                            "r": {
                                                "type": "number",
                                                "description": "Red value between 0 and 1",
                                            },
                                            "g": {
                                                "type": "number",
                                                "description": "Green value between 0 and 1",
                                            },
                                            "b": {
                                                "type": "number",
                                                "description": "Blue value between 0 and 1",
                                            },
                                            "a": {
                                                "type": "number",
                                                "description": "Alpha value between 0 and 1",
                                            },
                                        },
                                    },
                                    "description": "Per-point colors (if specified, must have the same length as `points`). One of `color` or `colors` must be provided.",
                                },
                                "indices": {
                                    "type": "array",
                                    "items": {"type": "integer", "minimum": 0},
                                    "description": "Indices into the `points` and `colors` attribute arrays, which can be used to avoid duplicating attribute data.\n\nIf omitted or empty, indexing will not be used. This default behavior is equivalent to specifying [0, 1, ..., N-1] for the indices (where N is the number of `points` provided).",
                                },
                            },
                        },
                        "description": "Line primitives",
                    },
                    "triangles": {
                        "type": "array",
                        "items": {
                            "title": "foxglove.TriangleListPrimitive",
                            "description": "A primitive representing a set of triangles or a surface tiled by triangles",
                            "type": "object",
                            "properties": {
                                "pose": {
                                    "title": "foxglove.Pose",
                                    "description": "Origin of triangles relative to reference frame",
                                    "type": "object",
                                    "properties": {
                                        "position": {
                                            "title": "foxglove.Vector3",
                                            "description": "Point denoting position in 3D space",
                                            "type": "object",
                                            "properties": {
                                                "x": {
                                                    "type": "number",
                                                    "description": "x coordinate length",
                                                },
                                                "y": {
                                                    "type": "number",
                                                    "description": "y coordinate length",
                                                },
                                                "z": {
                                                    "type": "number",
                                                    "description": "z coordinate length",
                                                },
                                            },
                                        },
                                        "orientation": {
                                            "title": "foxglove.Quaternion",
                                            "description": "Quaternion denoting orientation in 3D space",
                                            "type": "object",
                                            "properties": {
                                                "x": {"type": "number", "description": "x value"},
                                                "y": {"type": "number", "description": "y value"},
                                                "z": {"type": "number", "description": "z value"},
                                                "w": {"type": "number", "description": "w value"},
                                            },
                                        },
                                    },
                                },
                                "points": {
                                    "type": "array",
                                    "items": {
                                        "title": "foxglove.Point3",
                                        "description": "A point representing a position in 3D space",
                                        "type": "object",
                                        "properties": {
                                            "x": {
                                                "type": "number",
                                                "description": "x coordinate position",
                                            },
                                            "y": {
                                                "type": "number",
                                                "description": "y coordinate position",
                                            },
                                            "z": {
                                                "type": "number",
                                                "description": "z coordinate position",
                                            },
                                        },
                                    },
                                    "description": "Vertices to use for triangles, interpreted as a list of triples (0-1-2, 3-4-5, ...)",
                                },
                                "color": {
                                    "title": "foxglove.Color",
                                    "description": "Solid color to use for the whole shape. One of `color` or `colors` must be provided.",
                                    "type": "object",
                                    "properties": {
                                        "r": {
                                            "type": "number",
                                            "description": "Red value between 0 and 1",
                                        },
                                        "g": {
                                            "type": "number",
                                            "description": "Green value between 0 and 1",
                                        },
                                        "b": {
                                            "type": "number",
                                            "description": "Blue value between 0 and 1",
                                        },
                                        "a": {
                                            "type": "number",
                                            "description": "Alpha value between 0 and 1",
                                        },
                                    },
                                },
                                "colors": {
                                    "type": "array",
                                    "items": {
                                        "title": "foxglove.Color",
                                        "description": "A color in RGBA format",
                                        "type": "object",
                                        "properties": {
                                            "r": {
                                                "type": "number",
                                                "description": "Red value between 0 and 1",
                                            },
                                            "g": {
                                                "type": "number",
                                                "description": "Green value between 0 and 1",
                                            },
                                            "b": {
                                                "type": "number",
                                                "description": "Blue value between 0 and 1",
                                            },
                                            "a": {
                                                "type": "number",
                                                "description": "Alpha value between 0 and 1",
                                            },
                                        },
                                    },
                                    "description": "Per-vertex colors (if specified, must have the same length as `points`). One of `color` or `colors` must be provided.",
                                },
                                "indices": {
                                    "type": "array",
                                    "items": {"type": "integer", "minimum": 0},
                                    "description": "Indices into the `points` and `colors` attribute arrays, which can be used to avoid duplicating attribute data.\n\nIf omitted or empty, indexing will not be used. This default behavior is equivalent to specifying [0, 1, ..., N-1] for the indices (where N is the number of `points` provided).",
                                },
                            },
                        },
                        "description": "Triangle list primitives",
                    },
                    "texts": {
                        "type": "array",
                        "items": {
                            "title": "foxglove.TextPrimitive",
                            "description": "A primitive representing a text label",
                            "type": "object",
                            "properties": {
                                "pose": {
                                    "title": "foxglove.Pose",
                                    "description": "Position of the center of the text box and orientation of the text. Identity orientation means the text is oriented in the xy-plane and flows from -x to +x.",
                                    "type": "object",
                                    "properties": {
                                        "position": {
                                            "title": "foxglove.Vector3",
                                            "description": "Point denoting position in 3D space",
                                            "type": "object",
                                            "properties": {
                                                "x": {
                                                    "type": "number",
                                                    "description": "x coordinate length",
                                                },
                                                "y": {
                                                    "type": "number",
                                                    "description": "y coordinate length",
                                                },
                                                "z": {
                                                    "type": "number",
                                                    "description": "z coordinate length",
                                                },
                                            },
                                        },
                                        "orientation": {
                                            "title": "foxglove.Quaternion",
                                            "description": "Quaternion denoting orientation in 3D space",
                                            "type": "object",
                                            "properties": {
                                                "x": {"type": "number", "description": "x value"},
                                                "y": {"type": "number", "description": "y value"},
                                                "z": {"type": "number", "description": "z value"},
                                                "w": {"type": "number", "description": "w value"},
                                            },
                                        },
                                    },
                                },
                                "billboard": {
                                    "type": "boolean",
                                    "description": "Whether the text should respect `pose.orientation` (false) or always face the camera (true)",
                                },
                                "font_size": {
                                    "type": "number",
                                    "description": "Font size (height of one line of text)",
                                },
                                "scale_invariant": {
                                    "type": "boolean",
                                    "description": "Indicates whether `font_size` is a fixed size in screen pixels (true), or specified in world coordinates and scales with distance from the camera (false)",
                                },
                                "color": {
                                    "title": "foxglove.Color",
                                    "description": "Color of the text",
                                    "type": "object",
                                    "properties": {
                                        "r": {
                                            "type": "number",
                                            "description": "Red value between 0 and 1",
                                        },
                                        "g": {
                                            "type": "number",
                                            "description": "Green value between 0 and 1",
                                        },
                                        "b": {
                                            "type": "number",
                                            "description": "Blue value between 0 and 1",
                                        },
                                        "a": {
                                            "type": "number",
                                            "description": "Alpha value between 0 and 1",
                                        },
                                    },
                                },
                                "text": {"type": "string", "description": "Text"},
                            },
                        },
                        "description": "Text primitives",
                    },
                    "models": {
                        "type": "array",
                        "items": {
                            "title": "foxglove.ModelPrimitive",
                            "description": "A primitive representing a 3D model file loaded from an external URL or embedded data",
                            "type": "object",
                            "properties": {
                                "pose": {
                                    "title": "foxglove.Pose",
                                    "description": "Origin of model relative to reference frame",
                                    "type": "object",
                                    "properties": {
                                        "position": {
                                            "title": "foxglove.Vector3",
                                            "description": "Point denoting position in 3D space",
                                            "type": "object",
                                            "properties": {
                                                "x": {
                                                    "type": "number",
                                                    "description": "x coordinate length",
                                                },
                                                "y": {
                                                    "type": "number",
                                                    "description": "y coordinate length",
                                                },
                                                "z": {
                                                    "type": "number",
                                                    "description": "z coordinate length",
                                                },
                                            },
                                        },
                                        "orientation": {
                                            "title": "foxglove.Quaternion",
                                            "description": "Quaternion denoting orientation in 3D space",
                                            "type": "object",
                                            "properties": {
                                                "x": {"type": "number", "description": "x value"},
                                                "y": {"type": "number", "description": "y value"},
                                                "z": {"type": "number", "description": "z value"},
                                                "w": {"type": "number", "description": "w value"},
                                            },
                                        },
                                    },
                                },
                                "scale": {
                                    "title": "foxglove.Vector3",
                                    "description": "Scale factor to apply to the model along each axis",
                                    "type": "object",
                                    "properties": {
                                        "x": {
                                            "type": "number",
                                            "description": "x coordinate length",
                                        },
                                        "y": {
                                            "type": "number",
                                            "description": "y coordinate length",
                                        },
                                        "z": {
                                            "type": "number",
                                            "description": "z coordinate length",
                                        },
                                    },
                                },
                                "color": {
                                    "title": "foxglove.Color",
                                    "description": "Solid color to use for the whole model if `override_color` is true.",
                                    "type": "object",
                                    "properties": {
                                        "r": {
                                            "type": "number",
                                            "description": "Red value between 0 and 1",
                                        },
                                        "g": {
                                            "type": "number",
                                            "description": "Green value between 0 and 1",
                                        },
                                        "b": {
                                            "type": "number",
                                            "description": "Blue value between 0 and 1",
                                        },
                                        "a": {
                                            "type": "number",
                                            "description": "Alpha value between 0 and 1",
                                        },
                                    },
                                },
                                "override_color": {
                                    "type": "boolean",
                                    "description": "Whether to use the color specified in `color` instead of any materials embedded in the original model.",
                                },
                                "url": {
                                    "type": "string",
                                    "description": "URL pointing to model file. One of `url` or `data` should be provided.",
                                },
                                "media_type": {
                                    "type": "string",
                                    "description": "[Media type](https://developer.mozilla.org/en-US/docs/Web/HTTP/Basics_of_HTTP/MIME_types) of embedded model (e.g. `model/gltf-binary`). Required if `data` is provided instead of `url`. Overrides the inferred media type if `url` is provided.",
                                },
                                "data": {
                                    "type": "string",
                                    "contentEncoding": "base64",
                                    "description": "Embedded model. One of `url` or `data` should be provided. If `data` is provided, `media_type` must be set to indicate the type of the data.",
                                },
                            },
                        },
                        "description": "Model primitives",
                    },
                },
            },
            "description": "Scene entities to add or replace",
        },
    },
}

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
            _FOXGLOVE_LOG,
            _FOXGLOVE_FRAME_TRANSFORMS,
            _FOXGLOVE_SCENE_UPDATE,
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
